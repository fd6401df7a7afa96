from __future__ import annotations

import numpy as np
import pytest
from g4splat_shared.camera import quaternion_to_rotation, rotation_to_quaternion


def axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' formula, written out independently of the quaternion code."""
    k = np.asarray(axis, dtype=np.float64) / np.linalg.norm(axis)
    Kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * Kx @ Kx


def test_known_quaternions() -> None:
    # 90 degrees about z: q = (cos 45, 0, 0, sin 45).
    q = np.array([np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)])
    np.testing.assert_allclose(quaternion_to_rotation(q), axis_angle([0, 0, 1], np.pi / 2),
                               atol=1e-15)
    np.testing.assert_allclose(rotation_to_quaternion(np.eye(3)), [1, 0, 0, 0])


@pytest.mark.parametrize("angle", [0.0, 1e-9, 0.3, 2.0, np.pi - 1e-9, np.pi])
def test_round_trip_including_half_turns(angle: float) -> None:
    rng = np.random.default_rng(0)
    axes = rng.normal(size=(20, 3))
    R = np.stack([axis_angle(a, angle) for a in axes])
    q = rotation_to_quaternion(R)
    assert q.shape == (20, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    assert (q[:, 0] >= 0).all()
    np.testing.assert_allclose(quaternion_to_rotation(q), R, atol=1e-14)
    np.testing.assert_allclose(q[:, 0], np.cos(angle / 2), atol=1e-8)


def test_quaternion_sign_and_scale_do_not_matter() -> None:
    q = np.random.default_rng(1).normal(size=(50, 4))
    np.testing.assert_allclose(quaternion_to_rotation(-3.0 * q), quaternion_to_rotation(q),
                               atol=1e-14)
    R = quaternion_to_rotation(q)
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-14)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-14)
