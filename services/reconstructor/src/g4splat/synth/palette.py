"""Draws the materials of one scene from colour families that look like real interiors."""

from __future__ import annotations

import colorsys

import numpy as np

from g4splat.synth.textures import RGB, Material, MaterialKind, srgb_to_linear


def _hsv(h: float, s: float, v: float) -> tuple[float, float, float]:
    return colorsys.hsv_to_rgb(h % 1.0, float(np.clip(s, 0, 1)), float(np.clip(v, 0, 1)))


class Palette:
    """The growing material table of a scene being built; a material's index is its id.

    Each method draws one new material of a family and returns its index.
    """

    def __init__(self, rng: np.random.Generator) -> None:
        self._rng = rng
        self.materials: list[Material] = []

    def add(self, kind: MaterialKind, colors_srgb: tuple[RGB, RGB, RGB], scale: float) -> int:
        colors = tuple(srgb_to_linear(c) for c in colors_srgb)
        seed = int(self._rng.integers(0, 2**31 - 1))
        self.materials.append(Material(kind, colors, float(scale), seed))  # type: ignore[arg-type]
        return len(self.materials) - 1

    def _jitter(
        self, h: float, s: float, v: float, dh: float = 0.03, ds: float = 0.1, dv: float = 0.1
    ) -> RGB:
        """An HSV colour drawn around (h, s, v), as sRGB."""
        r = self._rng
        return _hsv(h + r.uniform(-dh, dh), s + r.uniform(-ds, ds), v + r.uniform(-dv, dv))

    def wood(self, dark: bool | None = None) -> int:
        r = self._rng
        dark = bool(r.random() < 0.4) if dark is None else dark
        h = r.uniform(0.05, 0.1)
        v = r.uniform(0.3, 0.45) if dark else r.uniform(0.6, 0.8)
        return self.add(
            MaterialKind.WOOD,
            (self._jitter(h, 0.65, v * 0.7), self._jitter(h, 0.5, v), self._jitter(h, 0.4, v)),
            r.uniform(0.35, 0.6),
        )

    def floor(self) -> int:
        r = self._rng
        if r.random() < 0.6:
            h, v = r.uniform(0.06, 0.1), r.uniform(0.45, 0.75)
            return self.add(
                MaterialKind.PLANKS,
                (self._jitter(h, 0.6, v * 0.6), self._jitter(h, 0.5, v), self._jitter(h, 0.4, v)),
                r.uniform(0.12, 0.2),
            )
        h = r.uniform(0.0, 1.0)
        return self.add(
            MaterialKind.TILES,
            (self._jitter(h, 0.12, 0.78), self._jitter(h, 0.15, 0.62), self._jitter(h, 0.3, 0.3)),
            r.uniform(0.3, 0.6),
        )

    def wall(self) -> int:
        r = self._rng
        h = r.uniform(0.0, 1.0)
        choice = r.random()
        if choice < 0.55:
            return self.add(
                MaterialKind.WALLPAPER,
                (
                    self._jitter(h, 0.18, 0.82),
                    self._jitter(h + r.choice([0.0, 0.5]), 0.45, 0.5),
                    self._jitter(h, 0.25, 0.7),
                ),
                r.uniform(0.14, 0.28),
            )
        if choice < 0.8:
            return self.add(
                MaterialKind.BRICK,
                (
                    self._jitter(0.03, 0.6, 0.55),
                    self._jitter(0.06, 0.55, 0.4),
                    self._jitter(0.1, 0.08, 0.75),
                ),
                r.uniform(0.9, 1.1),
            )
        return self.plaster(h, saturation=0.25)

    def plaster(self, hue: float | None = None, saturation: float = 0.08) -> int:
        r = self._rng
        h = r.uniform(0.0, 1.0) if hue is None else hue
        return self.add(
            MaterialKind.PLASTER,
            (
                self._jitter(h, saturation, 0.88, dv=0.05),
                self._jitter(h, saturation + 0.15, 0.65),
                self._jitter(h, 0.0, 0.5),
            ),
            r.uniform(0.3, 0.6),
        )

    def fabric(self) -> int:
        r = self._rng
        h = r.uniform(0.0, 1.0)
        accent = h + r.uniform(0.3, 0.7) if r.random() < 0.5 else h
        return self.add(
            MaterialKind.FABRIC,
            (
                self._jitter(h, r.uniform(0.25, 0.6), r.uniform(0.35, 0.7)),
                self._jitter(accent, 0.5, r.uniform(0.55, 0.85)),
                self._jitter(h, 0.2, 0.5),
            ),
            r.uniform(0.08, 0.22),
        )

    def metal(self) -> int:
        r = self._rng
        v = r.uniform(0.25, 0.7)
        return self.add(
            MaterialKind.METAL,
            (self._jitter(0.6, 0.05, v), self._jitter(0.6, 0.08, v * 0.8), (0.5, 0.5, 0.5)),
            1.0,
        )

    def foliage(self) -> int:
        r = self._rng
        h = r.uniform(0.24, 0.36)
        return self.add(
            MaterialKind.FOLIAGE,
            (
                self._jitter(h, 0.75, 0.3),
                self._jitter(h - 0.03, 0.65, 0.6),
                self._jitter(0.15, 0.6, 0.75),
            ),
            r.uniform(0.03, 0.06),
        )

    def artwork(self, dim: float = 1.0) -> int:
        r = self._rng
        h = r.uniform(0.0, 1.0)
        return self.add(
            MaterialKind.ARTWORK,
            (
                self._jitter(h, 0.7, 0.85 * dim),
                self._jitter(h + 0.33, 0.6, 0.55 * dim),
                self._jitter(h + 0.66, 0.8, 0.95 * dim),
            ),
            r.uniform(0.15, 0.35),
        )

    def book(self, height: float) -> int:
        r = self._rng
        h = r.uniform(0.0, 1.0)
        return self.add(
            MaterialKind.BOOK,
            (
                self._jitter(h, r.uniform(0.3, 0.8), r.uniform(0.3, 0.8)),
                self._jitter(0.12, 0.7, 0.85),
                self._jitter(h, 0.1, r.choice([0.15, 0.9])),
            ),
            height,
        )

    def rug(self) -> int:
        r = self._rng
        h = r.uniform(0.0, 1.0)
        return self.add(
            MaterialKind.RUG,
            (
                self._jitter(h, 0.6, 0.45),
                self._jitter(h + 0.08, 0.4, 0.8),
                self._jitter(h + 0.5, 0.7, 0.6),
            ),
            r.uniform(0.25, 0.45),
        )

    def ceramic(self) -> int:
        r = self._rng
        h = r.uniform(0.0, 1.0)
        return self.add(
            MaterialKind.CERAMIC,
            (
                self._jitter(h, r.uniform(0.05, 0.5), r.uniform(0.55, 0.9)),
                self._jitter(h + 0.5, 0.5, 0.45),
                (0.2, 0.2, 0.2),
            ),
            r.uniform(0.08, 0.2),
        )
