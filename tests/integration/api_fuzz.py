"""schemathesis against a live API's /openapi.json, and what its recorded traffic shows.

Used by tests/integration/test_api_fuzz.py (bounded) and tests/compose (against the containers).
`G4SPLAT_FUZZ_EXAMPLES` raises the number of cases per operation for a longer run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

CONFIG = Path(__file__).resolve().parent / "schemathesis.toml"
DEFAULT_EXAMPLES = 10


@dataclass(frozen=True)
class FuzzReport:
    """One schemathesis run: its exit code and findings, and every response it got."""

    exit_code: int
    cases: int
    failures: list[dict]
    statuses: Counter
    malformed_errors: list[str]
    output: str

    @property
    def server_errors(self) -> int:
        return sum(n for status, n in self.statuses.items() if status >= 500)


def _error_shape_problem(entry: dict) -> str | None:
    """Why a 4xx response is not `{"error": {"code": str, "message": str}}`, or None when it is."""
    response = entry["response"]
    try:
        body = json.loads(response["content"].get("text") or "")
        error = body["error"]
        if isinstance(error["code"], str) and isinstance(error["message"], str) and error["code"]:
            return None
    except (ValueError, KeyError, TypeError):
        pass
    request = entry["request"]
    return f"{request['method']} {request['url']} -> {response['status']}: {response['content'].get('text', '')[:200]}"


def run_schemathesis(api_url: str, workdir: Path, api_key: str | None = None, examples: int | None = None,
                     seed: int = 20261221) -> FuzzReport:
    """Every check schemathesis has, `examples` cases per operation (default G4SPLAT_FUZZ_EXAMPLES or 10)."""
    examples = examples or int(os.environ.get("G4SPLAT_FUZZ_EXAMPLES", DEFAULT_EXAMPLES))
    reports = workdir / "schemathesis"
    argv = [
        str(Path(sys.executable).parent / "schemathesis"), "--config-file", str(CONFIG), "--no-color",
        "run", f"{api_url}/openapi.json", "--checks", "all", "--max-examples", str(examples), "--seed", str(seed),
        "--workers", "1", "--request-timeout", "30", "--generation-database", "none",
        "--report", "json,har", "--report-json-path", str(reports / "run.json"), "--report-har-path", str(reports / "traffic.har"),
    ]
    if api_key is not None:
        argv += ["--header", f"Authorization: Bearer {api_key}"]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=1800, cwd=workdir)
    run = json.loads((reports / "run.json").read_text())
    entries = json.loads((reports / "traffic.har").read_text())["log"]["entries"]
    statuses = Counter(entry["response"]["status"] for entry in entries)
    malformed = [problem for entry in entries if 400 <= entry["response"]["status"] < 500
                 and (problem := _error_shape_problem(entry)) is not None]
    return FuzzReport(
        exit_code=done.returncode,
        cases=run["test_cases"]["generated"],
        failures=run["failures"],
        statuses=statuses,
        malformed_errors=malformed,
        output=done.stdout[-6000:] + done.stderr[-2000:],
    )


def assert_clean(report: FuzzReport) -> None:
    """No check failed, no 5xx, every 4xx in the error shape; prints the counts for the record."""
    print(f"schemathesis: {report.cases} cases, responses by status {dict(sorted(report.statuses.items()))}")
    assert report.cases > 0 and sum(report.statuses.values()) >= report.cases, report.output
    assert report.server_errors == 0, report.output
    assert not report.malformed_errors, report.malformed_errors[:5]
    assert report.exit_code == 0 and not report.failures, report.output
