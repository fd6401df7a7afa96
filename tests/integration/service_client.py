"""Talking to a running service over HTTP, as a client would (loopback; `headers` carry a key)."""

from __future__ import annotations

import hashlib
import json
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import httpx

FINAL = {"succeeded", "failed", "canceled"}


def submit(api_url: str, *uploads: Path, headers: dict[str, str] | None = None, **options) -> dict:
    """POST the files (a zip, photos or a video) as a new job; returns the job as the API shows it."""
    fields = {"method": "2dgs", "preset": "test", **{k: str(v) for k, v in options.items()}}
    files = [("files", (path.name, path.read_bytes(), "application/octet-stream")) for path in uploads]
    response = httpx.post(f"{api_url}/v1/jobs", data=fields, files=files, headers=headers, timeout=120)
    assert response.status_code == 201, response.text
    return response.json()


def get_job(api_url: str, job_id: str, headers: dict[str, str] | None = None) -> dict:
    response = httpx.get(f"{api_url}/v1/jobs/{job_id}", headers=headers, timeout=10)
    response.raise_for_status()
    return response.json()


def wait_until(api_url: str, job_id: str, predicate, timeout_s: float, poll_s: float = 0.05,
               headers: dict[str, str] | None = None) -> dict:
    """Poll the job until `predicate(job)` holds; returns that job. AssertionError on timeout."""
    deadline = time.monotonic() + timeout_s
    job = get_job(api_url, job_id, headers)
    while not predicate(job):
        if time.monotonic() > deadline:
            state = f"{job['status']} (stage {job['stage']})"
            raise AssertionError(f"job {job_id} still {state} after {timeout_s} s: {job}")
        time.sleep(poll_s)
        job = get_job(api_url, job_id, headers)
    return job


def mid_job(job: dict) -> bool:
    """Running, with at least one stage done and at least one to go."""
    done = [s for s in job["stages"] if s["status"] == "done"]
    return job["status"] == "running" and len(done) >= 1 and job["stage"] not in ("", None)


def wait_final(api_url: str, job_id: str, timeout_s: float, headers: dict[str, str] | None = None) -> dict:
    return wait_until(api_url, job_id, lambda j: j["status"] in FINAL, timeout_s, poll_s=0.2, headers=headers)


def download(api_url: str, job: dict, name: str, headers: dict[str, str] | None = None) -> bytes:
    urls = {a["name"]: a["url"] for a in job["artifacts"]}
    assert name in urls, f"{name} not among the artifacts {sorted(urls)}"
    response = httpx.get(f"{api_url}{urls[name]}", headers=headers, timeout=60)
    response.raise_for_status()
    return response.content


@dataclass
class EventFollower:
    """Reads the job's server-sent events in a thread from the moment it starts."""

    api_url: str
    job_id: str
    headers: dict[str, str] | None = None
    events: list[tuple[str, dict]] = field(default_factory=list)
    error: Exception | None = None

    def __post_init__(self) -> None:
        self._thread = threading.Thread(target=self._follow, daemon=True)
        self._thread.start()

    def _follow(self) -> None:
        url = f"{self.api_url}/v1/jobs/{self.job_id}/events"
        try:
            with httpx.stream("GET", url, headers=self.headers, timeout=httpx.Timeout(10, read=120)) as r:
                kind = None
                for line in r.iter_lines():
                    if line.startswith("event: "):
                        kind = line.removeprefix("event: ")
                    elif line.startswith("data: ") and kind is not None:
                        self.events.append((kind, json.loads(line.removeprefix("data: "))))
                        kind = None
        except httpx.HTTPError as exc:
            self.error = exc

    def join(self, timeout_s: float = 30) -> list[tuple[str, dict]]:
        self._thread.join(timeout_s)
        assert not self._thread.is_alive(), "the events stream did not end with the job"
        assert self.error is None, f"the events stream broke: {self.error!r}"
        return self.events

    def stage_sequence(self) -> list[tuple[str, str]]:
        """(event type, stage) of the stage events, in the order they came."""
        wanted = ("stage_started", "stage_finished")
        return [(kind, data["stage"]) for kind, data in self.events if kind in wanted]


def assert_each_stage_completed_once(follower: EventFollower) -> Counter:
    """Every stage finished by exactly one attempt (others skipped it): its outputs were written once.

    Returns how many times each stage was skipped as already done ("resumed").
    """
    follower.join()
    runs = Counter(
        data["stage"]
        for kind, data in follower.events
        if kind == "stage_finished" and "resumed" not in data["message"]
    )
    assert runs and set(runs.values()) == {1}, runs
    return Counter(
        data["stage"] for kind, data in follower.events if kind == "stage_finished" and "resumed" in data["message"]
    )


def assert_artifacts_published_once(api_url: str, job: dict, headers: dict[str, str] | None = None) -> None:
    """Each output listed once, and what is served is what the record says was published."""
    names = [a["name"] for a in job["artifacts"]]
    assert "mesh.ply" in names and len(names) == len(set(names))
    # Archives (sha256 null) are built on first download; the published files carry their digest.
    for artifact in (a for a in job["artifacts"] if a["sha256"] is not None):
        data = download(api_url, job, artifact["name"], headers)
        assert hashlib.sha256(data).hexdigest() == artifact["sha256"]
