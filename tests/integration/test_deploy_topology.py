"""docker-compose.yml, scripts/serve.sh and deploy/k8s describe one topology with one set of commands."""

from __future__ import annotations

from g4splat_shared.enums import InpainterBackend
from service_topology import (
    REPO_ROOT,
    compose,
    compose_commands,
    k8s_commands,
    serve_commands,
    serve_names,
)

SERVICES = {"redis", "api", "reconstruct-worker", "inpaint-worker"}


def test_compose_and_serve_declare_the_same_services_and_commands():
    assert set(compose_commands()) == SERVICES
    assert set(serve_names()) == SERVICES
    assert serve_commands() == compose_commands()


def test_kubernetes_deployments_run_the_same_commands():
    deployments = k8s_commands()
    assert set(compose_commands()) - {"redis"} <= set(deployments)
    everything = compose_commands(profiles=True)
    assert {name: everything[name] for name in deployments} == deployments


def test_redis_keeps_its_data_and_never_evicts():
    command = compose_commands()["redis"]
    assert command[command.index("--appendonly") + 1] == "yes"
    assert command[command.index("--maxmemory-policy") + 1] == "noeviction"


def test_the_services_share_one_store_volume_and_only_diffusion_inpainters_reserve_a_gpu():
    services = compose()["services"]
    for name in ("api", "reconstruct-worker", "inpaint-worker"):
        assert "store:/data" in services[name]["volumes"]
        assert services[name]["environment"]["G4SPLAT_ARTIFACT_ROOT"].startswith("/data/")
        assert "deploy" not in services[name], f"{name} runs without a GPU"
    assert services["inpaint-worker"]["environment"]["G4SPLAT_INPAINT_BACKENDS"] == "opencv"


def test_each_diffusion_backend_has_its_profile_queue_weights_and_gpu():
    services = compose()["services"]
    diffusion = {b.value for b in InpainterBackend} - {"opencv", "mock"}
    for backend in diffusion:
        service = services[f"inpaint-{backend}"]
        assert service["profiles"] == [backend]
        assert service["environment"]["G4SPLAT_INPAINT_BACKENDS"] == backend
        assert service["environment"]["G4SPLAT_INPAINT_DEVICE"] == "cuda"
        assert service["build"]["target"] == "inpainter"
        assert any(volume.endswith(":/data/weights:ro") for volume in service["volumes"])
        (device,) = service["deploy"]["resources"]["reservations"]["devices"]
        assert device["capabilities"] == ["gpu"] and device["count"] == 1


def test_every_dockerfile_compose_builds_exists():
    for service in compose()["services"].values():
        build = service.get("build")
        if build:
            dockerfile = REPO_ROOT / build["context"] / build["dockerfile"]
            assert dockerfile.is_file()
            assert f" AS {build['target']}" in dockerfile.read_text()
