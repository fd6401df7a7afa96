# The service: Redis (broker and live events), the API, a reconstruct worker (CPU) and an
# inpaint worker (one GPU), sharing one volume for the artifact store.
#
#   G4SPLAT_API_KEYS=alice:$(printf %s "$KEY" | sha256sum | cut -d' ' -f1) docker compose up --build
#
# scripts/serve.sh runs the same commands as local processes (`make serve`); a test checks
# that the two agree. The job records on the shared volume are the truth: Redis may lose its
# data and the workers' reconciler re-enqueues what was lost.
name: g4splat

x-g4splat-env: &g4splat-env
  G4SPLAT_ARTIFACT_ROOT: /data/store
  G4SPLAT_REDIS_URL: redis://redis:6379/0
  G4SPLAT_WEIGHTS_DIR: /data/weights
  HF_HUB_OFFLINE: "1"

x-reconstructor-build: &reconstructor-build
  context: .
  dockerfile: deploy/docker/reconstructor.Dockerfile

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
    ports:
      - "127.0.0.1:8000:8000"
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

  inpaint-worker:
    build:
      context: .
      dockerfile: deploy/docker/inpainter.Dockerfile
    image: g4splat-inpainter:latest
    command: [g4splat, worker, inpaint, --pool, prefork, --concurrency, "1"]
    environment:
      <<: *g4splat-env
      G4SPLAT_INPAINT_BACKENDS: opencv
      G4SPLAT_INPAINT_DEVICE: cuda
    volumes:
      - store:/data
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
    restart: unless-stopped

volumes:
  store:
  redis-data:
