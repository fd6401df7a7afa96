"""SfM on the analytic box room: sequential matching with loop closure, and the cache."""

from __future__ import annotations

import numpy as np
import pytest

from fixtures import box_room
from g4splat.poses.alignment import RotationFrom, pose_errors
from g4splat.poses.config import SfmConfig
from g4splat.poses.sfm import MatchingMode, run_sfm


@pytest.fixture(scope="module")
def orbit(tmp_path_factory):
    folder = tmp_path_factory.mktemp("orbit")
    cams = box_room.orbit_cameras(12, 240, 180)
    box_room.write_images(folder, cams)
    return folder, cams


def test_sequential_matching_with_loop_closure_recovers_the_orbit(orbit, tmp_path):
    folder, cams = orbit
    config = SfmConfig(exhaustive_max_images=4, sequential_overlap=2, quadratic_overlap=False, loop_detection_period=4,
                       loop_detection_num_images=2, vocabulary_size=64, mapping_attempts=1)  # fmt: skip
    result = run_sfm(folder, [c.name for c in cams], tmp_path, config, seed=0)
    assert result is not None and result.matching is MatchingMode.SEQUENTIAL
    pairs = {tuple(line.split()) for line in (tmp_path / "pairs.txt").read_text().splitlines()}
    names = [c.name for c in cams]
    assert {(names[i], names[i + 1]) for i in range(11)} <= pairs and len(pairs) < 66
    assert len(result.registered) >= 10 and result.summary()["registered"] == len(result.registered)
    est = {c.name: c for c in result.model.cameras}
    errors = pose_errors(
        np.stack([est[n].world_to_camera for n in result.registered]),
        np.stack([c.world_to_camera for c in cams if c.name in est]),
        RotationFrom.ORIENTATIONS,
    )
    assert errors.rotation_degrees.max() < 2.0
    assert errors.center.max() < 0.05 * np.ptp([c.center for c in cams], axis=0).max()

    stamp = (tmp_path / "database.db").stat().st_mtime_ns
    again = run_sfm(folder, names, tmp_path, config, seed=0)
    assert (tmp_path / "database.db").stat().st_mtime_ns == stamp, "a rerun reads the model back"
    assert again.registered == result.registered
    np.testing.assert_allclose(again.model.points.xyz, result.model.points.xyz)


def test_bad_arguments_are_refused(orbit, tmp_path):
    folder, cams = orbit
    with pytest.raises(ValueError, match="at least two"):
        run_sfm(folder, [cams[0].name], tmp_path, SfmConfig())
    with pytest.raises(ValueError, match="distinct"):
        run_sfm(folder, [cams[0].name, cams[0].name], tmp_path, SfmConfig())
