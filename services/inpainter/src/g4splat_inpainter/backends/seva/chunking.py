"""Which frames go into each T-frame forward.

A request with R reference views and N target cameras fits one forward when R + N <= T.
Larger ones are sampled in two passes, as the reference's procedural sampling does: the first
pass generates anchors spread over the targets (with the references), the second fills in the
remaining targets in forwards conditioned on the nearest references and anchors (the
reference's "nearest" chunking). Forwards shorter than T are padded by repeating their last
target, as the reference's "last" padding does; the repeats are discarded.

Frames are indices into one list: 0..R-1 the references, R..R+N-1 the targets.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Forward:
    """One forward of T frames.

    Attributes:
        inputs: frames whose images condition the forward (references, or anchors generated
            by an earlier forward), first in the forward.
        outputs: target frames this forward generates, after the inputs.
        padding: how many times the last output is repeated to fill T.
        first_pass: whether it is an anchor forward (it gets the first-pass CFG scale).
    """

    inputs: tuple[int, ...]
    outputs: tuple[int, ...]
    padding: int
    first_pass: bool

    def frames(self) -> list[int]:
        """The forward's T frames in order."""
        return [*self.inputs, *self.outputs, *([self.outputs[-1]] * self.padding)]


def plan_forwards(positions: np.ndarray, num_references: int, frames_per_forward: int, max_inputs: int) -> list[Forward]:
    """The forwards that generate every target.

    Args:
        positions: [R + N, 3] camera centres, references first.
        num_references: R >= 1.
        frames_per_forward: T >= 3.
        max_inputs: conditioning frames per forward at most (1 <= max_inputs < T - 1).
    Returns:
        Forwards in execution order; each target is an output of exactly one.
    """
    total = len(positions)
    T = frames_per_forward
    if num_references < 1 or total <= num_references:
        raise ValueError(f"need at least one reference and one target, got {num_references} of {total} frames")
    if not 1 <= max_inputs < T - 1:
        raise ValueError(f"max_inputs must be in 1..{T - 2}, got {max_inputs}")
    references = list(range(num_references))
    targets = list(range(num_references, total))
    if num_references + len(targets) <= T:
        return [_forward(references, targets, T, first_pass=False)]
    first_inputs = _nearest_sources(positions, references, targets, max_inputs)
    anchors = _farthest_points(positions, first_inputs, targets, T - len(first_inputs))
    forwards = [_forward(first_inputs, anchors, T, first_pass=True)]
    sources = references + anchors
    rest = [t for t in targets if t not in set(anchors)]
    n_inputs = min(len(sources), max_inputs)
    nearest = _distances(positions, rest, sources).argmin(axis=1)
    rest = [rest[i] for i in np.argsort(nearest, kind="stable")]
    for start in range(0, len(rest), T - n_inputs):
        chunk = rest[start : start + T - n_inputs]
        forwards.append(_forward(_nearest_sources(positions, sources, chunk, n_inputs), chunk, T, first_pass=False))
    return forwards


def _forward(inputs: list[int], outputs: list[int], T: int, first_pass: bool) -> Forward:
    return Forward(tuple(inputs), tuple(outputs), T - len(inputs) - len(outputs), first_pass)


def _distances(positions: np.ndarray, a: list[int], b: list[int]) -> np.ndarray:
    return np.linalg.norm(positions[a][:, None] - positions[b][None], axis=-1)


def _nearest_sources(positions: np.ndarray, sources: list[int], targets: list[int], count: int) -> list[int]:
    """The `count` sources closest to any of `targets`, in source order."""
    if len(sources) <= count:
        return list(sources)
    closeness = _distances(positions, sources, targets).min(axis=1)
    return sorted(sources[i] for i in np.argsort(closeness, kind="stable")[:count])


def _farthest_points(positions: np.ndarray, fixed: list[int], candidates: list[int], count: int) -> list[int]:
    """`count` candidates chosen greedily, each the farthest from the fixed and chosen ones,
    returned in candidate order."""
    chosen: list[int] = []
    gap = _distances(positions, candidates, fixed).min(axis=1)
    for _ in range(min(count, len(candidates))):
        pick = int(np.argmax(gap))
        chosen.append(candidates[pick])
        gap = np.minimum(gap, np.linalg.norm(positions[candidates] - positions[candidates[pick]], axis=-1))
        gap[pick] = -np.inf
    return sorted(chosen)
