"""A real Docker engine and docker-compose.yml on it, for the compose tests and the soak.

`Engine.ensure()` installs Debian's docker.io and docker-compose when they are missing, starts
`dockerd` (bridge off, no iptables) when none answers and never touches one it did not start,
and makes the local base image once (debootstrap minbase, cached by the content of its recipe).
`ComposeProject` builds the images and runs `docker-compose.yml` with
`tests/compose/docker-compose.test.yml` on top: host networking, everything on 127.0.0.1 at
free ports, test keys. Everything either starts is stopped, by id, by `close()`.

Whatever cannot be had (not root, no apt, an engine that does not start) raises `EngineUnavailable`
with the reason, which the tests turn into a skip.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path

import httpx

REPO_ROOT = Path(__file__).resolve().parents[2]
COMPOSE_FILE = REPO_ROOT / "docker-compose.yml"
TEST_OVERRIDE = Path(__file__).resolve().parent / "docker-compose.test.yml"
LOCAL_FILES = REPO_ROOT / "deploy" / "docker" / "local"
APT_LOCK = "/tmp/g4-apt.lock"
APT_PACKAGES = ("docker.io", "docker-compose", "debootstrap")

BASE_NAME = "localbase"
# What the base image is made of; its digest is in the image's tag, so a changed recipe remakes it.
BASE_RECIPE = {
    "suite": "bookworm",
    "variant": "minbase",
    # python3 for the images; redis-server, so that the test Redis needs no registry either.
    "include": ["python3", "python3-venv", "ca-certificates", "redis-server"],
}
RECONSTRUCTOR_IMAGE = "g4splat-reconstructor:compose-test"
INPAINTER_IMAGE = "g4splat-inpainter:compose-test"
# Owner -> API key of the test projects.
TEST_KEYS = {"alice": "compose-alice-key", "bob": "compose-bob-key"}


class EngineUnavailable(RuntimeError):
    """No Docker engine can be had on this machine; the message says why."""


def _run(argv: list[str], timeout_s: float = 120, check: bool = True, **kwargs) -> subprocess.CompletedProcess:
    kwargs.setdefault("stdin", subprocess.DEVNULL)
    done = subprocess.run(argv, capture_output=True, text=True, timeout=timeout_s, **kwargs)
    if check and done.returncode != 0:
        raise RuntimeError(f"`{' '.join(argv)}` exited with {done.returncode}:\n{done.stdout[-3000:]}\n{done.stderr[-3000:]}")
    return done


def _apt_install(packages: list[str]) -> None:
    """Debian's packages, serialised with the other users of apt on this machine."""
    if os.geteuid() != 0:
        raise EngineUnavailable(f"not root, cannot apt-get install {' '.join(packages)}")
    if shutil.which("apt-get") is None or shutil.which("flock") is None:
        raise EngineUnavailable(f"no apt-get here to install {' '.join(packages)}")
    env = dict(os.environ, DEBIAN_FRONTEND="noninteractive")
    script = f"apt-get update -qq && apt-get install -y -qq --no-install-recommends {' '.join(packages)}"
    done = subprocess.run(["flock", APT_LOCK, "sh", "-c", script], capture_output=True, text=True, env=env, timeout=1200)
    if done.returncode != 0:
        raise EngineUnavailable(f"apt-get install {' '.join(packages)} failed: {done.stderr[-1500:]}")


def _debian_mirror() -> str:
    """The Debian mirror apt uses here (deb822 or one-line sources), for debootstrap."""
    for path in sorted(Path("/etc/apt/sources.list.d").glob("*.sources")):
        for line in path.read_text().splitlines():
            if line.startswith("URIs:") and "security" not in line:
                return line.split()[1]
    sources = Path("/etc/apt/sources.list")
    if sources.exists():
        for line in sources.read_text().splitlines():
            parts = line.split()
            if len(parts) >= 3 and parts[0] == "deb" and "security" not in parts[1]:
                return parts[1]
    return "http://deb.debian.org/debian"


@dataclass
class Engine:
    """The Docker engine of this machine; `started` is the dockerd this object launched, if any."""

    workdir: Path
    started: subprocess.Popen | None = None

    @classmethod
    def ensure(cls, workdir: Path) -> Engine:
        workdir.mkdir(parents=True, exist_ok=True)
        missing = [pkg for pkg, program in zip(APT_PACKAGES, ("dockerd", "docker-compose", "debootstrap"), strict=True)
                   if shutil.which(program) is None]
        if missing:
            _apt_install(missing)
        engine = cls(workdir)
        if not engine.answers():
            engine._start_dockerd()
        return engine

    def answers(self) -> bool:
        try:
            return _run(["docker", "info", "--format", "{{.ServerVersion}}"], timeout_s=20, check=False).returncode == 0
        except (OSError, subprocess.TimeoutExpired):
            return False

    def _start_dockerd(self) -> None:
        if os.geteuid() != 0:
            raise EngineUnavailable("no Docker engine answers and only root can start dockerd")
        log = open(self.workdir / "dockerd.log", "ab")
        # Niced, so that image builds and containers yield to the other users of the machine.
        self.started = subprocess.Popen(
            ["nice", "-n", "10", "dockerd", "--bridge=none", "--iptables=false", "--ip-masq=false",
             "--pidfile", str(self.workdir / "dockerd.pid")],
            stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True,
        )
        log.close()
        deadline = time.monotonic() + 60
        while not self.answers():
            if self.started.poll() is not None or time.monotonic() > deadline:
                tail = (self.workdir / "dockerd.log").read_text(errors="replace")[-1500:]
                self.close()
                raise EngineUnavailable(f"dockerd did not start:\n{tail}")
            time.sleep(0.5)

    def base_image(self) -> str:
        """The debootstrap base image, made once per recipe (a few minutes) and reused."""
        digest = hashlib.sha256(json.dumps(BASE_RECIPE, sort_keys=True).encode()).hexdigest()[:12]
        tag = f"{BASE_NAME}:{BASE_RECIPE['suite']}-{digest}"
        if _run(["docker", "image", "inspect", tag], check=False).returncode == 0:
            return tag
        root = self.workdir / "rootfs"
        shutil.rmtree(root, ignore_errors=True)
        recipe = BASE_RECIPE
        _run(["nice", "-n", "10", "debootstrap", f"--variant={recipe['variant']}", f"--include={','.join(recipe['include'])}",
              recipe["suite"], str(root), _debian_mirror()], timeout_s=1800)
        tar = subprocess.Popen(["tar", "-C", str(root), "-c", "."], stdout=subprocess.PIPE)
        try:
            _run(["docker", "import", "-", tag], timeout_s=900, stdin=tar.stdout)
        finally:
            tar.stdout.close()
            tar.wait()
        shutil.rmtree(root, ignore_errors=True)
        return tag

    def close(self) -> None:
        """Stop the dockerd this object started (TERM, then KILL); one it found running stays."""
        if self.started is None:
            return
        if self.started.poll() is None:
            self.started.send_signal(signal.SIGTERM)
            try:
                self.started.wait(timeout=60)
            except subprocess.TimeoutExpired:
                self.started.kill()
                self.started.wait(timeout=30)
        self.started = None


def _free_port() -> int:
    import socket

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def stage_local_files() -> None:
    """The machine's torch wheel and CA bundle into the build context (deploy/docker/local)."""
    folders = [Path(p) for p in os.environ.get("PIP_FIND_LINKS", "").split() if p] + [Path("/opt/wheels")]
    wheels = [w for folder in folders if folder.is_dir() for w in sorted(folder.glob("torch-2.13.0*.whl"))]
    for stale in LOCAL_FILES.glob("torch-*.whl"):
        if not wheels or stale.name != wheels[0].name:
            stale.unlink()
    if wheels:
        target = LOCAL_FILES / wheels[0].name
        if not target.exists() or target.stat().st_size != wheels[0].stat().st_size:
            target.unlink(missing_ok=True)
            try:
                os.link(wheels[0], target)
            except OSError:
                shutil.copy2(wheels[0], target)
    bundle = Path(os.environ.get("PIP_CERT") or "/etc/ssl/certs/ca-certificates.crt")
    staged = LOCAL_FILES / "ca-bundle.crt"
    if bundle.is_file() and (not staged.exists() or staged.read_bytes() != bundle.read_bytes()):
        shutil.copyfile(bundle, staged)


@dataclass
class ComposeProject:
    """docker-compose.yml + the test override, as one compose project on the engine."""

    engine: Engine
    base_image: str
    name: str = field(default_factory=lambda: f"g4test{uuid.uuid4().hex[:8]}")
    api_port: int = field(default_factory=_free_port)
    redis_port: int = field(default_factory=_free_port)
    api_keys: dict[str, str] = field(default_factory=dict)
    max_attempts: int = 3

    @property
    def api_url(self) -> str:
        return f"http://127.0.0.1:{self.api_port}"

    def env(self) -> dict[str, str]:
        keys = ",".join(f"{owner}:{hashlib.sha256(key.encode()).hexdigest()}" for owner, key in self.api_keys.items())
        env = {k: v for k, v in os.environ.items() if not k.startswith(("G4SPLAT_", "G4_TEST_"))}
        env.update(
            COMPOSE_DOCKER_CLI_BUILD="0",
            DOCKER_BUILDKIT="0",
            G4_TEST_BASE_IMAGE=self.base_image,
            G4_TEST_IMAGE=RECONSTRUCTOR_IMAGE,
            G4_TEST_INPAINTER_IMAGE=INPAINTER_IMAGE,
            G4_TEST_API_PORT=str(self.api_port),
            G4_TEST_REDIS_PORT=str(self.redis_port),
            G4SPLAT_API_KEYS=keys,
            G4_TEST_MAX_ATTEMPTS=str(self.max_attempts),
        )
        return env

    def compose(self, *args: str, timeout_s: float = 600, check: bool = True) -> subprocess.CompletedProcess:
        argv = ["docker-compose", "--ansi", "never", "-p", self.name, "-f", str(COMPOSE_FILE), "-f", str(TEST_OVERRIDE), *args]
        return _run(argv, timeout_s=timeout_s, check=check, env=self.env(), cwd=REPO_ROOT)

    def build(self) -> float:
        """Build the reconstructor image (api, workers); seconds it took (cached layers: a few)."""
        stage_local_files()
        start = time.monotonic()
        self.compose("build", "api", timeout_s=3600)
        return time.monotonic() - start

    def build_inpainter(self) -> float:
        """Build the diffusion inpainter image (the `inpaint-see3d` service's); seconds it took."""
        stage_local_files()
        start = time.monotonic()
        self.compose("--profile", "see3d", "build", "inpaint-see3d", timeout_s=3600)
        return time.monotonic() - start

    def run_inpainter(self, backend: str, weights: Path | None) -> str:
        """Start the inpainter image as compose's `inpaint-<backend>` runs it, without the GPU
        (none here), `weights` mounted at its weights folder; the container id (see `close`)."""
        name = f"{self.name}_inpaint-{backend}_run_{uuid.uuid4().hex[:6]}"
        argv = ["docker", "run", "-d", "--name", name, "--network", "host",
                "--label", f"com.docker.compose.project={self.name}",
                "-e", f"G4SPLAT_REDIS_URL=redis://127.0.0.1:{self.redis_port}/0",
                "-e", "G4SPLAT_ARTIFACT_ROOT=/data/store", "-e", "G4SPLAT_WEIGHTS_DIR=/data/weights",
                "-e", f"G4SPLAT_INPAINT_BACKENDS={backend}", "-e", "G4SPLAT_INPAINT_DEVICE=cpu", "-e", "HF_HUB_OFFLINE=1"]
        if weights is not None:
            argv += ["-v", f"{weights}:/data/weights:ro"]
        argv += [INPAINTER_IMAGE, "g4splat", "worker", "inpaint", "--pool", "prefork", "--concurrency", "1"]
        return _run(argv).stdout.strip()

    def is_running(self, container: str) -> bool:
        return _run(["docker", "inspect", "--format", "{{.State.Running}}", container]).stdout.strip() == "true"

    def wait_exit(self, container: str, timeout_s: float = 180) -> int:
        return int(_run(["docker", "wait", container], timeout_s=timeout_s).stdout.strip())

    def up(self, *services: str, scale: dict[str, int] | None = None) -> None:
        args = ["up", "-d", "--no-build"]
        for service, count in (scale or {}).items():
            args += ["--scale", f"{service}={count}"]
        self.compose(*args, *services, timeout_s=300)
        if not services or "api" in services:
            self.wait_api()

    def wait_api(self, timeout_s: float = 120) -> None:
        deadline = time.monotonic() + timeout_s
        while True:
            try:
                if httpx.get(f"{self.api_url}/readyz", timeout=2).status_code == 200:
                    return
            except httpx.HTTPError:
                pass
            if time.monotonic() > deadline:
                raise RuntimeError(f"the API at {self.api_url} was not ready in {timeout_s} s:\n{self.logs('api')}")
            time.sleep(0.5)

    def wait_workers(self, service: str, count: int, timeout_s: float = 120) -> None:
        """Until `count` containers of `service` have logged Celery's ready line."""
        deadline = time.monotonic() + timeout_s
        while True:
            ready = sum(" ready." in self.container_logs(cid) for cid in self.containers(service))
            if ready >= count:
                return
            if time.monotonic() > deadline:
                raise RuntimeError(f"{ready}/{count} {service} ready after {timeout_s} s:\n{self.logs(service)}")
            time.sleep(0.5)

    def containers(self, service: str, all_states: bool = False) -> list[str]:
        """Ids of the running (or, with `all_states`, every) container of `service`, by number."""
        out = _run(["docker", "ps", *(["-a"] if all_states else []), "--no-trunc",
                    "--format", '{{.ID}} {{.Label "com.docker.compose.container-number"}}',
                    "--filter", f"label=com.docker.compose.project={self.name}",
                    "--filter", f"label=com.docker.compose.service={service}"]).stdout
        rows = [line.split() for line in out.splitlines() if line.strip()]
        return [cid for cid, _ in sorted(rows, key=lambda row: int(row[1]))]

    def kill(self, container: str, restart_wait_s: float = 10) -> None:
        """SIGKILL one container; its restart policy brings it back, else (an engine that counts
        a kill as a stop) `docker start` does, as an operator would."""
        _run(["docker", "kill", "--signal", "KILL", container])
        deadline = time.monotonic() + restart_wait_s
        while time.monotonic() < deadline:
            if self.is_running(container):
                return
            time.sleep(0.5)
        _run(["docker", "start", container])

    def restart_redis_empty(self) -> None:
        """Kill Redis, remove its container and its data volume, and start a new, empty one."""
        for cid in self.containers("redis"):
            _run(["docker", "rm", "-f", cid])
        _run(["docker", "volume", "rm", f"{self.name}_redis-data"])
        self.compose("up", "-d", "--no-build", "--no-deps", "redis", timeout_s=120)

    def container_logs(self, container: str) -> str:
        done = _run(["docker", "logs", container], check=False)
        return done.stdout + done.stderr

    def logs(self, service: str | None = None, tail: int = 60) -> str:
        args = ["logs", "--no-color", "--tail", str(tail)] + ([service] if service else [])
        done = self.compose(*args, check=False, timeout_s=60)
        return done.stdout[-8000:] + done.stderr[-2000:]

    def close(self) -> None:
        """Remove every container and volume of the project, by id (then compose's own down)."""
        label = f"label=com.docker.compose.project={self.name}"
        ids = _run(["docker", "ps", "-aq", "--no-trunc", "--filter", label], check=False).stdout.split()
        if ids:
            _run(["docker", "rm", "-f", *ids], check=False, timeout_s=120)
        volumes = _run(["docker", "volume", "ls", "-q", "--filter", label], check=False).stdout.split()
        if volumes:
            _run(["docker", "volume", "rm", "-f", *volumes], check=False, timeout_s=120)
        self.compose("down", "-v", "--remove-orphans", "--timeout", "5", check=False, timeout_s=120)
