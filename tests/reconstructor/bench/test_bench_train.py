"""`g4splat bench train` run tiny: the JSON's structure and the invariants its figures must keep.

No timing thresholds: only that every figure was measured (> 0), that each configuration's
parts add up to its whole iteration within a tolerance wide enough for a loaded machine, and
that the derived figures are computed from the reported ones.
"""

from __future__ import annotations

import json

import pytest

from g4splat.bench._train_timing import PARTS
from g4splat.bench.train import CONFIGURATIONS
from g4splat.charts.align_charts import CHART_PARTS
from g4splat.cli import main

# Parts and whole are timed in separate runs of a few ms each on a shared machine: at full size
# they agree within about 15 %, a tiny run on a loaded machine only within a factor (that still
# catches a part left out or counted twice).
SUM_FACTOR = 2.0


def within_factor(parts_ms: float, whole_ms: float) -> bool:
    return 1.0 / SUM_FACTOR <= parts_ms / whole_ms <= SUM_FACTOR


@pytest.fixture(scope="module")
def bench_doc(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "train.json"
    argv = ["bench", "train", "--width", "64", "--height", "48", "--surfels", "500", "--iterations", "5",
            "--warmup", "1", "--chart-resolution", "32", "--threads", "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    return json.loads(out.read_text())


def test_document_names_the_benchmark_and_its_settings(bench_doc):
    assert bench_doc["benchmark"] == "train"
    settings = bench_doc["settings"]
    assert (settings["width"], settings["height"], settings["surfels"]) == (64, 48, 500)
    assert settings["iterations"] == 5 and settings["torch_threads"] == 1 and settings["backend"] == "cpu"
    assert set(bench_doc["machine"]) >= {"platform", "cpus", "python"}


def test_every_configuration_has_every_part_and_positive_times(bench_doc):
    results = bench_doc["results"]
    assert results["raster_ms"] > 0
    assert set(results["configurations"]) == set(CONFIGURATIONS)
    for name, entry in results["configurations"].items():
        assert set(entry["parts_ms"]) == set(PARTS), name
        assert all(ms > 0 for ms in entry["parts_ms"].values()), (name, entry["parts_ms"])
        assert entry["iteration_ms"] > 0


def test_parts_add_up_to_the_whole_iteration(bench_doc):
    for name, entry in bench_doc["results"]["configurations"].items():
        total = sum(entry["parts_ms"].values())
        assert entry["parts_sum_ms"] == pytest.approx(total, abs=1e-2)
        assert entry["parts_sum_over_iteration"] == pytest.approx(total / entry["iteration_ms"], rel=1e-2)
        assert within_factor(total, entry["iteration_ms"]), (name, entry)


def test_headline_ratio_is_iteration_over_raster(bench_doc):
    results = bench_doc["results"]
    for entry in results["configurations"].values():
        assert entry["iteration_over_raster"] == pytest.approx(entry["iteration_ms"] / results["raster_ms"], rel=1e-2)


def test_components_report_forward_and_backward_and_where_they_lie(bench_doc):
    components = bench_doc["results"]["components"]
    assert set(components) == {"ssim", "normals_from_depth"}
    for entry in components.values():
        assert entry["forward_ms"] > 0 and entry["backward_ms"] > 0
        assert set(entry["within"]) <= set(PARTS)


def test_chart_iteration_by_part_and_whole(bench_doc):
    charts = bench_doc["results"]["charts"]
    # The longer side is the requested resolution, the aspect the training views'.
    assert (charts["resolution"], charts["width"], charts["height"]) == (32, 32, 24)
    assert set(charts["parts_ms"]) == set(CHART_PARTS)
    assert all(ms > 0 for ms in charts["parts_ms"].values())
    assert charts["parts_sum_ms"] == pytest.approx(sum(charts["parts_ms"].values()), abs=1e-2)
    assert within_factor(charts["parts_sum_ms"], charts["iteration_ms"]), charts


def test_stdout_carries_the_same_document(tmp_path, capsys):
    out = tmp_path / "train.json"
    argv = ["bench", "train", "--width", "32", "--height", "24", "--surfels", "200", "--iterations", "1",
            "--warmup", "0", "--chart-resolution", "16", "--threads", "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    assert json.loads(capsys.readouterr().out) == json.loads(out.read_text())


@pytest.mark.parametrize("flag,value", [("--surfels", "0"), ("--iterations", "0"), ("--chart-resolution", "4")])
def test_bad_arguments_are_refused(flag, value, capsys):
    assert main(["bench", "train", flag, value]) != 0
    assert "error" in capsys.readouterr().err


def test_only_charts_times_the_chart_iteration_alone(tmp_path):
    out = tmp_path / "charts.json"
    argv = ["bench", "train", "--only", "charts", "--iterations", "1", "--warmup", "0",
            "--chart-resolution", "16", "--threads", "1", "--out", str(out)]  # fmt: skip
    assert main(argv) == 0
    doc = json.loads(out.read_text())
    assert doc["settings"]["sections"] == ["charts"]
    assert set(doc["results"]) == {"charts"}
    assert set(doc["results"]["charts"]["parts_ms"]) == set(CHART_PARTS)
