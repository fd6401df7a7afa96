#!/usr/bin/env bash
# The service as local processes: the topology of docker-compose.yml on one machine.
#
#   scripts/serve.sh start    redis-server, the API, a reconstruct worker and an inpaint worker
#   scripts/serve.sh stop     stops them (TERM, then KILL after a grace period)
#   scripts/serve.sh status   which of them run
#
# State lives under $SERVE_DIR (default out/serve): logs/<name>.log, pids/<name>.pid, the
# artifact store (store/) and Redis' append-only file (redis/). The commands below are the
# ones docker-compose.yml runs (tests/integration/test_deploy_topology.py checks it); only the
# environment and Redis' local port, folder and bind address differ.
set -euo pipefail
cd "$(dirname "$0")/.."

SERVE_DIR=${SERVE_DIR:-out/serve}
mkdir -p "$SERVE_DIR"
SERVE_DIR=$(cd "$SERVE_DIR" && pwd)
REDIS_PORT=${REDIS_PORT:-6390}
API_PORT=${API_PORT:-8000}
VENV_BIN=${VENV_BIN:-.venv/bin}
STOP_GRACE_S=${STOP_GRACE_S:-20}
# Like `docker compose up --scale reconstruct-worker=N`.
RECONSTRUCT_WORKERS=${RECONSTRUCT_WORKERS:-1}

# --- the commands, as in docker-compose.yml -------------------------------------------------
REDIS_CMD=(redis-server --appendonly yes --appendfsync everysec --maxmemory-policy noeviction)
API_CMD=(g4splat serve)
RECONSTRUCT_CMD=(g4splat worker reconstruct --pool prefork --concurrency 1)
INPAINT_CMD=(g4splat worker inpaint --pool prefork --concurrency 1)
# ----------------------------------------------------------------------------------------------

NAMES=(redis api reconstruct-worker inpaint-worker)

VENV_BIN=$(cd "$VENV_BIN" 2>/dev/null && pwd || echo "$VENV_BIN")
export G4SPLAT_ARTIFACT_ROOT=${G4SPLAT_ARTIFACT_ROOT:-$SERVE_DIR/store}
export G4SPLAT_REDIS_URL=${G4SPLAT_REDIS_URL:-redis://127.0.0.1:$REDIS_PORT/0}
export G4SPLAT_HOST=${G4SPLAT_HOST:-127.0.0.1}
export G4SPLAT_PORT=$API_PORT
export G4SPLAT_INPAINT_BACKENDS=${G4SPLAT_INPAINT_BACKENDS:-opencv,mock}
export HF_HUB_OFFLINE=${HF_HUB_OFFLINE:-1}

pid_file() { echo "$SERVE_DIR/pids/$1.pid"; }

is_running() {
  local file
  file=$(pid_file "$1")
  [ -f "$file" ] && kill -0 "$(cat "$file")" 2>/dev/null
}

launch() {
  # Each process leads its own process group, so stop reaches a worker's pool children too.
  local name=$1
  shift
  if is_running "$name"; then
    echo "serve: $name already running (pid $(cat "$(pid_file "$name")"))"
    return
  fi
  # Programs of the virtualenv by full path; PATH stays as it is, so that the native rasterizer
  # is built by the same ninja as at setup.
  local program=$1
  shift
  [ -x "$VENV_BIN/$program" ] && program="$VENV_BIN/$program"
  setsid "$program" "$@" >>"$SERVE_DIR/logs/$name.log" 2>&1 </dev/null &
  echo $! >"$(pid_file "$name")"
  echo "serve: started $name (pid $!, log $SERVE_DIR/logs/$name.log)"
}

wait_for_port() {
  local name=$1 port=$2 deadline=$((SECONDS + 60))
  until (exec 3<>"/dev/tcp/127.0.0.1/$port") 2>/dev/null; do
    if ! is_running "$name"; then
      echo "serve: $name exited; see $SERVE_DIR/logs/$name.log" >&2
      tail -n 20 "$SERVE_DIR/logs/$name.log" >&2 || true
      exit 1
    fi
    if [ $SECONDS -ge $deadline ]; then
      echo "serve: $name did not listen on port $port within 60 s" >&2
      exit 1
    fi
    sleep 0.2
  done
}

start() {
  mkdir -p "$SERVE_DIR/logs" "$SERVE_DIR/pids" "$SERVE_DIR/redis" "$G4SPLAT_ARTIFACT_ROOT"
  command -v redis-server >/dev/null || { echo "serve: redis-server not found (apt-get install redis-server)" >&2; exit 1; }
  [ -x "$VENV_BIN/g4splat" ] || { echo "serve: g4splat not found in $VENV_BIN (run make setup)" >&2; exit 1; }
  launch redis "${REDIS_CMD[@]}" --port "$REDIS_PORT" --bind 127.0.0.1 --dir "$SERVE_DIR/redis"
  wait_for_port redis "$REDIS_PORT"
  launch api "${API_CMD[@]}"
  launch reconstruct-worker "${RECONSTRUCT_CMD[@]}"
  local i
  for ((i = 2; i <= RECONSTRUCT_WORKERS; i++)); do
    launch "reconstruct-worker-$i" "${RECONSTRUCT_CMD[@]}"
  done
  launch inpaint-worker "${INPAINT_CMD[@]}"
  wait_for_port api "$API_PORT"
  echo "serve: API on http://127.0.0.1:$API_PORT (store $G4SPLAT_ARTIFACT_ROOT, redis port $REDIS_PORT)"
}

stop_one() {
  local name=$1 file pid deadline
  file=$(pid_file "$name")
  [ -f "$file" ] || return 0
  pid=$(cat "$file")
  if kill -0 "$pid" 2>/dev/null; then
    # TERM to the leader only: a Celery worker then finishes its running job (warm shutdown)
    # and stops its pool itself. Past the grace period the group is killed; the job's lease
    # then names a dead process and the reconciler of the next start runs it again.
    kill -TERM "$pid" 2>/dev/null || true
    deadline=$((SECONDS + STOP_GRACE_S))
    while kill -0 "$pid" 2>/dev/null && [ $SECONDS -lt $deadline ]; do sleep 0.2; done
    if kill -0 "$pid" 2>/dev/null; then
      echo "serve: $name did not stop within ${STOP_GRACE_S} s; killing it"
    fi
    echo "serve: stopped $name"
  fi
  kill -KILL -- "-$pid" 2>/dev/null || true
  rm -f "$file"
}

stop() {
  local i file
  for file in "$SERVE_DIR"/pids/reconstruct-worker-*.pid; do
    [ -e "$file" ] && stop_one "$(basename "$file" .pid)"
  done
  for ((i = ${#NAMES[@]} - 1; i >= 0; i--)); do
    stop_one "${NAMES[$i]}"
  done
}

status() {
  local name
  for name in "${NAMES[@]}"; do
    if is_running "$name"; then echo "$name: running (pid $(cat "$(pid_file "$name")"))"; else echo "$name: stopped"; fi
  done
}

case "${1:-}" in
  start) start ;;
  stop) stop ;;
  status) status ;;
  *) echo "usage: $0 start|stop|status" >&2; exit 2 ;;
esac
