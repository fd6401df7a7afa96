"""The service as real processes for a test: redis-server, uvicorn and both Celery workers.

Each process runs the command docker-compose.yml gives it (the `g4splat` program taken from
this virtualenv), in its own process group, logging to `<workdir>/logs/<name>.log`. Every
service gets its own artifact root and Redis port; settings come from G4SPLAT_* variables.
"""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import httpx
import pytest
from service_topology import compose_commands

from fixtures.redis_server import _answers_ping, free_port

VENV_BIN = Path(sys.executable).parent

# A quick reconciler, so that the fault tests see lost messages re-enqueued in seconds. Dead
# holders on this host are taken over at once, so the lease TTL need not be short.
TEST_SETTINGS = {
    "G4SPLAT_LEASE_TTL_S": "30",
    "G4SPLAT_MAX_ATTEMPTS": "3",
    # One thread per job: below torch's default on any machine with 2+ cores, so the job record
    # shows whether the worker's budget reached the job.
    "G4SPLAT_WORKER_THREADS": "1",
    "G4SPLAT_RECONCILE_INTERVAL_S": "1",
    "G4SPLAT_RECONCILE_GRACE_S": "2",
    "G4SPLAT_VISIBILITY_TIMEOUT_S": "3600",
    "G4SPLAT_INPAINT_TRANSPORT": "queue",
    "G4SPLAT_INPAINT_BACKENDS": "mock,opencv",
    "G4SPLAT_EVENTS_POLL_S": "0.2",
    "G4SPLAT_EVENTS_KEEPALIVE_S": "1",
    "HF_HUB_OFFLINE": "1",
}
# Not service settings: passed through from the test's environment.
PASSED_THROUGH = ("G4SPLAT_EXTENSIONS_DIR",)


def _command(name: str, pool: str | None = None) -> list[str]:
    argv = list(compose_commands()[name])
    if argv[0] == "g4splat":
        argv[0] = str(VENV_BIN / "g4splat")
    if pool is not None:
        argv[argv.index("--pool") + 1] = pool
    return argv


def _children(pid: int) -> list[int]:
    """Pids whose parent is `pid` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
        except OSError:
            continue
        fields = stat.rpartition(")")[2].split()
        if int(fields[1]) == pid and fields[0] != "Z":
            found.append(int(entry.name))
    return found


@dataclass
class ServiceProcesses:
    workdir: Path
    redis_port: int = field(default_factory=free_port)
    api_port: int = field(default_factory=free_port)
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    groups: list[int] = field(default_factory=list)
    extra_env: dict[str, str] = field(default_factory=dict)

    @property
    def store_root(self) -> Path:
        return self.workdir / "store"

    @property
    def redis_url(self) -> str:
        return f"redis://127.0.0.1:{self.redis_port}/0"

    @property
    def api_url(self) -> str:
        return f"http://127.0.0.1:{self.api_port}"

    def env(self) -> dict[str, str]:
        env = {k: v for k, v in os.environ.items() if not k.startswith("G4SPLAT_") or k in PASSED_THROUGH}
        env.update(TEST_SETTINGS)
        env.update(
            G4SPLAT_ARTIFACT_ROOT=str(self.store_root),
            G4SPLAT_REDIS_URL=self.redis_url,
            G4SPLAT_HOST="127.0.0.1",
            G4SPLAT_PORT=str(self.api_port),
        )
        env.update(self.extra_env)
        return env

    def log_path(self, name: str) -> Path:
        return self.workdir / "logs" / f"{name}.log"

    def _spawn(self, name: str, argv: list[str]) -> subprocess.Popen:
        self.log_path(name).parent.mkdir(parents=True, exist_ok=True)
        log = open(self.log_path(name), "ab")
        proc = subprocess.Popen(argv, stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                env=self.env(), cwd=self.workdir, start_new_session=True)
        log.close()
        self.procs[name] = proc
        self.groups.append(proc.pid)
        return proc

    # Redis ---------------------------------------------------------------------------------

    def start_redis(self) -> None:
        if shutil.which("redis-server") is None:
            pytest.skip("redis-server is not installed (apt-get install redis-server)")
        data = self.workdir / "redis"
        data.mkdir(parents=True, exist_ok=True)
        argv = _command("redis") + ["--port", str(self.redis_port), "--bind", "127.0.0.1", "--dir", str(data)]
        proc = self._spawn("redis", argv)
        self._wait(lambda: _answers_ping(self.redis_port), "redis", proc, 15)

    def restart_redis_empty(self) -> None:
        """Kill Redis, delete everything it kept on disk, and start it again on the same port."""
        self.kill("redis", signal.SIGKILL)
        shutil.rmtree(self.workdir / "redis", ignore_errors=True)
        self.start_redis()

    # API and workers -----------------------------------------------------------------------

    def start_api(self) -> None:
        proc = self._spawn("api", _command("api"))
        self._wait(self._api_answers, "api", proc, 60)

    def start_reconstruct_worker(self, pool: str = "prefork", name: str = "reconstruct-worker") -> None:
        self._start_worker(name, _command("reconstruct-worker", pool))

    def start_inpaint_worker(self, pool: str = "prefork", ready_timeout_s: float = 60) -> None:
        """`ready_timeout_s`: a worker loading diffusion models is ready only once they are loaded."""
        self._start_worker("inpaint-worker", _command("inpaint-worker", pool), ready_timeout_s)

    def _start_worker(self, name: str, argv: list[str], ready_timeout_s: float = 60) -> None:
        log = self.log_path(name)
        offset = log.stat().st_size if log.exists() else 0
        proc = self._spawn(name, argv)
        self._wait(lambda: b" ready." in log.read_bytes()[offset:], name, proc, ready_timeout_s)

    def _api_answers(self) -> bool:
        try:
            return httpx.get(f"{self.api_url}/healthz", timeout=1.0).status_code == 200
        except httpx.HTTPError:
            return False

    def _wait(self, ready, name: str, proc: subprocess.Popen, timeout_s: float) -> None:
        deadline = time.monotonic() + timeout_s
        while not ready():
            if proc.poll() is not None:
                raise RuntimeError(f"{name} exited with {proc.returncode}:\n{self.tail(name)}")
            if time.monotonic() > deadline:
                raise RuntimeError(f"{name} not ready within {timeout_s} s:\n{self.tail(name)}")
            time.sleep(0.1)

    def pool_children(self, name: str) -> list[int]:
        return _children(self.procs[name].pid)

    def kill(self, name: str, sig: int = signal.SIGKILL) -> None:
        """Send `sig` to the process `name` (only it, not its group) and reap it if it dies."""
        proc = self.procs.pop(name)
        if proc.poll() is None:
            proc.send_signal(sig)
            proc.wait(timeout=30)

    def stop(self, name: str, timeout_s: float = 15.0) -> None:
        proc = self.procs.pop(name, None)
        if proc is None:
            return
        if proc.poll() is None:
            proc.terminate()
            try:
                proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:
                pass
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        if proc.poll() is None:
            proc.wait(timeout=10)

    def stop_all(self) -> None:
        for name in reversed(list(self.procs)):
            self.stop(name, timeout_s=5.0)
        # Pool children orphaned by a killed worker are still in their group.
        for group in self.groups:
            try:
                os.killpg(group, signal.SIGKILL)
            except ProcessLookupError:
                pass

    def tail(self, name: str, lines: int = 40) -> str:
        path = self.log_path(name)
        if not path.exists():
            return "(no log)"
        return "\n".join(path.read_text(errors="replace").splitlines()[-lines:])

    def tails(self) -> str:
        names = sorted(p.stem for p in (self.workdir / "logs").glob("*.log"))
        return "\n".join(f"--- {name} ---\n{self.tail(name)}" for name in names)
