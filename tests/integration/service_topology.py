"""The service's processes as docker-compose.yml and scripts/serve.sh declare them."""

from __future__ import annotations

import re
import shlex
from pathlib import Path

import yaml

REPO_ROOT = Path(__file__).resolve().parents[2]
COMPOSE_FILE = REPO_ROOT / "docker-compose.yml"
SERVE_SCRIPT = REPO_ROOT / "scripts" / "serve.sh"
K8S_DIR = REPO_ROOT / "deploy" / "k8s"

# serve.sh's array for each compose service.
SERVE_ARRAYS = {
    "redis": "REDIS_CMD",
    "api": "API_CMD",
    "reconstruct-worker": "RECONSTRUCT_CMD",
    "inpaint-worker": "INPAINT_CMD",
}


def compose() -> dict:
    return yaml.safe_load(COMPOSE_FILE.read_text())


def compose_commands(profiles: bool = False) -> dict[str, list[str]]:
    """Service name -> its command (argv) in docker-compose.yml: those `docker compose up` starts,
    or with `profiles` also those of the profiles (the diffusion inpainters)."""
    return {
        name: [str(a) for a in service["command"]]
        for name, service in compose()["services"].items()
        if profiles or not service.get("profiles")
    }


def serve_commands() -> dict[str, list[str]]:
    """Service name -> the command scripts/serve.sh launches for it (before local-only flags)."""
    arrays = dict(re.findall(r"^([A-Z_]+_CMD)=\((.*)\)$", SERVE_SCRIPT.read_text(), flags=re.M))
    return {name: shlex.split(arrays[var]) for name, var in SERVE_ARRAYS.items() if var in arrays}


def serve_names() -> list[str]:
    match = re.search(r"^NAMES=\((.*)\)$", SERVE_SCRIPT.read_text(), flags=re.M)
    return shlex.split(match.group(1)) if match else []


def k8s_commands() -> dict[str, list[str]]:
    """Deployment name -> its first container's command in deploy/k8s."""
    commands = {}
    for path in sorted(K8S_DIR.glob("*.yaml")):
        for doc in yaml.safe_load_all(path.read_text()):
            if doc and doc.get("kind") == "Deployment":
                container = doc["spec"]["template"]["spec"]["containers"][0]
                commands[doc["metadata"]["name"]] = [str(a) for a in container["command"]]
    return commands
