"""The soak (tests/compose/soak.py) in a reduced size: every job completes once despite the faults."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest
from soak import run_soak

pytestmark = [pytest.mark.compose, pytest.mark.timeout(3600)]


def test_jobs_complete_once_while_workers_are_killed_and_redis_is_wiped(project, uploads):
    # At most four kills, 15 s apart, then the jobs may finish: on a loaded machine a stage can
    # take longer than the gap between kills (the full soak never stops killing).
    report = run_soak(project, uploads.scene_zip, jobs=4, workers=2, kill_every_s=15, timeout_s=1800, max_kills=4)
    print("\nsoak:", json.dumps(asdict(report)))
    assert report.kills >= 1 and report.redis_restarts == 1, report
    assert (report.completed, report.failed, report.lost, report.duplicated) == (4, 0, 0, 0), report
