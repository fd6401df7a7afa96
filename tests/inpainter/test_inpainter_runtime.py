"""Runtime options of the diffusion backends, and the settings that fill them."""

from __future__ import annotations

import subprocess
import sys

import pytest
import torch

from g4splat_inpainter.runtime import RuntimeOptions
from g4splat_inpainter.settings import InpainterSettings


def test_auto_dtype_is_half_on_cuda_and_float_on_cpu():
    assert RuntimeOptions(device="cuda").torch_dtype() is torch.float16
    assert RuntimeOptions(device="cuda:1").torch_dtype() is torch.float16
    assert RuntimeOptions().torch_dtype() is torch.float32
    assert RuntimeOptions(dtype="bfloat16").torch_dtype() is torch.bfloat16


def test_bad_options_are_refused():
    with pytest.raises(ValueError, match="dtype"):
        RuntimeOptions(dtype="half")
    with pytest.raises(ValueError, match="memory_budget_gb"):
        RuntimeOptions(memory_budget_gb=0)


def test_generators_repeat_their_seed():
    options = RuntimeOptions(seed=4)
    a = torch.randn(5, generator=options.generator())
    assert torch.equal(a, torch.randn(5, generator=options.generator(4)))
    assert not torch.equal(a, torch.randn(5, generator=options.generator(5)))


def test_settings_fill_the_options_and_an_explicit_device_wins(monkeypatch):
    for name in ("G4SPLAT_INPAINT_DEVICE", "G4SPLAT_INPAINT_DTYPE"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("G4SPLAT_INPAINT_VAE_SLICING", "1")
    monkeypatch.setenv("G4SPLAT_INPAINT_MEMORY_BUDGET_GB", "12.5")
    runtime = InpainterSettings().runtime("cuda")
    assert runtime == RuntimeOptions(device="cuda", vae_slicing=True, memory_budget_gb=12.5)
    monkeypatch.setenv("G4SPLAT_INPAINT_DEVICE", "cpu")
    monkeypatch.setenv("G4SPLAT_INPAINT_DTYPE", "bfloat16")
    runtime = InpainterSettings().runtime("cuda")
    assert runtime.device == "cpu" and runtime.dtype == "bfloat16"
    monkeypatch.setenv("G4SPLAT_INPAINT_DTYPE", "fp8")
    with pytest.raises(ValueError, match="inpaint_dtype"):
        InpainterSettings()


def test_the_runtime_settings_registry_and_weights_modules_load_no_torch():
    code = (
        "import sys\n"
        "import g4splat_inpainter.runtime, g4splat_inpainter.settings, g4splat_inpainter.weights\n"
        "import g4splat_inpainter.weights_cli, g4splat_inpainter.backends\n"
        "heavy = sorted(m for m in ('torch', 'diffusers', 'transformers') if m in sys.modules)\n"
        "assert not heavy, heavy\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
