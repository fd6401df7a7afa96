from __future__ import annotations

import numpy as np
import pytest

from g4splat.synth.textures import (
    Material,
    MaterialKind,
    MaterialTable,
    albedo,
    linear_to_srgb8,
    srgb_to_linear,
)

_COLOURS = ((0.6, 0.3, 0.1), (0.2, 0.5, 0.8), (0.9, 0.9, 0.2))


def _patch(kind: MaterialKind, footprint: float, seed: int = 3):
    """A 3 m x 3 m patch of one material, 250 x 250 samples, seen at one pixel footprint."""
    table = MaterialTable.build([Material(kind, _COLOURS, 0.25, seed)])
    u, v = np.meshgrid(np.linspace(0.0, 3.0, 250), np.linspace(0.0, 3.0, 250))
    uv = np.column_stack([u.ravel(), v.ravel()])
    return albedo(table, np.zeros(len(uv), dtype=np.int64), uv, np.full(len(uv), footprint))


@pytest.mark.parametrize("kind", list(MaterialKind))
def test_every_pattern_is_textured_bounded_and_deterministic(kind):
    near = _patch(kind, 0.002)
    assert near.dtype == np.float32
    assert near.min() >= 0.0 and near.max() <= 1.0
    luminance = near @ np.array([0.2126, 0.7152, 0.0722], dtype=np.float32)
    assert luminance.std() / luminance.mean() > 0.04, "a pattern must not be a flat colour"
    assert np.array_equal(near, _patch(kind, 0.002))
    assert not np.array_equal(near, _patch(kind, 0.002, seed=4))


@pytest.mark.parametrize("kind", list(MaterialKind))
def test_patterns_blur_rather_than_alias_when_a_pixel_covers_a_lot(kind):
    near = _patch(kind, 0.002)
    far = _patch(kind, 2.0)
    assert far.std(axis=0).max() < 0.05 * near.std(axis=0).max()


@pytest.mark.parametrize("kind", list(MaterialKind))
def test_fading_detail_keeps_the_average_colour(kind):
    """A surface 1 m away and 6 m away (pixel footprints 2 mm and 12 mm) has one colour on
    average, so views from different distances agree photometrically."""
    near = _patch(kind, 0.002)
    far = _patch(kind, 0.012)
    assert np.abs(far.mean(axis=0) - near.mean(axis=0)).max() < 0.035


def test_materials_are_looked_up_per_point():
    table = MaterialTable.build(
        [
            Material(MaterialKind.PLASTER, _COLOURS, 0.5, 1),
            Material(MaterialKind.FABRIC, _COLOURS, 0.1, 2),
        ]
    )
    uv = np.random.default_rng(0).uniform(0, 1, (1000, 2))
    ids = np.arange(1000) % 2
    mixed = albedo(table, ids, uv, np.full(1000, 0.003))
    alone = albedo(table, np.ones(500, dtype=np.int64), uv[1::2], np.full(500, 0.003))
    assert np.array_equal(mixed[1::2], alone)


def test_srgb_round_trip():
    levels = np.arange(256) / 255.0
    linear = np.array([srgb_to_linear((c, c, c))[0] for c in levels])
    assert (
        np.abs(
            linear_to_srgb8(np.repeat(linear[:, None], 3, 1))[:, 0].astype(int) - np.arange(256)
        ).max()
        <= 1
    )
