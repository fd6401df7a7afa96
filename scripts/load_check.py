"""Load check: many test-preset jobs at once against the local topology; a JSON report.

    .venv/bin/python scripts/load_check.py [--jobs 20] [--workers 2] [--timeout 900]

Starts its own service with scripts/serve.sh (redis-server, the API, N reconstruct workers,
an inpaint worker) in a temporary folder on free loopback ports, builds a tiny procedural
scene, submits the jobs concurrently, follows them until they are final or the time is up,
stops the service, and prints:

- completed / failed: jobs that ended `succeeded` / `failed` (or `canceled`);
- lost: jobs that never became final within the time limit, or whose record vanished;
- duplicated: jobs that more than one attempt carried to success (from the workers' one
  log line per delivery), and jobs listing an artifact twice;
- latency_ms: p50/p95/max of every API request made while the jobs ran (submissions and
  status polls), and of each kind separately.

Bounded: at most 100 jobs, and the whole run stops at --timeout seconds.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import threading
import time
import zipfile
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import numpy as np

REPO = Path(__file__).resolve().parents[1]
FINAL = {"succeeded", "failed", "canceled"}
MAX_JOBS = 100


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


@dataclass
class Latencies:
    samples: dict[str, list[float]] = field(default_factory=dict)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def add(self, kind: str, seconds: float) -> None:
        with self.lock:
            self.samples.setdefault(kind, []).append(seconds * 1000.0)

    def summary(self) -> dict[str, dict[str, float]]:
        out = {}
        every = [v for values in self.samples.values() for v in values]
        for kind, values in {"all": every, **self.samples}.items():
            if values:
                arr = np.asarray(values)
                out[kind] = {
                    "count": int(arr.size),
                    "p50": round(float(np.percentile(arr, 50)), 1),
                    "p95": round(float(np.percentile(arr, 95)), 1),
                    "max": round(float(arr.max()), 1),
                }
        return out


def build_scene_zip(workdir: Path) -> Path:
    scene = workdir / "scene"
    g4splat = Path(sys.executable).parent / "g4splat"
    subprocess.run(
        [str(g4splat), "scene", "synth", "--out", str(scene), "--views", "20", "--width", "160", "--height", "120"],
        check=True,
        capture_output=True,
    )
    archive = workdir / "scene.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(scene.rglob("*")):
            rel = path.relative_to(scene)
            if path.is_file() and rel.parts[0] in ("images", "sparse", "split.json"):
                zf.write(path, rel.as_posix())
    return archive


def serve(action: str, env: dict[str, str]) -> None:
    subprocess.run(["bash", str(REPO / "scripts" / "serve.sh"), action], check=True, env=env, cwd=REPO,
                   stdout=subprocess.DEVNULL)


def timed(latencies: Latencies, kind: str, call):
    start = time.perf_counter()
    try:
        return call()
    finally:
        latencies.add(kind, time.perf_counter() - start)


def submit(client: httpx.Client, api: str, archive: bytes, seed: int, latencies: Latencies) -> str:
    response = timed(
        latencies,
        "submit",
        lambda: client.post(
            f"{api}/v1/jobs",
            data={"method": "2dgs", "preset": "test", "seed": str(seed)},
            files={"files": ("scene.zip", archive, "application/zip")},
        ),
    )
    response.raise_for_status()
    return response.json()["id"]


def follow(
    client: httpx.Client, api: str, job_ids: list[str], deadline: float, latencies: Latencies
) -> dict[str, dict | None]:
    jobs: dict[str, dict | None] = {}
    pending = list(job_ids)
    while pending and time.monotonic() < deadline:
        still = []
        for job_id in pending:
            response = timed(latencies, "status", lambda job_id=job_id: client.get(f"{api}/v1/jobs/{job_id}"))
            if response.status_code == 404:
                jobs[job_id] = None
                continue
            response.raise_for_status()
            job = response.json()
            jobs[job_id] = job
            if job["status"] not in FINAL:
                still.append(job_id)
        pending = still
        time.sleep(0.5)
    return jobs


def duplicated_jobs(log_dir: Path, jobs: dict[str, dict | None]) -> list[str]:
    successes: Counter[str] = Counter()
    for log in log_dir.glob("reconstruct-worker*.log"):
        successes.update(re.findall(r"job ([0-9a-f]{32}): succeeded \(attempt", log.read_text(errors="replace")))
    twice_listed = [
        job_id
        for job_id, job in jobs.items()
        if job is not None and len({a["name"] for a in job["artifacts"]}) != len(job["artifacts"])
    ]
    return sorted({job_id for job_id, n in successes.items() if n > 1} | set(twice_listed))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--jobs", type=int, default=20)
    parser.add_argument("--workers", type=int, default=2, help="reconstruct worker processes")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds for the whole run")
    parser.add_argument("--keep", action="store_true", help="keep the temporary folder (logs, store)")
    args = parser.parse_args(argv)
    if not 1 <= args.jobs <= MAX_JOBS:
        parser.error(f"--jobs must be in 1..{MAX_JOBS}")

    workdir = Path(tempfile.mkdtemp(prefix="g4splat-load-"))
    api_port = free_port()
    env = {
        **{k: v for k, v in os.environ.items() if not k.startswith("G4SPLAT_") or k == "G4SPLAT_EXTENSIONS_DIR"},
        "SERVE_DIR": str(workdir / "serve"),
        "REDIS_PORT": str(free_port()),
        "API_PORT": str(api_port),
        "VENV_BIN": str(Path(sys.executable).parent),
        "RECONSTRUCT_WORKERS": str(args.workers),
        "STOP_GRACE_S": "10",
        "G4SPLAT_INPAINT_BACKENDS": "mock",
    }
    api = f"http://127.0.0.1:{api_port}"
    started = time.monotonic()
    deadline = started + args.timeout
    latencies = Latencies()
    archive = build_scene_zip(workdir).read_bytes()
    # Built before the workers start, so that they do not all wait on one build.
    subprocess.run([sys.executable, "-m", "g4splat.render.cpu_backend", "--build"], check=True, env=env,
                   capture_output=True)
    serve("start", env)
    load_started = time.monotonic()
    try:
        with httpx.Client(timeout=120) as client:
            with ThreadPoolExecutor(max_workers=args.jobs) as pool:
                job_ids = list(pool.map(lambda s: submit(client, api, archive, s, latencies), range(args.jobs)))
            submitted = time.monotonic()
            jobs = follow(client, api, job_ids, deadline, latencies)
    finally:
        serve("stop", env)
    statuses = Counter(job["status"] if job else "missing" for job in jobs.values())
    lost = [job_id for job_id in job_ids if jobs.get(job_id) is None or jobs[job_id]["status"] not in FINAL]
    report = {
        "jobs": args.jobs,
        "reconstruct_workers": args.workers,
        "completed": statuses.get("succeeded", 0),
        "failed": statuses.get("failed", 0) + statuses.get("canceled", 0),
        "lost": len(lost),
        "duplicated": len(duplicated_jobs(workdir / "serve" / "logs", jobs)),
        "retried": sum(1 for job in jobs.values() if job and job["attempts"] > 1),
        "errors": sorted({job["error"]["code"] for job in jobs.values() if job and job["error"]}),
        "submit_s": round(submitted - load_started, 1),
        "jobs_wall_s": round(time.monotonic() - load_started, 1),
        "latency_ms": latencies.summary(),
        "workdir": str(workdir) if args.keep else None,
    }
    if not args.keep:
        shutil.rmtree(workdir, ignore_errors=True)
    print(json.dumps(report, indent=2))
    return 0 if report["lost"] == 0 and report["duplicated"] == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
