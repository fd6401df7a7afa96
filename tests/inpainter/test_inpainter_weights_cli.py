"""`weights tiny` then `weights check`, through the inpainter's module and `g4splat weights`."""

from __future__ import annotations

import pytest
from g4splat_shared.atomic import FILE_MODE
from safetensors.torch import load_file, save_file

from g4splat.cli import main as g4splat_main
from g4splat_inpainter.weights_cli import main as inpainter_main

pytestmark = pytest.mark.slow


def test_tiny_then_check_then_a_renamed_tensor_fails_the_check(tmp_path, capsys):
    assert inpainter_main(["weights", "tiny", "--backend", "diffusers", "--out", str(tmp_path)]) == 0
    folder = tmp_path / "diffusers"
    assert f"wrote a tiny random diffusers model to {folder}" in capsys.readouterr().out

    assert g4splat_main(["weights", "check", "--backend", "diffusers", str(tmp_path)]) == 0
    assert f"{folder} holds valid diffusers weights" in capsys.readouterr().out

    file = folder / "vae" / "diffusion_pytorch_model.safetensors"
    state = load_file(file)
    state["decoder.conv_out.weight_x"] = state.pop("decoder.conv_out.weight")
    save_file(state, file)
    assert g4splat_main(["weights", "check", "--backend", "diffusers", str(folder)]) == 1
    err = capsys.readouterr().err
    assert "2 problem(s)" in err
    assert f"{file}: missing tensor decoder.conv_out.weight" in err
    assert f"{file}: unexpected tensor decoder.conv_out.weight_x" in err


def test_tiny_weights_are_readable_by_the_workers_user(tmp_path):
    """safetensors writes 0600; the images' workers run as another user than the writer."""
    assert inpainter_main(["weights", "tiny", "--backend", "diffusers", "--out", str(tmp_path)]) == 0
    modes = {path.stat().st_mode & 0o777 for path in (tmp_path / "diffusers").rglob("*") if path.is_file()}
    assert modes == {FILE_MODE}, {f"{m:o}" for m in modes}


def test_check_of_an_empty_folder_lists_what_is_missing(tmp_path, capsys):
    assert g4splat_main(["weights", "check", "--backend", "see3d", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    for part in ("unet", "vae", "text_encoder", "tokenizer", "scheduler", "CLIP-ViT-H-14-laion2B-s32B-b79K"):
        assert str(tmp_path / part) in err


def test_backends_without_weights_are_not_offered(capsys):
    with pytest.raises(SystemExit):
        g4splat_main(["weights", "check", "--backend", "opencv", "."])
    assert "invalid choice" in capsys.readouterr().err
