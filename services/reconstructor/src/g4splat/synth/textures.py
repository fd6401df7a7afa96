"""Procedural albedo: wood, planks, tiles, wallpaper, fabric, brick and more.

A texture is a pure function of a surface point's 2D coordinates (metres, from
`MeshPart.corner_uv`) and the pixel's footprint there (metres), so it is the same from every
view up to the blur of distance. Colours are linear RGB in [0, 1].
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

from g4splat.synth.noise import band_weight, fbm, grid_lines, hash2, smoothstep

RGB = tuple[float, float, float]


class MaterialKind(str, Enum):
    WOOD = "wood"
    PLANKS = "planks"
    TILES = "tiles"
    WALLPAPER = "wallpaper"
    FABRIC = "fabric"
    PLASTER = "plaster"
    BRICK = "brick"
    METAL = "metal"
    FOLIAGE = "foliage"
    ARTWORK = "artwork"
    BOOK = "book"
    RUG = "rug"
    CERAMIC = "ceramic"


@dataclass(frozen=True)
class Material:
    """One procedural surface.

    Attributes:
        kind: which pattern.
        colors: three linear RGB colours the pattern mixes (their roles depend on `kind`).
        scale: the pattern's size in metres: plank width, tile, motif cell, plaid period,
            a book's height.
        seed: decorrelates materials of one kind.
    """

    kind: MaterialKind
    colors: tuple[RGB, RGB, RGB]
    scale: float
    seed: int


def srgb_to_linear(rgb: Sequence[float]) -> RGB:
    """sRGB-encoded colour (as picked by eye) to linear, with the standard transfer curve."""
    c = np.asarray(rgb, dtype=np.float64)
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return (float(lin[0]), float(lin[1]), float(lin[2]))


def _srgb_table(levels: int) -> np.ndarray:
    c = np.linspace(0.0, 1.0, levels)
    srgb = np.where(c <= 0.0031308, 12.92 * c, 1.055 * np.power(c, 1 / 2.4) - 0.055)
    return np.round(srgb * 255.0).astype(np.uint8)


_SRGB_LEVELS = 8192
_SRGB_TABLE = _srgb_table(_SRGB_LEVELS)


def linear_to_srgb8(rgb: np.ndarray) -> np.ndarray:
    """[..., 3] linear colour to 8-bit sRGB (clipped), through a fine lookup table."""
    index = (np.clip(rgb, 0.0, 1.0) * (_SRGB_LEVELS - 1) + 0.5).astype(np.int32)
    return _SRGB_TABLE[index]


def _mix(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    return a + (b - a) * t[:, None]


@dataclass(frozen=True)
class _Samples:
    """Per-point inputs of a pattern: all arrays [n] except colors [n, 3, 3]."""

    u: np.ndarray
    v: np.ndarray
    footprint: np.ndarray
    colors: np.ndarray
    scale: np.ndarray
    seed: np.ndarray

    @property
    def c0(self) -> np.ndarray:
        return self.colors[:, 0]

    @property
    def c1(self) -> np.ndarray:
        return self.colors[:, 1]

    @property
    def c2(self) -> np.ndarray:
        return self.colors[:, 2]


def _fade(pattern: np.ndarray, mean: float, weight: np.ndarray) -> np.ndarray:
    """`pattern` where resolved (weight 1), its area average where not (weight 0)."""
    return mean + weight * (pattern - mean)


def _motif(x: np.ndarray, y: np.ndarray, jitter: np.ndarray, soft: np.ndarray) -> np.ndarray:
    """Wallpaper motif coverage in a cell, x, y in [-0.5, 0.5): diamond ring, dot, petals."""
    diamond = np.abs(np.abs(x) + np.abs(y) * 0.8 - (0.32 + 0.06 * jitter))
    ring = np.clip((0.045 - diamond) / soft + 0.5, 0.0, 1.0)
    dot = np.clip((0.09 + 0.05 * jitter - np.hypot(x, y)) / soft + 0.5, 0.0, 1.0)
    petals = np.clip((0.06 - np.hypot(np.abs(x) - 0.5, y)) / soft + 0.5, 0.0, 1.0)
    return np.maximum(np.maximum(ring, dot), petals)


def _plaid(fu: np.ndarray, fv: np.ndarray, soft: np.ndarray) -> np.ndarray:
    """Plaid coverage; fu, fv: distance to the middle of the period, in periods [0, 0.5]."""
    band_u = np.clip((0.14 - fu) / soft + 0.5, 0.0, 1.0)
    band_v = np.clip((0.14 - fv) / soft + 0.5, 0.0, 1.0)
    thin = np.clip((0.02 - np.abs(fu - 0.3)) / soft + 0.5, 0.0, 1.0)
    return np.clip(0.45 * band_u + 0.45 * band_v + 0.5 * thin, 0.0, 1.0)


def _coverage_mean(shape: Callable[..., np.ndarray], *extra: float) -> float:
    """Area average of a cell pattern, by sampling one cell finely."""
    grid = (np.arange(512) + 0.5) / 512 - 0.5
    x, y = np.meshgrid(grid, grid)
    args = [np.full_like(x, e) for e in extra]
    return float(shape(x, y, *args, np.full_like(x, 1e-3)).mean())


_MOTIF_MEAN = _coverage_mean(_motif, 0.5)
_PLAID_MEAN = _coverage_mean(lambda x, y, soft: _plaid(np.abs(x), np.abs(y), soft))


def _veins(marble: np.ndarray) -> np.ndarray:
    """Thin bright veins where fbm noise crosses its middle value."""
    return smoothstep(0.82, 0.97, 1.0 - np.abs(2.0 * marble - 1.0))


def _noise_mean(shape: Callable[[np.ndarray], np.ndarray]) -> float:
    """Average of a function of resolved fbm noise, by sampling it widely."""
    x, y = np.meshgrid(np.linspace(0.0, 97.0, 300), np.linspace(0.0, 89.0, 300))
    noise = fbm(x.ravel(), y.ravel(), 1, np.full(x.size, 1e-4), 5)
    return float(shape(noise).mean())


# E[((1 + sin t) / 2)^3] = (1 + 3 E[sin^2 t]) / 8.
_CUBED_SINE_MEAN = 0.3125
_VEIN_MEAN = _noise_mean(_veins)


def _grain(u: np.ndarray, v: np.ndarray, fp: np.ndarray, seed: np.ndarray) -> np.ndarray:
    """Wood grain in [0, 1]: warped lines running along u, long streaks, fine pores."""
    warp = fbm(u * 1.2, v * 5.0, seed, fp * 5.0, 3)
    lines = (0.5 + 0.5 * np.sin(2 * np.pi * (v * 38.0 + 7.0 * warp))) ** 3
    lines = _fade(lines, _CUBED_SINE_MEAN, band_weight(38.0, fp))
    streaks = fbm(u * 0.6, v * 28.0, seed + 11, fp * 28.0, 3)
    # Centred on 0.5 so that the contrast curve applied later keeps the mean as detail fades.
    return np.clip(0.45 * (lines + 0.5 - _CUBED_SINE_MEAN) + 0.55 * streaks, 0.0, 1.0)


def _wood(s: _Samples) -> np.ndarray:
    g = _grain(s.u / s.scale * 0.5, s.v / s.scale * 0.5, s.footprint / s.scale * 0.5, s.seed)
    col = _mix(s.c0, s.c1, smoothstep(0.25, 0.75, g))
    return col * (0.88 + 0.24 * fbm(s.u * 6, s.v * 6, s.seed + 3, s.footprint * 6, 3))[:, None]


def _planks(s: _Samples) -> np.ndarray:
    width = s.scale
    length = 7.0 * width
    row = np.floor(s.v / width)
    along = s.u + hash2(row, 0, s.seed) * length
    column = np.floor(along / length)
    tint = 0.5 + band_weight(1.0 / width, s.footprint) * (hash2(row, column, s.seed + 5) - 0.5)
    light = _mix(s.c1, s.c2, tint)
    dark = _mix(s.c0, s.c1, tint * 0.5)
    local_u = along - column * length + hash2(row, column, s.seed + 9) * 10.0
    local_v = s.v - row * width + hash2(column, row, s.seed + 13) * 10.0
    g = _grain(local_u * 2.0, local_v * 2.0, s.footprint * 2.0, s.seed + row.astype(np.int64))
    col = _mix(dark, light, smoothstep(0.2, 0.8, g))
    seams = np.maximum(
        grid_lines(s.v, width, 0.004, s.footprint), grid_lines(along, length, 0.004, s.footprint)
    )
    return col * (1.0 - 0.7 * seams)[:, None]


def _tiles(s: _Samples) -> np.ndarray:
    size = s.scale
    iu, iv = np.floor(s.u / size), np.floor(s.v / size)
    tint = 0.5 + band_weight(1.0 / size, s.footprint) * (hash2(iu, iv, s.seed) - 0.5)
    base = _mix(s.c0, s.c1, tint)
    k = 2.5 / size
    m = fbm(s.u * k, s.v * k, s.seed + 7, s.footprint * k, 5)
    veins = _fade(_veins(m), _VEIN_MEAN, band_weight(k * 4, s.footprint))
    col = _mix(base, s.c2, 0.75 * veins)
    col = col * (0.92 + 0.16 * fbm(s.u * 30, s.v * 30, s.seed + 1, s.footprint * 30, 2))[:, None]
    grout = np.maximum(
        grid_lines(s.u, size, 0.006, s.footprint), grid_lines(s.v, size, 0.006, s.footprint)
    )
    grout_color = 0.35 * (s.c0 + s.c1)
    return _mix(col, grout_color, grout)


def _wallpaper(s: _Samples) -> np.ndarray:
    cell = s.scale
    column = np.floor(s.u / cell)
    shifted = s.v + 0.5 * cell * (column % 2)
    row = np.floor(shifted / cell)
    x = s.u / cell - column - 0.5
    y = shifted / cell - row - 0.5
    soft = np.maximum(s.footprint / cell, 1e-3)
    jitter = 0.5 + band_weight(1.0 / cell, s.footprint) * (hash2(column, row, s.seed) - 0.5)
    motif = _fade(_motif(x, y, jitter, soft), _MOTIF_MEAN, band_weight(6.0 / cell, s.footprint))
    stripe = 0.5 + 0.5 * np.cos(2 * np.pi * s.u / cell * 4.0)
    stripe = 0.25 * _fade(stripe, 0.5, band_weight(4.0 / cell, s.footprint))
    base = _mix(s.c0, s.c2, stripe)
    col = _mix(base, s.c1 * (0.8 + 0.4 * jitter)[:, None], motif)
    paper = fbm(s.u * 1.5, s.v * 1.5, s.seed + 2, s.footprint * 1.5, 6)
    return col * (0.8 + 0.4 * paper)[:, None]


def _fabric(s: _Samples) -> np.ndarray:
    period = s.scale
    soft = np.maximum(s.footprint / period, 1e-3)
    fu = np.abs((s.u / period) % 1.0 - 0.5)
    fv = np.abs((s.v / period) % 1.0 - 0.5)
    plaid = _fade(_plaid(fu, fv, soft), _PLAID_MEAN, band_weight(4.0 / period, s.footprint))
    col = _mix(s.c0, s.c1, plaid)
    weave = np.sin(2 * np.pi * s.u * 250) * np.sin(2 * np.pi * s.v * 250)
    weave = 1.0 + 0.12 * weave * band_weight(250.0, s.footprint)
    mottle = fbm(s.u * 5, s.v * 5, s.seed, s.footprint * 5, 5)
    return col * ((0.78 + 0.44 * mottle) * weave)[:, None]


def _plaster(s: _Samples) -> np.ndarray:
    k = 1.0 / s.scale
    broad = fbm(s.u * k, s.v * k, s.seed, s.footprint * k, 7)
    stains = smoothstep(0.6, 0.85, fbm(s.u * 0.7, s.v * 0.7, s.seed + 3, s.footprint * 0.7, 4))
    stipple = fbm(s.u * 60.0, s.v * 60.0, s.seed + 5, s.footprint * 60.0, 2)
    col = _mix(s.c0, s.c1, 0.5 * stains)
    return col * (0.75 + 0.35 * broad + 0.15 * stipple)[:, None]


def _brick(s: _Samples) -> np.ndarray:
    course, length, mortar = 0.075 * s.scale, 0.225 * s.scale, 0.011 * s.scale
    row = np.floor(s.v / course)
    along = s.u + 0.5 * length * (row % 2)
    column = np.floor(along / length)
    tint = 0.5 + band_weight(1.0 / course, s.footprint) * (hash2(column, row, s.seed) - 0.5)
    col = _mix(s.c0, s.c1, tint)
    rough = fbm(s.u * 40, s.v * 40, s.seed + 1, s.footprint * 40, 3)
    col = col * (0.8 + 0.4 * rough)[:, None]
    lines = np.maximum(
        grid_lines(s.v, course, mortar, s.footprint), grid_lines(along, length, mortar, s.footprint)
    )
    return _mix(col, s.c2, lines)


def _metal(s: _Samples) -> np.ndarray:
    brushed = fbm(s.u * 2.0, s.v * 160.0, s.seed, s.footprint * 160.0, 3)
    smudge = fbm(s.u * 3.0, s.v * 3.0, s.seed + 1, s.footprint * 3.0, 3)
    col = _mix(s.c0, s.c1, smudge)
    return col * (0.8 + 0.4 * brushed)[:, None]


def _foliage(s: _Samples) -> np.ndarray:
    k = 1.0 / s.scale
    leaves = fbm(s.u * k, s.v * k, s.seed, s.footprint * k, 4)
    col = _mix(s.c0, s.c1, smoothstep(0.3, 0.7, leaves))
    veins = 1.0 - np.abs(
        2.0 * fbm(s.u * k * 2, s.v * k * 2, s.seed + 1, s.footprint * k * 2, 3) - 1.0
    )
    col = _mix(col, s.c2, 0.5 * smoothstep(0.85, 0.97, veins) * band_weight(k * 8, s.footprint))
    shade = fbm(s.u * k * 0.5, s.v * k * 0.5, s.seed + 2, s.footprint * k * 0.5, 2)
    return col * (0.7 + 0.6 * shade)[:, None]


def _artwork(s: _Samples) -> np.ndarray:
    k = 1.0 / s.scale
    qx = fbm(s.u * k, s.v * k, s.seed, s.footprint * k, 4)
    qy = fbm(s.u * k + 5.2, s.v * k + 1.3, s.seed + 1, s.footprint * k, 4)
    n = fbm(s.u * k + 3.0 * qx, s.v * k + 3.0 * qy, s.seed + 2, s.footprint * k * 3.0, 5)
    t = smoothstep(0.3, 0.7, n)
    col = np.where((t < 0.5)[:, None], _mix(s.c0, s.c1, t * 2), _mix(s.c1, s.c2, t * 2 - 1))
    blob = hash2(np.floor(s.u * k * 1.5), np.floor(s.v * k * 1.5), s.seed + 3)
    cx = (s.u * k * 1.5) % 1.0 - 0.5
    cy = (s.v * k * 1.5) % 1.0 - 0.5
    soft = np.maximum(s.footprint * k * 1.5, 1e-3)
    disc = np.clip((0.25 * blob - np.hypot(cx, cy)) / soft + 0.5, 0.0, 1.0) * (blob > 0.6)
    disc *= band_weight(k * 6.0, s.footprint)
    return _mix(col, 1.0 - col, 0.8 * disc)


def _book(s: _Samples) -> np.ndarray:
    height = s.scale
    h = s.u / height
    soft = np.maximum(s.footprint / height, 1e-3)
    bands = np.zeros_like(h)
    for lo, hi in ((0.06, 0.1), (0.88, 0.92)):
        bands = np.maximum(bands, np.clip(np.minimum(h - lo, hi - h) / soft + 0.5, 0.0, 1.0))
    title = (h > 0.3) & (h < 0.7)
    letters = hash2(np.floor(s.u * 180), np.floor(s.v * 120), s.seed) > 0.55
    text = (title & letters).astype(np.float32) * band_weight(180.0, s.footprint)
    text = title * (0.35 + text * 0.65) * band_weight(3.0 / height, s.footprint)
    col = _mix(s.c0, s.c1, bands * band_weight(10.0 / height, s.footprint))
    col = _mix(col, s.c2, text)
    return col * (0.85 + 0.3 * fbm(s.u * 20, s.v * 20, s.seed + 1, s.footprint * 20, 2))[:, None]


def _rug(s: _Samples) -> np.ndarray:
    period = s.scale
    cu, cv = np.floor(s.u / period), np.floor(s.v / period)
    x = s.u / period - cu - 0.5
    y = s.v / period - cv - 0.5
    d = np.abs(x) + np.abs(y)
    rings = 0.5 + 0.5 * np.cos(2 * np.pi * d * 3.0)
    rings = 0.5 + (rings - 0.5) * band_weight(6.0 / period, s.footprint)
    col = _mix(s.c0, s.c1, smoothstep(0.3, 0.7, rings))
    soft = np.maximum(s.footprint / period, 1e-3)
    cross = np.clip((0.04 - np.minimum(np.abs(x), np.abs(y))) / soft + 0.5, 0.0, 1.0)
    accent = cross * (hash2(cu, cv, s.seed) > 0.3) * band_weight(4.0 / period, s.footprint)
    col = _mix(col, s.c2, accent)
    wool = fbm(s.u * 25, s.v * 25, s.seed + 2, s.footprint * 25, 3)
    return col * (0.8 + 0.4 * wool)[:, None]


def _ceramic(s: _Samples) -> np.ndarray:
    stripe = (s.v / s.scale) % 1.0
    soft = np.maximum(s.footprint / s.scale, 1e-3)
    band = np.clip((np.minimum(stripe - 0.1, 0.25 - stripe)) / soft + 0.5, 0.0, 1.0)
    col = _mix(s.c0, s.c1, band * band_weight(2.0 / s.scale, s.footprint))
    specks = (hash2(np.floor(s.u * 200), np.floor(s.v * 200), s.seed) > 0.93).astype(np.float32)
    col = col * (1.0 - 0.5 * specks * band_weight(200.0, s.footprint))[:, None]
    return col * (0.9 + 0.2 * fbm(s.u * 8, s.v * 8, s.seed + 1, s.footprint * 8, 3))[:, None]


_PATTERNS: dict[MaterialKind, Callable[[_Samples], np.ndarray]] = {
    MaterialKind.WOOD: _wood,
    MaterialKind.PLANKS: _planks,
    MaterialKind.TILES: _tiles,
    MaterialKind.WALLPAPER: _wallpaper,
    MaterialKind.FABRIC: _fabric,
    MaterialKind.PLASTER: _plaster,
    MaterialKind.BRICK: _brick,
    MaterialKind.METAL: _metal,
    MaterialKind.FOLIAGE: _foliage,
    MaterialKind.ARTWORK: _artwork,
    MaterialKind.BOOK: _book,
    MaterialKind.RUG: _rug,
    MaterialKind.CERAMIC: _ceramic,
}


@dataclass(frozen=True)
class MaterialTable:
    """Materials as arrays, for lookups by material index.

    Attributes:
        kinds: [M] index into `list(MaterialKind)`; colors: [M, 3, 3]; scale: [M]; seed: [M].
    """

    kinds: np.ndarray
    colors: np.ndarray
    scale: np.ndarray
    seed: np.ndarray

    @staticmethod
    def build(materials: Sequence[Material]) -> MaterialTable:
        order = list(MaterialKind)
        return MaterialTable(
            kinds=np.array([order.index(m.kind) for m in materials], dtype=np.int32),
            colors=np.array([m.colors for m in materials], dtype=np.float32).reshape(-1, 3, 3),
            scale=np.array([m.scale for m in materials], dtype=np.float32),
            seed=np.array([m.seed for m in materials], dtype=np.int64),
        )


def albedo(
    table: MaterialTable, material: np.ndarray, uv: np.ndarray, footprint: np.ndarray
) -> np.ndarray:
    """Linear albedo of surface points.

    Args:
        table: the scene's materials.
        material: [N] material index per point.
        uv: [N, 2] surface coordinates (metres).
        footprint: [N] surface length one pixel covers there (metres); larger blurs more.
    Returns:
        [N, 3] linear RGB in [0, 1].
    """
    out = np.zeros((len(material), 3), dtype=np.float32)
    uv = uv.astype(np.float32)
    footprint = footprint.astype(np.float32)
    kinds = table.kinds[material]
    order = np.argsort(kinds, kind="stable")
    bounds = np.searchsorted(kinds[order], np.arange(len(MaterialKind) + 1))
    for index, kind in enumerate(MaterialKind):
        rows = order[bounds[index] : bounds[index + 1]]
        if len(rows) == 0:
            continue
        ids = material[rows]
        samples = _Samples(
            u=uv[rows, 0],
            v=uv[rows, 1],
            footprint=footprint[rows],
            colors=table.colors[ids],
            scale=table.scale[ids],
            seed=table.seed[ids],
        )
        out[rows] = _PATTERNS[kind](samples)
    return np.clip(out, 0.0, 1.0)
