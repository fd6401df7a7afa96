# The service: Redis (broker and live events), the API, a reconstruct worker and an inpaint
# worker (CPU, OpenCV Telea), sharing one volume for the artifact store. It runs on a machine
# without a GPU:
#
#   export G4SPLAT_API_KEYS=alice:$(printf %s "$KEY" | sha256sum | cut -d' ' -f1)
#   docker compose up --build -d            # the API on http://127.0.0.1:8000 (the port is
#                                           # published by docker-compose.override.yml)
#   docker compose up --scale reconstruct-worker=3 -d
#
# The diffusion inpainters run on a GPU each, one profile per backend, when their weights lie
# in $G4SPLAT_WEIGHTS_HOST_DIR/<backend>/ (default ./weights; `g4splat weights check` validates
# a folder); each serves its own queue, inpaint.<backend>, and fails at start without them:
#
#   docker compose --profile see3d up -d    # or seva, viewcrafter, diffusers; several at once too
#
# scripts/serve.sh runs the same commands as local processes (`make serve`); a test checks
# that the two agree. The job records on the shared volume are the truth: Redis may lose its
# data and the workers' reconciler re-enqueues what was lost. tests/compose runs this file on
# a real engine with tests/compose/docker-compose.test.yml on top (host networking, a local
# base image, test keys), without the override: host networking publishes no ports.

x-g4splat-env: &g4splat-env
  G4SPLAT_ARTIFACT_ROOT: /data/store
  G4SPLAT_REDIS_URL: redis://redis:6379/0
  G4SPLAT_WEIGHTS_DIR: /data/weights
  HF_HUB_OFFLINE: "1"

x-reconstructor-build: &reconstructor-build
  context: .
  dockerfile: deploy/docker/Dockerfile
  target: reconstructor
  args:
    BASE_IMAGE: ${G4SPLAT_BASE_IMAGE:-python:3.11-slim}

# A diffusion inpainter: its own image (CUDA torch from PyPI), queue and GPU.
x-diffusion-inpainter: &diffusion-inpainter
  build:
    context: .
    dockerfile: deploy/docker/Dockerfile
    target: inpainter
    args:
      BASE_IMAGE: ${G4SPLAT_BASE_IMAGE:-python:3.11-slim}
      TORCH_INDEX_URL: https://pypi.org/simple
  image: g4splat-inpainter:latest
  command: [g4splat, worker, inpaint, --pool, prefork, --concurrency, "1"]
  volumes:
    - store:/data
    - ${G4SPLAT_WEIGHTS_HOST_DIR:-./weights}:/data/weights:ro
  depends_on:
    redis:
      condition: service_healthy
  deploy:
    resources:
      reservations:
        devices:
          - driver: nvidia
            count: 1
            capabilities: [gpu]
  # TERM lets the running request finish; the model loads once per process.
  stop_grace_period: 120s
  restart: unless-stopped

services:
  redis:
    image: redis:7.2-alpine
    command: [redis-server, --appendonly, "yes", --appendfsync, everysec, --maxmemory-policy, noeviction]
    volumes:
      - redis-data:/data
    healthcheck:
      test: [CMD, redis-cli, ping]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  api:
    build: *reconstructor-build
    image: g4splat-reconstructor:latest
    command: [g4splat, serve]
    environment:
      <<: *g4splat-env
      G4SPLAT_HOST: 0.0.0.0
      G4SPLAT_PORT: "8000"
      G4SPLAT_API_KEYS: ${G4SPLAT_API_KEYS:?set G4SPLAT_API_KEYS to owner:sha256-of-key pairs}
    volumes:
      - store:/data
    depends_on:
      redis:
        condition: service_healthy
    restart: unless-stopped

  reconstruct-worker:
    build: *reconstructor-build
    image: g4splat-reconstructor:latest
    command: [g4splat, worker, reconstruct, --pool, prefork, --concurrency, "1"]
    environment:
      <<: *g4splat-env
      G4SPLAT_INPAINT_TRANSPORT: queue
    volumes:
      - store:/data
    depends_on:
      redis:
        condition: service_healthy
      api:
        condition: service_started
    # TERM makes Celery finish the running job first; a job cut after this is resumed later.
    stop_grace_period: 120s
    restart: unless-stopped

  # The weight-free inpainter, on the CPU: the reconstructor image holds its package.
  inpaint-worker:
    build: *reconstructor-build
    image: g4splat-reconstructor:latest
    command: [g4splat, worker, inpaint, --pool, prefork, --concurrency, "1"]
    environment:
      <<: *g4splat-env
      G4SPLAT_INPAINT_BACKENDS: opencv
    volumes:
      - store:/data
    depends_on:
      redis:
        condition: service_healthy
    restart: unless-stopped

  inpaint-see3d:
    <<: *diffusion-inpainter
    profiles: [see3d]
    environment:
      <<: *g4splat-env
      G4SPLAT_INPAINT_BACKENDS: see3d
      G4SPLAT_INPAINT_DEVICE: cuda

  inpaint-seva:
    <<: *diffusion-inpainter
    profiles: [seva]
    environment:
      <<: *g4splat-env
      G4SPLAT_INPAINT_BACKENDS: seva
      G4SPLAT_INPAINT_DEVICE: cuda

  inpaint-viewcrafter:
    <<: *diffusion-inpainter
    profiles: [viewcrafter]
    environment:
      <<: *g4splat-env
      G4SPLAT_INPAINT_BACKENDS: viewcrafter
      G4SPLAT_INPAINT_DEVICE: cuda

  inpaint-diffusers:
    <<: *diffusion-inpainter
    profiles: [diffusers]
    environment:
      <<: *g4splat-env
      G4SPLAT_INPAINT_BACKENDS: diffusers
      G4SPLAT_INPAINT_DEVICE: cuda

volumes:
  store:
  redis-data:
