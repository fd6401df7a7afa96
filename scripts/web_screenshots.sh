#!/usr/bin/env bash
# Retakes the web app's screenshots in docs/web/ (the README shows them) by running its browser
# test, which starts the service, uploads a scene through the page and photographs each page.
set -euo pipefail
cd "$(dirname "$0")/.."
G4SPLAT_WEB_SCREENSHOTS=${G4SPLAT_WEB_SCREENSHOTS:-$PWD/docs/web} \
  .venv/bin/python -m pytest -q tests/integration/test_web_app.py "$@"
