# Read by `docker compose up` beside docker-compose.yml (not when files are named with -f):
# the API's port on the host's loopback. Kept apart because a host-network deployment, such as
# the compose tests' (tests/compose/docker-compose.test.yml), cannot publish ports.
services:
  api:
    ports:
      - "127.0.0.1:${G4SPLAT_API_HOST_PORT:-8000}:8000"
