"""Chart alignment losses on analytic cases: constant maps, planes, a sphere, two views of a wall."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from charts_analytic import HEIGHT, WIDTH, plane_depth, wall_camera, wall_depth

from g4splat.charts.losses import (
    ChartPoints,
    alignment_loss,
    chart_structure,
    cross_chart_depth_errors,
    curvature_structure_loss,
    initial_matches,
    normal_structure_loss,
    sparse_fit_loss,
)
from g4splat.geometry.projection import camera_tensors


def test_fit_loss_is_confidence_times_error_minus_log_confidence():
    depth = torch.full((1, 6, 8), 2.0)
    confidence = torch.full((1, 6, 8), 3.0)
    points = [ChartPoints(uv=torch.tensor([[2.0, 3.0], [5.5, 1.5]]), depth=torch.tensor([2.5, 1.0]))]
    loss = sparse_fit_loss(depth, confidence, points, confidence_weighting=0.2)
    expected = np.mean([3.0 * 0.5, 3.0 * 1.0]) - 0.2 * math.log(3.0)
    assert float(loss) == pytest.approx(expected, rel=1e-6)
    empty = [ChartPoints(uv=torch.zeros(0, 2), depth=torch.zeros(0))]
    assert float(sparse_fit_loss(depth, confidence, empty, 0.2)) == 0.0


def test_learnt_confidence_settles_at_weighting_over_error():
    depth = torch.full((1, 4, 4), 2.0)
    logit = torch.zeros(1, 4, 4, requires_grad=True)
    points = [ChartPoints(uv=torch.tensor([[1.0, 1.0]]), depth=torch.tensor([2.05]))]
    optimizer = torch.optim.Adam([logit], lr=0.05)
    for _ in range(400):
        optimizer.zero_grad()
        sparse_fit_loss(depth, 1.0 + torch.exp(logit), points, confidence_weighting=0.2).backward()
        optimizer.step()
    assert float(1.0 + torch.exp(logit.detach()[0, 1, 1])) == pytest.approx(0.2 / 0.05, rel=0.02)


def _tensors(cams):
    K, w2c = camera_tensors(cams, torch.float64)
    return K, w2c


def test_normal_term_is_one_minus_cosine_between_planes():
    cam = wall_camera(0.0)
    K, _ = _tensors([cam])
    angle = np.radians(20.0)
    tilted = np.array([np.sin(angle), np.cos(angle), 0.0])
    flat = torch.from_numpy(wall_depth(cam))[None]
    slanted = torch.from_numpy(plane_depth(cam, tilted, 3.0))[None]
    same = normal_structure_loss(chart_structure(flat, K), chart_structure(flat, K))
    assert float(same) == pytest.approx(0.0, abs=1e-9)
    loss = normal_structure_loss(chart_structure(slanted, K), chart_structure(flat, K))
    assert float(loss) == pytest.approx(1.0 - math.cos(angle), rel=1e-4)


def test_curvature_term_of_a_sphere_against_a_plane_is_its_footprint_scaled_curvature():
    cam = wall_camera(0.0, width=80, height=60)
    K, _ = _tensors([cam])
    radius = 1.5
    centre = np.array([0.0, 3.0, 1.0])  # straight ahead, 3 m away
    origin, dirs = cam.pixel_rays()
    oc = origin - centre
    a = (dirs**2).sum(-1)
    b = 2.0 * (dirs @ oc)
    c = oc @ oc - radius**2
    sphere = (-b - np.sqrt(np.maximum(b * b - 4 * a * c, 0.0))) / (2 * a)
    hit = b * b - 4 * a * c > 0
    assert hit[20:40, 30:50].all()
    sphere_map = torch.from_numpy(np.where(hit, sphere, 3.0))[None]
    flat = torch.from_numpy(wall_depth(cam))[None]
    on_sphere = chart_structure(sphere_map, K)
    k = on_sphere.curvature[0, 25:35, 35:45].numpy()
    footprint = sphere_map[0, 25:35, 35:45].numpy() / cam.fx
    np.testing.assert_allclose(np.abs(k), 2.0 / radius * footprint, rtol=0.05)
    assert float(curvature_structure_loss(on_sphere, on_sphere)) == 0.0
    assert float(curvature_structure_loss(on_sphere, chart_structure(flat, K))) > 0.5 * (2.0 / radius) * 1.5 / cam.fx


def test_charts_of_one_wall_agree_and_a_shifted_chart_is_pulled_by_its_gap():
    cams = [wall_camera(0.0), wall_camera(1.0)]
    K, w2c = _tensors(cams)
    depth = torch.from_numpy(np.stack([wall_depth(c) for c in cams]))
    errors, seen = cross_chart_depth_errors(depth, K, w2c)
    assert errors.shape == (2, 2, HEIGHT, WIDTH)
    assert seen[1, 0].float().mean() > 0.3
    assert float(errors[seen].max()) < 1e-6, "the depth of a plane seen head-on is exact under bilinear sampling"

    matches = initial_matches(depth, K, w2c, threshold=0.5)
    assert matches[0, 0].all() and matches[1, 1].all()
    shifted = depth.clone()
    shifted[1] += 0.1  # both cameras look along +y: the second chart moves 10 cm farther
    loss = alignment_loss(shifted, K, w2c, matches)
    off_diagonal = matches[0, 1].sum() + matches[1, 0].sum()
    assert float(loss) == pytest.approx(0.1 * float(off_diagonal) / matches.numel(), rel=1e-3)
    assert float(alignment_loss(depth, K, w2c, matches)) == pytest.approx(0.0, abs=1e-7)

    near_only = initial_matches(shifted, K, w2c, threshold=0.05)
    assert not near_only[0, 1].any() and not near_only[1, 0].any() and near_only[0, 0].all()
