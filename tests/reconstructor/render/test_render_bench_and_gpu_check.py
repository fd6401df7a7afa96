"""`g4splat bench raster` and `scripts/gpu_check.py` run end to end and print what they promise."""

from __future__ import annotations

import json
import subprocess
import sys


def test_bench_raster_reports_both_backends_and_their_ratio(cpu_ext, repo_root):
    proc = subprocess.run(
        [sys.executable, "-m", "g4splat", "bench", "raster", "--sizes", "40x30", "--counts", "400",
         "--backends", "cpu,torch", "--repeats", "2", "--warmup", "0"],
        capture_output=True, text=True, cwd=repo_root, timeout=300,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    doc = json.loads(proc.stdout)
    assert doc["benchmark"] == "raster"
    by_backend = {r["backend"]: r for r in doc["results"]}
    assert set(by_backend) == {"cpu", "torch"}
    for result in by_backend.values():
        assert "error" not in result, result
        assert result["ms_median"] > 0 and result["ms_min"] <= result["ms_median"]
        assert result["peak_rss_delta_mb"] >= 0
        assert result["visible_surfels"] > 0 and 0 < result["mean_alpha"] <= 1
    (ratio,) = doc["ratios"]
    expected = by_backend["torch"]["ms_median"] / by_backend["cpu"]["ms_median"]
    assert abs(ratio["speedup_vs_torch"] - expected) < 0.01 * expected + 0.01


def test_bench_raster_rejects_bad_arguments(repo_root):
    proc = subprocess.run(
        [sys.executable, "-m", "g4splat", "bench", "raster", "--sizes", "40by30"],
        capture_output=True, text=True, cwd=repo_root, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "--sizes" in proc.stderr


def test_gpu_check_runs_without_cuda_and_says_why_it_skipped(cpu_ext, repo_root):
    proc = subprocess.run(
        [sys.executable, str(repo_root / "scripts" / "gpu_check.py"), "--quick"],
        capture_output=True, text=True, cwd=repo_root, timeout=300,
    )  # fmt: skip
    doc = json.loads(proc.stdout)
    assert proc.returncode == (0 if doc["passed"] else 1)
    assert doc["reference_backend"] == "cpu"
    assert doc["cpu_vs_torch"]["passed"], doc["cpu_vs_torch"]["checks"]
    if not doc["environment"]["cuda_available"]:
        assert doc["gsplat_vs_reference"] == {"skipped": "no CUDA device"}
        assert doc["gsplat_timing"] == {"skipped": "no CUDA device"}
    if not doc["environment"]["cuda_available"]:
        assert "no CUDA device" in doc["inpainters"]["skipped"]


def test_gpu_check_times_tiny_inpainters_on_the_cpu(cpu_ext, repo_root):
    proc = subprocess.run(
        [sys.executable, str(repo_root / "scripts" / "gpu_check.py"), "--quick", "--inpainters", "tiny",
         "--inpainter-steps", "1"],
        capture_output=True, text=True, cwd=repo_root, timeout=600,
    )  # fmt: skip
    doc = json.loads(proc.stdout)
    rows = {row["backend"]: row for row in doc["inpainters"]["rows"]}
    assert set(rows) == {"see3d", "seva", "viewcrafter", "diffusers"}
    for name in ("see3d", "diffusers"):
        assert rows[name]["outputs_ok"] and rows[name]["seconds_per_request"] > 0, rows[name]
    for row in rows.values():
        assert "error" not in row, row
        assert "skipped" in row or row["outputs_ok"], row
