"""The soak (tests/compose/soak.py) in a reduced size: every job completes once despite the faults."""

from __future__ import annotations

import json
from dataclasses import asdict

import pytest
from soak import run_soak

pytestmark = [pytest.mark.compose, pytest.mark.timeout(3600)]


def test_jobs_complete_once_while_workers_are_killed_and_redis_is_wiped(project, uploads):
    report = run_soak(project, uploads.scene_zip, jobs=4, workers=2, kill_every_s=15, timeout_s=1800)
    print("\nsoak:", json.dumps(asdict(report)))
    assert report.kills >= 1 and report.redis_restarts == 1, report
    assert (report.completed, report.failed, report.lost, report.duplicated) == (4, 0, 0, 0), report
