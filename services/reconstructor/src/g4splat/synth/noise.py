"""Band-limited procedural noise over surface coordinates, vectorised over points.

Every function takes a pixel's `footprint`: the surface length one pixel covers (metres).
Detail finer than about two footprints is faded to its mean instead of being sampled, which
is what a camera's pixel integration does, so textures do not alias into view-dependent
sparkle that would break feature matching between views.
"""

from __future__ import annotations

import numpy as np

_M1, _M2, _M3, _M4 = (np.uint32(v) for v in (0x8DA6B343, 0xD8163841, 0xCB1AB31F, 0x5BD1E995))


def _as_uint32(a: np.ndarray | int) -> np.ndarray:
    """Integers (or integral floats within int32 range) to uint32, negatives wrapping
    modulo 2^32."""
    a = np.asarray(a)
    if a.dtype == np.uint32:
        return a
    if a.dtype.kind == "f":
        return a.astype(np.int32).view(np.uint32)
    return a.astype(np.uint32)


def _finalise(h: np.ndarray) -> np.ndarray:
    """Avalanche the mixed lattice and seed bits; uint32 in, float32 in [0, 1) out."""
    h ^= h >> np.uint32(15)
    h *= _M4
    h ^= h >> np.uint32(13)
    h *= _M1
    h ^= h >> np.uint32(16)
    return h.astype(np.float32) * np.float32(1.0 / 4294967296.0)


def hash2(ix: np.ndarray, iy: np.ndarray, seed: np.ndarray | int) -> np.ndarray:
    """A uniform value in [0, 1) per integer lattice point and seed.

    Args:
        ix, iy: [N] integer lattice coordinates (integer or integral float dtype, negative
            allowed).
        seed: [N] or scalar integer seed.
    Returns:
        [N] float32.
    """
    return _finalise((_as_uint32(ix) * _M1) ^ (_as_uint32(iy) * _M2) ^ (_as_uint32(seed) * _M3))


def band_weight(frequency: np.ndarray | float, footprint: np.ndarray) -> np.ndarray:
    """How much of a pattern of `frequency` (cycles per metre) a pixel resolves, in [0, 1].

    1 while a cycle spans at least four pixels, 0 once it spans two or fewer.
    """
    cycles_per_pixel = frequency * footprint
    return np.clip((0.5 - cycles_per_pixel) / 0.25, 0.0, 1.0)


def value_noise(x: np.ndarray, y: np.ndarray, seed: np.ndarray | int) -> np.ndarray:
    """Smooth lattice noise in [0, 1] with unit cell size; x, y, seed: [N]. Returns [N].

    The four corner hashes are `hash2` of the cell's corners, sharing their products.
    """
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    sx = fx * fx * fx * (fx * (fx * 6 - 15) + 10)
    sy = fy * fy * fy * (fy * (fy * 6 - 15) + 10)
    left = _as_uint32(x0) * _M1
    bottom = _as_uint32(y0) * _M2
    salt = _as_uint32(seed) * _M3
    right, top = left + _M1, bottom + _M2
    left ^= salt
    right ^= salt
    a = _finalise(left ^ bottom)
    b = _finalise(right ^ bottom)
    c = _finalise(left ^ top)
    d = _finalise(right ^ top)
    lower = a + (b - a) * sx
    upper = c + (d - c) * sx
    return lower + (upper - lower) * sy


def fbm(
    x: np.ndarray,
    y: np.ndarray,
    seed: np.ndarray,
    footprint: np.ndarray,
    octaves: int = 4,
    gain: float = 0.5,
) -> np.ndarray:
    """Fractal sum of `octaves` value-noise layers, band-limited per pixel.

    Args:
        x, y: [N] coordinates in noise cells (the first octave's cell is 1).
        seed: [N] or scalar; footprint: [N] pixel size in the same cell units.
    Returns:
        [N] in [0, 1], mean 0.5; unresolved octaves contribute their mean.
    """
    total = np.zeros_like(x)
    norm = 0.0
    amplitude, frequency = 1.0, 1.0
    seed = _as_uint32(seed)
    for octave in range(octaves):
        w = band_weight(frequency, footprint)
        if np.any(w > 0):
            layer = value_noise(x * frequency, y * frequency, seed + np.uint32(7919 * octave))
            total += amplitude * (0.5 + w * (layer - 0.5))
        else:
            total += amplitude * 0.5
        norm += amplitude
        amplitude *= gain
        frequency *= 2.0
    return total / norm


def smoothstep(edge0: float, edge1: float, x: np.ndarray) -> np.ndarray:
    """Hermite ramp from 0 at `edge0` to 1 at `edge1` (edge0 < edge1)."""
    t = np.clip((x - edge0) / (edge1 - edge0), 0.0, 1.0)
    return t * t * (3 - 2 * t)


def grid_lines(
    coordinate: np.ndarray, period: np.ndarray | float, width: float, footprint: np.ndarray
) -> np.ndarray:
    """Coverage in [0, 1] of lines `width` wide every `period` along `coordinate`.

    A line thinner than a pixel is spread over the pixel at its average coverage, so grout
    and seams fade with distance instead of flickering. All arrays [N] (or scalar), metres.
    """
    period = np.asarray(period, dtype=coordinate.dtype)
    distance = np.abs(coordinate - period * np.round(coordinate / period))
    soft = np.maximum(footprint, 1e-4)
    overlap = np.minimum(distance + soft / 2, width / 2) - np.maximum(
        distance - soft / 2, -width / 2
    )
    edge = np.clip(overlap / soft, 0.0, 1.0)
    mean = np.minimum(width / period, 1.0)
    blend = band_weight(1.0 / period, footprint)
    return mean + blend * (edge - mean)
