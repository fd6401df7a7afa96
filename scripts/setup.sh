#!/usr/bin/env bash
# Creates .venv with the three packages editable. Safe to run again.
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON=${PYTHON:-python3.11}
command -v "$PYTHON" >/dev/null || PYTHON=python3

need_apt=()
# chromium: the web app's browser tests; nodejs/npm: rebuilding and checking its bundle.
for pkg in libusb-1.0-0 libgomp1 redis-server chromium; do
  dpkg -s "$pkg" >/dev/null 2>&1 || need_apt+=("$pkg")
done
command -v npm >/dev/null || need_apt+=(nodejs npm)
if [ ${#need_apt[@]} -gt 0 ]; then
  echo "setup: installing apt packages: ${need_apt[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${need_apt[@]}"
fi

[ -x .venv/bin/python ] || "$PYTHON" -m venv .venv
PIP=".venv/bin/python -m pip"
$PIP install -q --upgrade pip "setuptools>=64" wheel
# torch first and pinned: anything else pulls a multi-GB CUDA build.
$PIP install -q "torch==2.13.0"
# No build isolation: an isolated build could resolve its own torch.
$PIP install -q --no-build-isolation \
  -e shared \
  -e "services/reconstructor[geometry,service,models,test]" \
  -e "services/inpainter[models]"
.venv/bin/python -m pip install -q "pytest-xdist>=3.5"
if .venv/bin/python -c "import g4splat.render.cpu_backend" 2>/dev/null; then
  echo "setup: building the native CPU rasterizer"
  .venv/bin/python -m g4splat.render.cpu_backend --build
fi
# The web app's build tools (esbuild, three, Spark), pinned by its package-lock.json.
WEB=services/reconstructor/web
if [ ! -f "$WEB/node_modules/.package-lock.json" ] || [ "$WEB/package-lock.json" -nt "$WEB/node_modules/.package-lock.json" ]; then
  echo "setup: installing the web app's npm packages"
  (cd "$WEB" && npm ci --no-audit --no-fund --loglevel=error)
fi
echo "setup: done (.venv)"
