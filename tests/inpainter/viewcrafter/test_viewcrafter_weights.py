"""ViewCrafter's weights: the full-size key list, `check` naming what is wrong, the tiny layout
loading strictly, and checkpoints beyond tensors refused."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

torch = pytest.importorskip("torch")

from g4splat_inpainter.backends.checkpoint import module_shapes  # noqa: E402
from g4splat_inpainter.backends.viewcrafter.config import VARIANTS, read_config  # noqa: E402
from g4splat_inpainter.backends.viewcrafter.model import ViewCrafterModel  # noqa: E402
from g4splat_inpainter.backends.viewcrafter.weights import (  # noqa: E402
    SAFETENSORS,
    check_weights,
    read_state_dict,
    write_tiny_weights,
)

KEYS = Path(__file__).parents[2] / "fixtures" / "checkpoint_keys" / "viewcrafter.json"


@pytest.mark.parametrize("variant", sorted(VARIANTS))
def test_full_size_state_dict_matches_the_published_checkpoint_keys(variant):
    """Derived from the reference's `VIPLatentDiffusion` (configs/inference_pvd_{1024,512}.yaml)
    on the meta device: 2520 tensors, identical for every published variant."""
    expected = {k: tuple(v) for k, v in json.loads(KEYS.read_text()).items()}
    with torch.device("meta"):
        shapes = module_shapes(ViewCrafterModel(VARIANTS[variant]))
    assert len(expected) == 2520
    assert sorted(set(expected) - set(shapes)) == []
    assert sorted(set(shapes) - set(expected)) == []
    assert {k: v for k, v in shapes.items() if expected[k] != v} == {}


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp("weights") / "viewcrafter"
    write_tiny_weights(folder, seed=0)
    return folder


def test_tiny_weights_are_in_the_published_layout_and_valid(tiny):
    assert sorted(p.name for p in tiny.iterdir()) == ["config.json", "model.ckpt", "tokenizer"]
    assert check_weights(tiny) == []
    state = torch.load(tiny / "model.ckpt", weights_only=True)
    assert set(state) >= {"state_dict"} and "model.diffusion_model.init_attn.0.norm.weight" in state["state_dict"]
    assert read_config(tiny).variant == "tiny"


def _copy(tiny: Path, target: Path, edit) -> Path:
    target.mkdir()
    for item in ("config.json", "tokenizer"):
        src = tiny / item
        if src.is_dir():
            (target / item).mkdir()
            for f in src.iterdir():
                (target / item / f.name).write_bytes(f.read_bytes())
        else:
            (target / item).write_bytes(src.read_bytes())
    state = torch.load(tiny / "model.ckpt", weights_only=True)
    edit(state["state_dict"])
    torch.save(state, target / "model.ckpt")
    return target


def test_check_names_a_renamed_tensor(tiny, tmp_path):
    def rename(sd):
        sd["embedder.model.visual.ln_post.weight_renamed"] = sd.pop("embedder.model.visual.ln_post.weight")

    problems = check_weights(_copy(tiny, tmp_path / "viewcrafter", rename))
    assert len(problems) == 2
    assert "missing tensor embedder.model.visual.ln_post.weight" in problems[0] and "model.ckpt" in problems[0]
    assert "unexpected tensor embedder.model.visual.ln_post.weight_renamed" in problems[1]


def test_check_names_a_wrong_shape(tiny, tmp_path):
    def widen(sd):
        sd["image_proj_model.latents"] = torch.zeros(1, 17, 32)

    (problem,) = check_weights(_copy(tiny, tmp_path / "viewcrafter", widen))
    assert "tensor image_proj_model.latents has shape [1, 17, 32], expected [1, 16, 32]" in problem


def test_check_lists_missing_files_and_bad_config(tiny, tmp_path):
    empty = tmp_path / "empty"
    empty.mkdir()
    problems = check_weights(empty)
    assert problems[0] == f"{empty}: missing weights file (model.ckpt or {SAFETENSORS})"
    assert f"{empty / 'tokenizer' / 'vocab.json'}: missing file" in problems
    (empty / "config.json").write_text('{"variant": "viewcrafter_99"}')
    (problem,) = check_weights(empty)
    assert "unknown ViewCrafter size 'viewcrafter_99'" in problem and "config.json" in problem


def test_a_checkpoint_holding_objects_is_refused_with_the_conversion_hint(tiny, tmp_path):
    folder = _copy(tiny, tmp_path / "viewcrafter", lambda sd: None)
    state = torch.load(folder / "model.ckpt", weights_only=True)
    state["hyper_parameters"] = Path("not/a/tensor")
    torch.save(state, folder / "model.ckpt")
    (problem,) = check_weights(folder)
    assert "holds objects beyond tensors" in problem and SAFETENSORS in problem
    with pytest.raises(ValueError, match="holds objects beyond tensors"):
        read_state_dict(folder / "model.ckpt")


def test_a_safetensors_conversion_is_preferred_and_loads(tiny, tmp_path):
    from safetensors.torch import save_file

    folder = _copy(tiny, tmp_path / "viewcrafter", lambda sd: None)
    state = read_state_dict(folder / "model.ckpt")
    (folder / "model.ckpt").unlink()
    save_file({k: v.contiguous() for k, v in state.items()}, str(folder / SAFETENSORS))
    assert check_weights(folder) == []
    loaded = read_state_dict(folder / SAFETENSORS)
    assert all(torch.equal(loaded[k], state[k]) for k in state)


def test_config_json_selects_a_variant_and_overrides_fields(tmp_path):
    assert read_config(tmp_path).variant == "viewcrafter_25"
    (tmp_path / "config.json").write_text('{"variant": "viewcrafter_25_512", "sampling": {"steps": 25}}')
    config = read_config(tmp_path)
    assert (config.frames, config.height, config.width) == (25, 320, 512)
    assert config.schedule.base_scale == 0.7 and config.sampling.steps == 25 and config.sampling.guidance_rescale == 0.7
    (tmp_path / "config.json").write_text('{"variant": "viewcrafter_16", "frames": 16, "width": 1001}')
    with pytest.raises(ValueError, match="not a multiple of the latent factor 8"):
        read_config(tmp_path)
    assert VARIANTS["viewcrafter_16"].frames == 16
    assert VARIANTS["viewcrafter_25_sparse"].checkpoint_file == "model_sparse.ckpt"


def test_a_deepspeed_checkpoint_loads_as_the_reference_loader_reads_it(tiny, tmp_path):
    folder = _copy(tiny, tmp_path / "viewcrafter", lambda sd: None)
    # Copied out of the memory map: the file is overwritten below.
    state = {k: v.clone() for k, v in read_state_dict(folder / "model.ckpt").items()}
    torch.save({"module": {f"_forward_module.{k}": v for k, v in state.items()}}, folder / "model.ckpt")
    assert check_weights(folder) == []
    assert read_state_dict(folder / "model.ckpt").keys() == state.keys()


def test_a_truncated_checkpoint_is_named_unreadable(tiny, tmp_path):
    folder = _copy(tiny, tmp_path / "viewcrafter", lambda sd: None)
    data = (folder / "model.ckpt").read_bytes()
    (folder / "model.ckpt").write_bytes(data[: len(data) // 2])
    (problem,) = check_weights(folder)
    assert problem.startswith(f"{folder / 'model.ckpt'}: unreadable")


def test_the_cli_names_a_renamed_tensor_and_exits_non_zero(tmp_path, capsys):
    from g4splat.cli import main as g4splat_main

    assert g4splat_main(["weights", "tiny", "--backend", "viewcrafter", "--out", str(tmp_path)]) == 0
    assert g4splat_main(["weights", "check", "--backend", "viewcrafter", str(tmp_path)]) == 0
    file = tmp_path / "viewcrafter" / "model.ckpt"
    state = torch.load(file, weights_only=True)
    state["state_dict"]["first_stage_model.quant_conv.bias_x"] = state["state_dict"].pop("first_stage_model.quant_conv.bias")
    torch.save(state, file)
    capsys.readouterr()
    assert g4splat_main(["weights", "check", "--backend", "viewcrafter", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert f"{file}: missing tensor first_stage_model.quant_conv.bias" in err
    assert f"{file}: unexpected tensor first_stage_model.quant_conv.bias_x" in err
