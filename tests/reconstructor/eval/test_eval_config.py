from __future__ import annotations

import subprocess
import sys

import pytest
from pydantic import ValidationError

from g4splat.config import resolve_config
from g4splat.eval.config import EvalConfig, MeshProtocol


def test_paper_defaults():
    config = resolve_config("paper").eval
    assert config.fscore_threshold_m == 0.05
    assert config.downsample_voxel_m == 0.02
    assert config.normal_samples == 200_000
    assert (config.ssim_window, config.ssim_sigma) == (11, 1.5)
    assert config.protocol is MeshProtocol.BOTH


def test_test_preset_samples_less():
    paper, test = resolve_config("paper").eval, resolve_config("test").eval
    assert test.samples < paper.samples
    assert test.normal_samples < paper.normal_samples
    assert test.fscore_threshold_m == paper.fscore_threshold_m


def test_overrides_are_validated():
    assert resolve_config("paper", {"eval": {"samples": 10}}).eval.samples == 10
    with pytest.raises(ValidationError):
        EvalConfig(samples=0)
    with pytest.raises(ValidationError):
        EvalConfig(threshold=0.1)


def test_both_expands_to_the_two_protocols():
    assert MeshProtocol.BOTH.members() == (MeshProtocol.REFERENCE, MeshProtocol.SAMPLES)
    assert MeshProtocol.SAMPLES.members() == (MeshProtocol.SAMPLES,)


def test_eval_command_module_loads_no_heavy_module():
    code = (
        "import sys, g4splat.commands.eval, g4splat.eval.config; "
        "print(sorted(m for m in ('torch', 'open3d', 'scipy.spatial') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
