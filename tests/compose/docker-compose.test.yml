# The compose tests' layer over docker-compose.yml (tests/compose/harness.py sets the G4_TEST_*
# variables): host networking, so that everything listens on 127.0.0.1 at ports the harness
# picked and no container gets an address; the local debootstrap base image (which also runs
# Redis: no registry is reachable); the machine's torch wheel (staged in deploy/docker/local);
# test keys (G4SPLAT_API_KEYS, as docker-compose.yml takes them); quick leases and reconciler; the mock and OpenCV inpainters.

x-test-env: &test-env
  G4SPLAT_ARTIFACT_ROOT: /data/store
  G4SPLAT_WEIGHTS_DIR: /data/weights
  HF_HUB_OFFLINE: "1"
  G4SPLAT_REDIS_URL: redis://127.0.0.1:${G4_TEST_REDIS_PORT}/0
  # A killed worker's job is taken over once its lease expires (another container cannot see
  # the holder's pid), and the reconciler re-enqueues what Redis lost within seconds.
  G4SPLAT_LEASE_TTL_S: "10"
  G4SPLAT_MAX_ATTEMPTS: ${G4_TEST_MAX_ATTEMPTS}
  G4SPLAT_WORKER_THREADS: "1"
  G4SPLAT_RECONCILE_INTERVAL_S: "1"
  G4SPLAT_RECONCILE_GRACE_S: "2"
  G4SPLAT_VISIBILITY_TIMEOUT_S: "3600"
  G4SPLAT_INPAINT_TRANSPORT: queue
  G4SPLAT_EVENTS_POLL_S: "0.2"
  G4SPLAT_EVENTS_KEEPALIVE_S: "1"
  OMP_NUM_THREADS: "1"
  MKL_NUM_THREADS: "1"

x-test-build: &test-build
  network: host
  args:
    BASE_IMAGE: ${G4_TEST_BASE_IMAGE}

services:
  redis:
    image: ${G4_TEST_BASE_IMAGE}
    network_mode: host
    working_dir: /data
    command: [redis-server, --appendonly, "yes", --appendfsync, everysec, --maxmemory-policy, noeviction,
              --bind, 127.0.0.1, --port, "${G4_TEST_REDIS_PORT}", --dir, /data]
    healthcheck:
      test: [CMD, redis-cli, -p, "${G4_TEST_REDIS_PORT}", ping]
      interval: 1s
      timeout: 3s
      retries: 30

  api:
    build: *test-build
    image: ${G4_TEST_IMAGE}
    network_mode: host
    environment:
      <<: *test-env
      G4SPLAT_HOST: 127.0.0.1
      G4SPLAT_PORT: "${G4_TEST_API_PORT}"

  reconstruct-worker:
    build: *test-build
    image: ${G4_TEST_IMAGE}
    network_mode: host
    environment:
      <<: *test-env
    stop_grace_period: 10s

  inpaint-worker:
    build: *test-build
    image: ${G4_TEST_IMAGE}
    network_mode: host
    environment:
      <<: *test-env
      G4SPLAT_INPAINT_BACKENDS: mock,opencv

  # Built and run by test_compose_diffusion.py with `docker run` (its GPU reservation has no
  # device here); the machine's CPU torch wheel replaces PyPI's CUDA build.
  inpaint-see3d:
    build:
      network: host
      args:
        BASE_IMAGE: ${G4_TEST_BASE_IMAGE}
        # The local wheel is used either way; the reconstructor's value shares its cached layers.
        TORCH_INDEX_URL: https://download.pytorch.org/whl/cpu
    image: ${G4_TEST_INPAINTER_IMAGE}
    network_mode: host
