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
