"""schemathesis on the live API (uvicorn + Redis), without and with API keys: schema and server agree."""

from __future__ import annotations

import hashlib

import pytest
from api_fuzz import assert_clean, run_schemathesis

pytestmark = pytest.mark.integration

ALICE_KEY = "fuzz-alice-key"


def test_the_open_api_keeps_to_its_schema(service_processes, tmp_path):
    service = service_processes
    service.start_redis()
    service.start_api()
    report = run_schemathesis(service.api_url, tmp_path)
    assert_clean(report)
    assert report.statuses[201] > 0, "no generated submission was accepted"


def test_the_keyed_api_keeps_to_its_schema(service_processes, tmp_path):
    service = service_processes
    service.extra_env["G4SPLAT_API_KEYS"] = f"alice:{hashlib.sha256(ALICE_KEY.encode()).hexdigest()}"
    service.start_redis()
    service.start_api()
    report = run_schemathesis(service.api_url, tmp_path, api_key=ALICE_KEY)
    assert_clean(report)
    assert report.statuses[401] > 0, "schemathesis should have tried requests without a valid key"
