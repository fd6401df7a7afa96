"""docker-compose.yml, scripts/serve.sh and deploy/k8s describe one topology with one set of commands."""

from __future__ import annotations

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
    assert k8s_commands() == compose_commands()


def test_redis_keeps_its_data_and_never_evicts():
    command = compose_commands()["redis"]
    assert command[command.index("--appendonly") + 1] == "yes"
    assert command[command.index("--maxmemory-policy") + 1] == "noeviction"


def test_the_services_share_one_store_volume_and_the_inpainter_reserves_a_gpu():
    services = compose()["services"]
    for name in ("api", "reconstruct-worker", "inpaint-worker"):
        assert "store:/data" in services[name]["volumes"]
        assert services[name]["environment"]["G4SPLAT_ARTIFACT_ROOT"].startswith("/data/")
    devices = services["inpaint-worker"]["deploy"]["resources"]["reservations"]["devices"]
    assert devices[0]["capabilities"] == ["gpu"] and devices[0]["count"] == 1


def test_every_dockerfile_compose_builds_exists():
    for service in compose()["services"].values():
        build = service.get("build")
        if build:
            assert (REPO_ROOT / build["context"] / build["dockerfile"]).is_file()
