"""The `matcha` front-end on the analytic box room: ingest .. depth_init .. charts, then supervision."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from g4splat_shared.enums import Method, Preset
from g4splat_shared.scene_io import SparsePoints, write_colmap_text

from fixtures import box_room
from g4splat.charts.chart_set import ChartSet
from g4splat.charts.supervision import with_chart_supervision
from g4splat.config import resolve_config
from g4splat.depth_init.files import InitialDepths
from g4splat.job.context import JobContext
from g4splat.job.runner import run_stages
from g4splat.methods.registry import stages_for
from g4splat.render.views import TrainView

WIDTH, HEIGHT = 96, 72


@pytest.fixture(scope="module")
def front_end(tmp_path_factory):
    """A posed scene with exact sparse points, run through the matcha stages up to `charts`."""
    root = box_room.write_scene(tmp_path_factory.mktemp("scene"), count=12, width=WIDTH, height=HEIGHT, train=4)
    cams = box_room.orbit_cameras(12, WIDTH, HEIGHT)
    rng = np.random.default_rng(0)
    xyz = np.concatenate(
        [c.unproject_depth(box_room.render(c)[1]).reshape(-1, 3)[rng.choice(WIDTH * HEIGHT, 150)] for c in cams]
    )
    n = len(xyz)
    points = SparsePoints(xyz=xyz, rgb=np.full((n, 3), 128), error=np.zeros(n), ids=np.arange(1, n + 1))
    write_colmap_text(root / "sparse" / "0", cams, points=points)

    stages = stages_for(Method.MATCHA)
    names = [s.name for s in stages]
    assert names.index("depth_init") < names.index("charts") < names.index("train")
    out = tmp_path_factory.mktemp("out")
    ctx = JobContext(
        scene_dir=root,
        out_dir=out,
        config=resolve_config(Preset.TEST, {"depth_init": {"weights_dir": str(out / "no_weights")}}),
        method=Method.MATCHA,
        preset=Preset.TEST,
        seed=0,
    )
    manifest = run_stages(ctx, stages[: names.index("charts") + 1])
    return root, out, manifest


def _truth(root, name: str) -> np.ndarray:
    return np.load(root / "gt" / "depth" / name.replace(".png", ".npy"))


def test_depth_init_publishes_aligned_metric_depth_and_notes_the_fallback(front_end):
    root, out, manifest = front_end
    assert any("plane-sweep stereo (mvs)" in note for note in manifest.notes)
    initial = InitialDepths.load(out)
    assert initial.backend == "mvs" and len(initial.views) == 4
    for view in initial.views:
        depth = view.aligned.depth
        assert depth.shape == (HEIGHT, WIDTH) and view.aligned.fit is not None
        valid = np.isfinite(depth)
        assert valid.mean() > 0.1, "stereo keeps the depths its neighbours confirm"
        truth = _truth(root, view.name)
        assert np.median(np.abs(depth[valid] - truth[valid]) / truth[valid]) < 0.03
    summary = next(s for s in manifest.stages if s.name == "depth_init").summary
    assert summary["aligned_views"] == 4


def test_charts_are_dense_close_to_the_truth_and_count_visibility(front_end):
    root, out, manifest = front_end
    charts = ChartSet.load(out)
    assert len(charts.charts) == 4
    for chart in charts.charts:
        assert (chart.camera.width, chart.camera.height) == (32, 24)
        assert np.isfinite(chart.depth).all() and (chart.depth > 0).all()
        truth = box_room.render(chart.camera)[1]
        assert np.median(np.abs(chart.depth - truth) / truth) < 0.05
        inner = chart.normals[1:-1, 1:-1]
        np.testing.assert_allclose(np.linalg.norm(inner, axis=-1), 1.0, atol=1e-4)
        assert chart.visibility.dtype == np.int32 and 0 <= chart.visibility.min() <= chart.visibility.max() <= 3
        assert chart.visibility.mean() > 0.3, "neighbouring training views overlap"
        assert (chart.confidence >= 1.0).all()
    summary = next(s for s in manifest.stages if s.name == "charts").summary
    assert summary["charts"] == 4 and summary["resolution"] == [32, 24]


def test_chart_set_round_trips(front_end, tmp_path):
    _, out, _ = front_end
    charts = ChartSet.load(out)
    charts.save(tmp_path)
    again = ChartSet.load(tmp_path)
    for a, b in zip(charts.charts, again.charts):
        assert a.name == b.name and a.camera.width == b.camera.width
        np.testing.assert_array_equal(a.depth, b.depth)
        np.testing.assert_array_equal(a.visibility, b.visibility)
        np.testing.assert_array_equal(a.measured, b.measured)


def test_training_views_get_the_chart_depth_and_normals_at_their_own_size(front_end):
    _, out, _ = front_end
    charts = ChartSet.load(out)
    chart = charts.charts[0]
    camera = chart.camera.resized(48, 36)
    view = TrainView(camera=camera, image=torch.zeros(36, 48, 3), name=chart.name)
    other = TrainView(camera=camera.with_pose(np.eye(4)), image=torch.zeros(36, 48, 3), name="not_a_chart.png")
    supervised, untouched = with_chart_supervision([view, other], charts)
    assert untouched.depth is None and untouched.normals is None and untouched.supervision_mask is None
    assert supervised.depth.shape == (36, 48) and supervised.normals.shape == (36, 48, 3)
    finite = torch.isfinite(supervised.depth)
    assert finite.float().mean() > 0.95
    lo, hi = chart.depth.min(), chart.depth.max()
    assert float(supervised.depth[finite].min()) >= lo - 1e-4 and float(supervised.depth[finite].max()) <= hi + 1e-4
    # Only pixels whose chart began from measured (not hole-filled) depth supervise.
    mask = supervised.supervision_mask
    assert 0.0 < float(mask.float().mean()) < 1.0
    assert abs(float(mask.float().mean()) - float(chart.measured.mean())) < 0.1
