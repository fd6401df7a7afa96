from __future__ import annotations

import numpy as np
import pytest
import torch
from g4splat_shared.camera import Camera, intrinsics_from_fov, look_at

from g4splat.config import resolve_config
from g4splat.render import RasterBackend, RasterConfig, rasterize_surfels
from g4splat.render.surfel_model import SurfelModel
from g4splat.render.views import TrainView
from g4splat.train.config import TrainConfig
from g4splat.train.init_from_points import surfels_from_points
from g4splat.train.trainer import compute_losses, prepare_supervision, train_surfels

W, H = 24, 18
TORCH = RasterConfig(backend=RasterBackend.TORCH)


def camera(eye) -> Camera:
    return Camera(
        K=intrinsics_from_fov(W, H, 60), width=W, height=H,
        world_to_camera=look_at(np.asarray(eye, dtype=float), np.zeros(3), np.array([0.0, -1.0, 0.0])),
    )  # fmt: skip


def plane_grid() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Points, colours and normals of a colourful 7 x 6 grid on the plane z = 0."""
    u, v = np.meshgrid(np.linspace(-1, 1, 7), np.linspace(-0.8, 0.8, 6))
    points = np.stack([u.ravel(), v.ravel(), np.zeros(u.size)], axis=1)
    colours = np.stack([0.5 + 0.4 * np.sin(3 * u.ravel()), 0.5 + 0.4 * np.cos(2 * v.ravel()), np.full(u.size, 0.3)], 1)
    normals = np.tile([0.0, 0.0, -1.0], (u.size, 1))
    return points, colours, normals


def render_view(model: SurfelModel, cam: Camera) -> TrainView:
    out = rasterize_surfels(
        model.means, model.quats, model.scales, model.opacities, model.sh,
        torch.tensor(cam.world_to_camera, dtype=torch.float32), torch.tensor(cam.K, dtype=torch.float32),
        W, H, sh_degree=0, backend=RasterBackend.TORCH,
    )  # fmt: skip
    return TrainView(cam, out.rgb.detach().clamp(0, 1), depth=out.depth_expected[..., 0].detach(), name=str(cam.center))


@pytest.fixture(scope="module")
def scene() -> tuple[list[TrainView], np.ndarray, list[Camera]]:
    points, colours, normals = plane_grid()
    target = surfels_from_points(points, colours, normals, sh_degree=0)
    with torch.no_grad():
        target.opacity_logits.fill_(3.0)
    cams = [camera([0.3 * i - 0.3, 0.1, -2.0]) for i in range(3)]
    return [render_view(target, c) for c in cams], points, cams


def initial_model(views: list[TrainView], points: np.ndarray, cams: list[Camera]) -> SurfelModel:
    """Surfels off the first target image: jittered points, its colours, estimated normals."""
    uv, _ = cams[0].project(points)
    px = np.clip(np.round(uv).astype(int), 0, [W - 1, H - 1])
    colours = views[0].image.numpy()[px[:, 1], px[:, 0]]
    jitter = np.random.default_rng(0).normal(scale=0.03, size=points.shape)
    return surfels_from_points(points + jitter, colours, None, cameras=cams, sh_degree=1)


def no_densify(**kw) -> TrainConfig:
    settings = {"iterations": 50, "history_interval": 1, "densify_from": 1000, "densify_until": 1000}
    return TrainConfig(**(settings | kw))


def test_fit_reduces_the_rgb_loss_clearly(scene):
    views, points, cams = scene
    result = train_surfels(initial_model(views, points, cams), views, no_densify(), seed=0, raster=TORCH)
    rgb = [record.losses.rgb for record in result.history]
    assert len(rgb) == 50 and result.iterations == 50 and not result.stopped
    # Mean over three consecutive iterations: one pass over the three views.
    assert np.mean(rgb[-3:]) < np.mean(rgb[:3]) / 3, rgb
    assert result.final_losses == result.history[-1].losses
    assert result.backend is RasterBackend.TORCH
    assert result.model.active_sh_degree == 0  # the paper schedule raises it at 1000
    assert np.isclose(result.extent, 1.1 * 0.3)


@pytest.fixture
def deterministic_torch():
    """The torch backend's backward accumulates through advanced indexing, reproducible only
    in torch's deterministic mode (the native cpu backend is deterministic on its own)."""
    before = torch.are_deterministic_algorithms_enabled(), torch.is_deterministic_algorithms_warn_only_enabled()
    torch.use_deterministic_algorithms(True)
    yield
    torch.use_deterministic_algorithms(before[0], warn_only=before[1])


def test_training_is_reproducible_for_a_seed(scene, deterministic_torch):
    views, points, cams = scene
    cfg = TrainConfig(iterations=24, history_interval=6, densify_from=5, densify_until=20,
                      densification_interval=5, densify_grad_threshold=1e-6, opacity_reset_interval=15,
                      sh_increase_interval=8)  # fmt: skip
    a = train_surfels(initial_model(views, points, cams), views, cfg, seed=3, raster=TORCH)
    b = train_surfels(initial_model(views, points, cams), views, cfg, seed=3, raster=TORCH)
    c = train_surfels(initial_model(views, points, cams), views, cfg, seed=4, raster=TORCH)
    assert a.densifications and a.densifications[0].cloned + a.densifications[0].split > 0
    assert a.model.num_surfels > 42 and a.model.num_surfels == b.model.num_surfels
    for name in SurfelModel.PARAMETER_NAMES:
        assert torch.equal(getattr(a.model, name), getattr(b.model, name)), name
    assert a.history == b.history
    assert a.model.num_surfels != c.model.num_surfels or not torch.equal(a.model.means, c.model.means)
    assert a.model.active_sh_degree == 1  # raised at iterations 8, 16, 24, capped at the model's 1


def test_no_opacity_reset_without_iterations_left_to_recover(scene):
    views, points, cams = scene
    # The last iteration is a reset iteration inside the densification window (a short retrain
    # on the train section's schedule): a reset there would end on see-through surfels.
    cfg = TrainConfig(
        iterations=10, densify_from=5, densify_until=15, densification_interval=1000, opacity_reset_interval=10,
        opacity_reset_value=0.01,
    )
    result = train_surfels(initial_model(views, points, cams), views, cfg, seed=0, raster=TORCH)
    assert float(result.model.opacities.max()) > 0.05
    # With an interval left after it, the reset happens and the surfels recover from 0.01.
    longer = cfg.model_copy(update={"iterations": 20})
    reset = train_surfels(initial_model(views, points, cams), views, longer, seed=0, raster=TORCH)
    assert float(reset.model.opacities.max()) < float(result.model.opacities.max())
    assert float(reset.model.opacities.max()) > 0.01


def test_structure_loss_pulls_depth_to_the_supervision(scene):
    views, points, cams = scene
    # Supervision says the plane is 0.2 closer to the cameras than the surfels start.
    shifted = [TrainView(v.camera, v.image, depth=v.depth - 0.2, name=v.name) for v in views]
    cfg = no_densify(
        iterations=40, lambda_dssim=0.0, structure_initial_factor=4.0, structure_min_factor=4.0,
        structure_depth_weight=1.0, lambda_anisotropy=0.0, position_lr_init=0.02, position_lr_final=0.02,
    )  # fmt: skip
    result = train_surfels(initial_model(views, points, cams), shifted, cfg, seed=0, raster=TORCH)
    assert result.history[-1].losses.depth < 0.5 * result.history[0].losses.depth
    assert result.model.means[:, 2].mean() < -0.05


def test_losses_follow_the_schedule_and_view_weight(scene):
    views, points, cams = scene
    model = initial_model(views, points, cams)
    # The paper's weights: both 2DGS regularisers non-zero, so the schedule shows in both.
    cfg = TrainConfig(regularizer_weights="g4splat_paper")
    supervision = prepare_supervision(views[0], torch.device("cpu"))
    K = torch.tensor(views[0].camera.K, dtype=torch.float32)

    def losses(view: TrainView, iteration: int):
        out = rasterize_surfels(
            model.means, model.quats, model.scales, model.opacities, model.sh,
            torch.tensor(view.camera.world_to_camera, dtype=torch.float32), K, W, H,
            sh_degree=0, backend=RasterBackend.TORCH,
        )  # fmt: skip
        return compute_losses(out, view, supervision, model, iteration, cfg, 1.0, torch.Generator().manual_seed(0))

    early, late = losses(views[0], 100), losses(views[0], 5000)
    assert early.distortion == 0 and early.normal_consistency == 0 and early.depth_order == 0
    assert late.distortion > 0 and late.normal_consistency > 0 and late.depth_order >= 0
    generated = TrainView(views[0].camera, views[0].image, depth=views[0].depth, weight=0.01)
    g = losses(generated, 100)
    assert torch.isclose(g.rgb, early.rgb)
    assert torch.isclose(early.total - g.total, 0.99 * early.rgb, atol=1e-6)


def test_should_stop_and_progress(scene):
    views, points, cams = scene
    calls: list[tuple[float, str]] = []
    polls = iter(range(100))
    result = train_surfels(
        initial_model(views, points, cams), views, no_densify(history_interval=2), seed=0, raster=TORCH,
        progress=lambda f, m: calls.append((f, m)), should_stop=lambda: next(polls) >= 5,
    )  # fmt: skip
    assert result.stopped and result.iterations == 5
    assert result.history[-1].iteration == 5
    assert [round(f, 2) for f, _ in calls] == [0.04, 0.08]


def test_train_presets():
    paper, cpu, test = (resolve_config(p).train for p in ("paper", "cpu", "test"))
    assert paper.iterations == 7000 and paper.downscale == 1.0
    assert 1500 <= cpu.iterations <= 2500 and cpu.downscale == 2.0
    assert test.iterations <= 100
    for cfg in (paper, cpu, test):
        assert cfg.densify_from < cfg.densify_until <= cfg.iterations
        assert cfg.normal_consistency_from < cfg.iterations and cfg.distortion_from < cfg.iterations
    assert (paper.dist_weight(), paper.normal_weight()) == (0.0, 0.05), "the released code's weights measured better"
    stated = TrainConfig(regularizer_weights="g4splat_paper")
    assert (stated.dist_weight(), stated.normal_weight()) == (500.0, 0.25)
    assert TrainConfig(lambda_dist=7.0).dist_weight() == 7.0
