"""Training views of a scene posed by SfM, and the sparse points those views support.

SfM registers every usable image; `--views N` then keeps N spread-out registered images for
training (`spread_views`: farthest-point sampling of camera centres and directions). The other
registered images are not used for training; held-out test views exist only when the input had
a split.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from g4splat_shared.camera import Camera
from g4splat_shared.scene_io import SparsePoints, Split

from g4splat.core.errors import UserError
from g4splat.poses.views import spread_views


def training_split(
    names: Sequence[str], cameras: Mapping[str, Camera], count: int | None, input_split: Split | None = None
) -> Split:
    """Which registered images train, and which are held out.

    Args:
        names: the images in capture order.
        cameras: camera per registered image (names without one are not registered).
        count: training views wanted; None trains on every candidate.
        input_split: the input's split.json: its test images (when registered) stay test
            views and its train list bounds the candidates; None: every registered image is
            a candidate and there are no test views.
    Returns:
        train in capture order; test in the input split's order.
    Raises:
        UserError: `count` exceeds the registered candidates.
    """
    registered = [n for n in names if n in cameras]
    if input_split is not None:
        test = [n for n in input_split.test if n in cameras]
        allowed = set(input_split.train) if input_split.train else set(registered) - set(test)
        candidates = [n for n in registered if n in allowed]
    else:
        test, candidates = [], registered
    if count is None:
        return Split(train=candidates, test=test)
    if count > len(candidates):
        raise UserError(
            f"--views {count} asks for more views than the {len(candidates)} registered training candidates",
            code="too_few_views",
        )
    picked = set(spread_views([cameras[n] for n in candidates], count))
    return Split(train=[n for i, n in enumerate(candidates) if i in picked], test=test)


@dataclass(frozen=True)
class SupportedPoints:
    """Sparse points restricted to what a set of views observes (see `points_seen_by`)."""

    points: SparsePoints
    observations: dict[str, np.ndarray]
    keypoints: dict[str, np.ndarray]


def points_seen_by(
    points: SparsePoints,
    observations: Mapping[str, np.ndarray],
    keypoints: Mapping[str, np.ndarray],
    views: Sequence[str],
    min_views: int = 2,
) -> SupportedPoints:
    """The points observed by at least `min_views` of `views`, with every image's observations
    of the kept points (images outside `views` keep theirs, so test views stay consistent).

    Args:
        points: N points; observations / keypoints: image name -> [M] point ids / [M, 2] pixels.
        views: the image names whose observations count.
    """
    seen = np.concatenate(
        [np.asarray(observations[v], dtype=np.int64) for v in views if v in observations] or [np.zeros(0, np.int64)]
    )
    ids, counts = np.unique(seen, return_counts=True)
    supported = set(ids[counts >= min_views].tolist())
    keep = np.array([int(i) in supported for i in points.ids], dtype=bool)
    kept = SparsePoints(xyz=points.xyz[keep], rgb=points.rgb[keep], error=points.error[keep], ids=points.ids[keep])
    obs, kps = {}, {}
    for name, ids_of in observations.items():
        mask = np.isin(ids_of, points.ids[keep])
        obs[name], kps[name] = np.asarray(ids_of)[mask], np.asarray(keypoints[name])[mask]
    return SupportedPoints(points=kept, observations=obs, keypoints=kps)
