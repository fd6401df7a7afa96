"""Talking to a running service over HTTP, as a client would (loopback, no API keys)."""

from __future__ import annotations

import json
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx

FINAL = {"succeeded", "failed", "canceled"}


def submit(api_url: str, scene_zip: Path, **options) -> dict:
    """POST the zip as a new job; returns the job as the API shows it."""
    fields = {"method": "2dgs", "preset": "test", **{k: str(v) for k, v in options.items()}}
    with open(scene_zip, "rb") as fh:
        response = httpx.post(
            f"{api_url}/v1/jobs", data=fields, files={"files": (scene_zip.name, fh, "application/zip")}, timeout=60
        )
    assert response.status_code == 201, response.text
    return response.json()


def get_job(api_url: str, job_id: str) -> dict:
    response = httpx.get(f"{api_url}/v1/jobs/{job_id}", timeout=10)
    response.raise_for_status()
    return response.json()


def wait_until(api_url: str, job_id: str, predicate, timeout_s: float, poll_s: float = 0.05) -> dict:
    """Poll the job until `predicate(job)` holds; returns that job. AssertionError on timeout."""
    deadline = time.monotonic() + timeout_s
    job = get_job(api_url, job_id)
    while not predicate(job):
        if time.monotonic() > deadline:
            state = f"{job['status']} (stage {job['stage']})"
            raise AssertionError(f"job {job_id} still {state} after {timeout_s} s: {job}")
        time.sleep(poll_s)
        job = get_job(api_url, job_id)
    return job


def wait_final(api_url: str, job_id: str, timeout_s: float) -> dict:
    return wait_until(api_url, job_id, lambda j: j["status"] in FINAL, timeout_s, poll_s=0.2)


def download(api_url: str, job: dict, name: str) -> bytes:
    urls = {a["name"]: a["url"] for a in job["artifacts"]}
    assert name in urls, f"{name} not among the artifacts {sorted(urls)}"
    response = httpx.get(f"{api_url}{urls[name]}", timeout=60)
    response.raise_for_status()
    return response.content


@dataclass
class EventFollower:
    """Reads the job's server-sent events in a thread from the moment it starts."""

    api_url: str
    job_id: str
    events: list[tuple[str, dict]] = field(default_factory=list)
    error: Exception | None = None

    def __post_init__(self) -> None:
        self._thread = threading.Thread(target=self._follow, daemon=True)
        self._thread.start()

    def _follow(self) -> None:
        url = f"{self.api_url}/v1/jobs/{self.job_id}/events"
        try:
            with httpx.stream("GET", url, timeout=httpx.Timeout(10, read=120)) as r:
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
