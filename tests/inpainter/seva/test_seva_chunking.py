"""Which frames go into each SEVA forward."""

from __future__ import annotations

import numpy as np
import pytest

from g4splat_inpainter.backends.seva.chunking import plan_forwards


def _line(n: int) -> np.ndarray:
    return np.stack([np.arange(n, dtype=float), np.zeros(n), np.zeros(n)], axis=1)


def test_a_request_that_fits_is_one_padded_forward():
    forwards = plan_forwards(_line(5), num_references=2, frames_per_forward=21, max_inputs=10)

    assert len(forwards) == 1
    (forward,) = forwards
    assert forward.inputs == (0, 1) and forward.outputs == (2, 3, 4) and not forward.first_pass
    assert forward.frames() == [0, 1, 2, 3, 4] + [4] * 16


@pytest.mark.parametrize("references,targets,max_inputs", [(1, 60, 10), (3, 25, 2), (15, 40, 10), (2, 20, 10)])
def test_two_passes_generate_every_target_once_with_inputs_that_exist(references, targets, max_inputs):
    T = 21
    rng = np.random.default_rng(references + targets)
    positions = rng.normal(size=(references + targets, 3))
    forwards = plan_forwards(positions, references, T, max_inputs)

    outputs = [o for f in forwards for o in f.outputs]
    assert sorted(outputs) == list(range(references, references + targets))
    assert forwards[0].first_pass and not any(f.first_pass for f in forwards[1:])
    generated = set(range(references))
    for forward in forwards:
        assert len(forward.frames()) == T and forward.padding >= 0
        assert 1 <= len(forward.inputs) <= max_inputs
        assert set(forward.inputs) <= generated, "a forward is conditioned on a frame not generated yet"
        generated |= set(forward.outputs)
    assert set(forwards[0].inputs) <= set(range(references))


def test_anchors_spread_over_the_targets():
    """On a line of targets beyond one reference, the first pass's anchors cover the line."""
    positions = _line(41)
    forwards = plan_forwards(positions, num_references=1, frames_per_forward=5, max_inputs=1)
    anchors = forwards[0].outputs

    assert len(anchors) == 4
    assert max(anchors) == 40, "the farthest target is an anchor"
    assert np.diff(anchors).min() >= 5, f"anchors bunch together: {anchors}"


def test_second_pass_forwards_take_the_nearest_sources():
    positions = _line(41)
    forwards = plan_forwards(positions, num_references=1, frames_per_forward=5, max_inputs=1)
    for forward in forwards[1:]:
        (source,) = forward.inputs
        anchors_and_refs = [0, *forwards[0].outputs]
        nearest = min(anchors_and_refs, key=lambda s: min(abs(s - o) for o in forward.outputs))
        assert min(abs(source - o) for o in forward.outputs) == min(abs(nearest - o) for o in forward.outputs)


def test_bad_requests_are_refused():
    with pytest.raises(ValueError, match="at least one reference"):
        plan_forwards(_line(3), num_references=0, frames_per_forward=21, max_inputs=10)
    with pytest.raises(ValueError, match="at least one reference and one target"):
        plan_forwards(_line(3), num_references=3, frames_per_forward=21, max_inputs=10)
    with pytest.raises(ValueError, match="max_inputs"):
        plan_forwards(_line(3), num_references=1, frames_per_forward=21, max_inputs=20)
