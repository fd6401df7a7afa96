"""The native kernels on their own: every pixel written, binning, fused projection, build errors."""

from __future__ import annotations

import os
from dataclasses import replace

import pytest
import torch
from render_scenes import clear_random_scene, random_scene

from g4splat.render import RasterConfig, cpu_backend
from g4splat.render.cpu_backend import composite_cpu, project_surfels_cpu
from g4splat.render.projection import project_surfels
from g4splat.render.torch_backend import enumerate_pairs, evaluate_pairs


def projected(scene, config: RasterConfig, near: float = 0.01):
    return project_surfels(
        scene.means, scene.quats, scene.scales, scene.opacities, scene.world_to_camera, scene.K,
        scene.width, scene.height, near=near, far=1e10, alpha_min=config.alpha_min,
        lowpass_radius_px=config.lowpass_radius_px,
    )  # fmt: skip


def test_poisoned_buffers_are_all_overwritten(cpu_ext, seed):
    # 37x29 leaves partial tiles at the right and bottom; surfels only on the left half leave
    # tiles with no surfel at all.
    scene = random_scene(seed, 120, 37, 29).to(torch.float32)
    config = RasterConfig()
    with torch.no_grad():
        proj = projected(scene, config)
    rects = proj.rects.clone()
    rects[:, 2] = rects[:, 2].clamp_max(15)
    rects[rects[:, 0] > rects[:, 2]] = torch.tensor([0, 0, -1, -1], dtype=torch.int32)
    inputs = [proj.means2d, proj.transforms, scene.opacities, torch.cat([scene.colors, proj.normals], -1)]
    results = {}
    for poison in (True, False):
        leaves = [t.detach().clone().requires_grad_() for t in inputs]
        out = composite_cpu(*leaves, rects, proj.depths, scene.width, scene.height, config, 0.01, poison=poison)
        images = [out.channels, out.alpha, out.depth_sum, out.depth_median, out.distortion]
        sum(((i + 1.0) * image).sum() for i, image in enumerate(images)).backward()
        results[poison] = [image.detach() for image in images] + [leaf.grad for leaf in leaves]
    for tensor in results[True]:
        assert bool(torch.isfinite(tensor).all())
    for a, b in zip(results[True], results[False], strict=True):
        assert torch.equal(a, b)
    # The right half has no surfel: it is empty, not poisoned.
    assert torch.all(results[True][1][:, 16:] == 0)


def test_binning_lists_each_surfel_in_its_tiles_front_to_back(cpu_ext, seed):
    gen = torch.Generator().manual_seed(seed)
    n, width, height, tile = 300, 70, 45, 16
    x0 = torch.randint(-5, width, (n,), generator=gen)
    y0 = torch.randint(-5, height, (n,), generator=gen)
    rects = torch.stack(
        [x0, y0, x0 + torch.randint(0, 30, (n,), generator=gen), y0 + torch.randint(0, 30, (n,), generator=gen)], 1
    )
    rects[:, 0::2] = rects[:, 0::2].clamp(0, width - 1)
    rects[:, 1::2] = rects[:, 1::2].clamp(0, height - 1)
    culled = torch.rand(n, generator=gen) < 0.2
    rects[culled] = torch.tensor([0, 0, -1, -1])
    rects = rects.to(torch.int32)
    # Few distinct depths, so ties must fall back to the surfel index.
    depths = torch.randint(0, 20, (n,), generator=gen).float()
    order, offsets, isect = cpu_ext.bin_surfels(rects, depths, width, height, tile)

    visible = torch.nonzero(~culled).squeeze(1)
    expected_order = visible[torch.sort(depths[visible], stable=True).indices]
    assert torch.equal(order.long(), expected_order)
    tiles_x = -(-width // tile)
    for t in range(offsets.numel() - 1):
        ranks = isect[offsets[t] : offsets[t + 1]].long()
        assert torch.all(ranks[1:] > ranks[:-1]), "a tile list must follow the depth order"
        tx, ty = t % tiles_x, t // tiles_x
        r = rects[order.long()].long()
        touches = (
            (r[:, 0] // tile <= tx) & (r[:, 2] // tile >= tx) & (r[:, 1] // tile <= ty) & (r[:, 3] // tile >= ty)
        )
        assert torch.equal(ranks, torch.nonzero(touches).squeeze(1))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_fused_projection_matches_the_torch_projection(cpu_ext, seed, dtype):
    scene = random_scene(seed, 400, 64, 48, size_px=(1.0, 30.0)).to(dtype)
    config = RasterConfig()
    leaves_t = [t.detach().clone().requires_grad_() for t in (scene.means, scene.quats, scene.scales)]
    leaves_c = [t.detach().clone().requires_grad_() for t in (scene.means, scene.quats, scene.scales)]
    offset_t = torch.zeros(400, 2, dtype=dtype, requires_grad=True)
    offset_c = torch.zeros(400, 2, dtype=dtype, requires_grad=True)
    args = (scene.opacities, scene.world_to_camera, scene.K, scene.width, scene.height)
    ref = project_surfels(
        *leaves_t, *args, near=0.01, far=1e10, alpha_min=config.alpha_min,
        lowpass_radius_px=config.lowpass_radius_px, screen_offset=offset_t,
    )  # fmt: skip
    got = project_surfels_cpu(*leaves_c, *args, near=0.01, far=1e10, config=config, screen_offset=offset_c)

    # Relative to each quantity's scale: K p_c sums terms much larger than the result.
    eps = 1e-6 if dtype == torch.float32 else 1e-13
    for name in ("transforms", "means2d", "depths", "normals"):
        a, b = getattr(ref, name).detach(), getattr(got, name).detach()
        torch.testing.assert_close(b, a, rtol=10 * eps, atol=eps * float(a.abs().max()), msg=name)
    # Boxes are computed in float64 from float32 transforms rounded differently: a box edge on
    # an integer may land one pixel apart, rarely.
    mismatched = (got.rects != ref.rects).any(dim=1)
    assert int(mismatched.sum()) <= (2 if dtype == torch.float32 else 0)
    assert torch.equal(got.radii > 0, ref.radii > 0)

    gen = torch.Generator().manual_seed(seed)
    weights = [torch.randn(getattr(ref, n).shape, generator=gen, dtype=dtype) for n in ("transforms", "means2d", "depths", "normals")]
    for proj in (ref, got):
        loss = sum((w * getattr(proj, n)).sum() for w, n in zip(weights, ("transforms", "means2d", "depths", "normals")))
        loss.backward()
    grad_tol = {"rtol": 1e-4, "atol": 1e-4} if dtype == torch.float32 else {"rtol": 1e-10, "atol": 1e-10}
    for a, b, name in zip(leaves_t + [offset_t], leaves_c + [offset_c], ("means", "quats", "scales", "offset")):
        scale = float(a.grad.abs().max())
        torch.testing.assert_close(b.grad / scale, a.grad / scale, **grad_tol, msg=name)


def test_coverage_boxes_hold_every_pixel_a_surfel_reaches(cpu_ext, seed):
    """No pixel outside a surfel's box would have alpha >= alpha_min, for both projections."""
    scene = random_scene(seed, 60, 40, 30, size_px=(1.0, 25.0))
    # Five big surfels just in front of the camera: their disks reach the camera plane.
    near_points = torch.tensor(
        [[0.1, 0.05, 0.3], [-0.2, 0.1, 0.2], [0.0, 0.0, 0.5], [0.3, -0.1, 0.4], [0.0, 0.2, 0.25]], dtype=torch.float64
    )
    R, t = scene.world_to_camera[:3, :3], scene.world_to_camera[:3, 3]
    means, scales = scene.means.clone(), scene.scales.clone()
    means[:5] = (near_points - t) @ R
    scales[:5] = 0.5
    scene = replace(scene, means=means, scales=scales)
    config = RasterConfig()
    proj = projected(scene, config)
    full = torch.tensor([[0, 0, scene.width - 1, scene.height - 1]], dtype=torch.int32).expand(60, 4)
    with torch.no_grad():
        pairs = enumerate_pairs(full, proj.depths, scene.width, scene.height, torch.float64)
        terms = evaluate_pairs(pairs, proj.means2d, proj.transforms, scene.opacities, config, 0.01)
    reached = terms.hit
    assert int(reached[torch.isin(pairs.surfel, torch.arange(5))].sum()) > 0, "near surfels should cover pixels"
    cpu = project_surfels_cpu(
        scene.means, scene.quats, scene.scales, scene.opacities, scene.world_to_camera, scene.K,
        scene.width, scene.height, near=0.01, far=1e10, config=config,
    )  # fmt: skip
    for rects in (proj.rects, cpu.rects):
        box = rects.long()[pairs.surfel]
        x, y = pairs.x.long(), pairs.y.long()
        inside = (x >= box[:, 0]) & (x <= box[:, 2]) & (y >= box[:, 1]) & (y <= box[:, 3])
        assert bool(inside[reached].all())


def test_a_failed_build_fails_once_with_the_compiler_message(tmp_path, monkeypatch):
    broken = tmp_path / "broken.cpp"
    broken.write_text("#error this source is broken on purpose\n")
    monkeypatch.setattr(cpu_backend, "_SOURCES", [broken])
    monkeypatch.setattr(cpu_backend, "_extension", None)
    monkeypatch.setattr(cpu_backend, "_build_error", None)
    monkeypatch.setenv("G4SPLAT_EXTENSIONS_DIR", str(tmp_path / "build"))
    with pytest.raises(cpu_backend.CpuBackendUnavailable, match="broken on purpose"):
        cpu_backend.load_extension()
    calls = []
    monkeypatch.setattr("torch.utils.cpp_extension.load", lambda *a, **k: calls.append(a))
    with pytest.raises(cpu_backend.CpuBackendUnavailable, match="broken on purpose"):
        cpu_backend.load_extension()
    assert not calls, "the second call must not try to build again"
    assert not cpu_backend.has_cpu_backend()


def test_stale_build_lock_is_removed(tmp_path, monkeypatch):
    lock = tmp_path / "lock"
    lock.touch()
    cpu_backend._remove_stale_lock(tmp_path)
    assert lock.exists(), "a fresh lock belongs to a build in progress"
    old = lock.stat().st_mtime - 2 * cpu_backend._STALE_LOCK_SECONDS
    os.utime(lock, (old, old))
    cpu_backend._remove_stale_lock(tmp_path)
    assert not lock.exists()


def test_clear_scenes_are_clear(seed):
    """The margin guard of the parity tests does what it says."""
    from render_scenes import threshold_margins

    scene = clear_random_scene(seed, 80, 30, 24)
    assert min(threshold_margins(scene, RasterConfig()).values()) > 2e-5
