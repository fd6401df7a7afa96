"""Soak under faults: jobs on scaled workers while a worker is SIGKILLed every few seconds and
Redis is restarted without its data once (both from the moment a job is mid-way); a JSON
report of what became of every job.

    python tests/compose/soak.py --jobs 20 --workers 2 --kill-every 15 --out soak.json

brings up its own compose project (tests/compose/harness.py; the engine, base image and build
as the compose tests make them) and takes it down after. tests/compose/test_compose_soak.py
runs `run_soak` in a reduced size on the tests' project.

Report: completed / failed / lost (not final, or gone, at the deadline) / duplicated (a job
some stage of which finished twice, or that two attempts both finished), and the API's
latency (p50/p95 over every request the soak made), with the faults injected.
"""

from __future__ import annotations

import argparse
import json
import re
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import httpx

sys.path[:0] = [str(Path(__file__).resolve().parent), str(Path(__file__).resolve().parents[1])]

from harness import TEST_KEYS, ComposeProject, Engine  # noqa: E402
from uploads import make_uploads  # noqa: E402

from integration.service_client import FINAL, EventFollower, mid_job  # noqa: E402

HEADERS = {"Authorization": f"Bearer {TEST_KEYS['alice']}"}


@dataclass
class SoakReport:
    jobs: int
    workers: int
    kill_every_s: float
    completed: int = 0
    failed: int = 0
    lost: int = 0
    duplicated: int = 0
    kills: int = 0
    redis_restarts: int = 0
    seconds: float = 0.0
    api_requests: int = 0
    api_p50_ms: float = 0.0
    api_p95_ms: float = 0.0
    attempts: dict[str, int] = field(default_factory=dict)
    errors: dict[str, str] = field(default_factory=dict)


def _percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[min(len(ordered) - 1, int(round(q * (len(ordered) - 1))))] if ordered else 0.0


class _TimedClient:
    """httpx with every request's latency recorded."""

    def __init__(self, base: str) -> None:
        self.client = httpx.Client(base_url=base, headers=HEADERS, timeout=60)
        self.latencies_ms: list[float] = []

    def request(self, method: str, url: str, **kwargs) -> httpx.Response:
        start = time.perf_counter()
        response = self.client.request(method, url, **kwargs)
        self.latencies_ms.append((time.perf_counter() - start) * 1000)
        return response


def _stages_finished_twice(follower: EventFollower) -> bool:
    runs: dict[str, int] = {}
    for kind, data in follower.events:
        if kind == "stage_finished" and "resumed" not in data["message"]:
            runs[data["stage"]] = runs.get(data["stage"], 0) + 1
    return any(n > 1 for n in runs.values())


def _finished_attempts(project: ComposeProject, job_ids: list[str]) -> dict[str, int]:
    """How many attempts of each job ran to its end (the task logs `job <id>: succeeded`)."""
    logs = "".join(project.container_logs(cid) for cid in project.containers("reconstruct-worker", all_states=True))
    return {job_id: len(re.findall(rf"job {job_id}: succeeded", logs)) for job_id in job_ids}


def run_soak(project: ComposeProject, scene_zip: Path, jobs: int = 20, workers: int = 2, kill_every_s: float = 15,
             restart_redis: bool = True, timeout_s: float = 3600, max_kills: int | None = None) -> SoakReport:
    """Submit `jobs`, inject the faults until every job is final (or `timeout_s`), and report.

    `max_kills` stops the kills after that many (None: until the end)."""
    project.up("reconstruct-worker", scale={"reconstruct-worker": workers})
    project.wait_workers("reconstruct-worker", workers)
    report = SoakReport(jobs=jobs, workers=workers, kill_every_s=kill_every_s)
    api = _TimedClient(project.api_url)
    start = time.monotonic()
    ids = []
    for seed in range(jobs):
        response = api.request("POST", "/v1/jobs", data={"method": "2dgs", "preset": "test", "seed": str(seed)},
                               files=[("files", (scene_zip.name, scene_zip.read_bytes(), "application/zip"))])
        response.raise_for_status()
        ids.append(response.json()["id"])
    followers = [EventFollower(project.api_url, job_id, headers=HEADERS) for job_id in ids]

    status: dict[str, dict] = {}
    # The faults start once a job is mid-way (a kill, then the Redis wipe), then a kill every
    # `kill_every_s`: so they hit running jobs however fast the machine is.
    next_kill: float | None = None
    victim = 0
    while time.monotonic() - start < timeout_s:
        for job_id in ids:
            response = api.request("GET", f"/v1/jobs/{job_id}")
            status[job_id] = response.json() if response.status_code == 200 else {"status": f"http {response.status_code}"}
        if all(job["status"] in FINAL for job in status.values()):
            break
        now = time.monotonic()
        first = next_kill is None and any(mid_job(job) for job in status.values() if "stages" in job)
        due = next_kill is not None and now >= next_kill and (max_kills is None or report.kills < max_kills)
        if first or due:
            containers = project.containers("reconstruct-worker")
            project.kill(containers[victim % len(containers)])
            victim += 1
            report.kills += 1
            next_kill = time.monotonic() + kill_every_s
        if first and restart_redis:
            project.restart_redis_empty()
            report.redis_restarts += 1
        time.sleep(0.5)
    report.seconds = round(time.monotonic() - start, 1)

    for follower in followers:
        follower._thread.join(timeout=5)
    finished = _finished_attempts(project, ids)
    for job_id, follower in zip(ids, followers, strict=True):
        job = status.get(job_id, {"status": "unknown"})
        report.attempts[job_id] = job.get("attempts", 0)
        if job["status"] == "succeeded":
            report.completed += 1
        elif job["status"] in FINAL:
            report.failed += 1
            report.errors[job_id] = json.dumps(job.get("error"))
        else:
            report.lost += 1
            report.errors[job_id] = f"still {job['status']}"
        if _stages_finished_twice(follower) or finished[job_id] > 1:
            report.duplicated += 1
    report.api_requests = len(api.latencies_ms)
    report.api_p50_ms = round(_percentile(api.latencies_ms, 0.50), 1)
    report.api_p95_ms = round(_percentile(api.latencies_ms, 0.95), 1)
    return report


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--kill-every", type=float, default=15.0, help="seconds between worker SIGKILLs")
    parser.add_argument("--no-redis-restart", action="store_true")
    parser.add_argument("--max-kills", type=int, help="stop killing after this many (default: never)")
    parser.add_argument("--timeout", type=float, default=5400.0)
    parser.add_argument("--workdir", type=Path, default=Path("out/soak"))
    parser.add_argument("--out", type=Path, help="also write the JSON report here")
    args = parser.parse_args()

    engine = Engine.ensure(args.workdir / "engine")
    project = ComposeProject(engine, engine.base_image(), api_keys=TEST_KEYS, max_attempts=10)
    try:
        project.build()
        project.up()
        # A folder of its own: a scene is never synthesised over an earlier run's.
        uploads = make_uploads(Path(tempfile.mkdtemp(prefix="uploads-", dir=args.workdir)))
        report = run_soak(project, uploads.scene_zip, args.jobs, args.workers, args.kill_every,
                          restart_redis=not args.no_redis_restart, timeout_s=args.timeout, max_kills=args.max_kills)
    finally:
        project.close()
        engine.close()
    text = json.dumps(asdict(report), indent=2)
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0 if report.completed == report.jobs and report.duplicated == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
