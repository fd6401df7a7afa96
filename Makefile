VENV ?= .venv
PY := $(VENV)/bin/python
G4 := $(VENV)/bin/g4splat
DEMO_OUT ?= out/demo
# The native rasterizer builds inside this checkout's venv, so a build killed elsewhere (torch
# leaves its lock file behind) can never stall this one.
export G4SPLAT_EXTENSIONS_DIR ?= $(CURDIR)/$(VENV)/torch_extensions

.PHONY: setup demo test test-compose soak serve serve-stop bench

$(VENV)/.setup-done: scripts/setup.sh shared/pyproject.toml services/reconstructor/pyproject.toml services/inpainter/pyproject.toml
	bash scripts/setup.sh
	touch $@

setup: $(VENV)/.setup-done

demo: setup
	bash scripts/demo.sh $(DEMO_OUT)

test: setup
	$(PY) -m pytest tests

# The compose tests alone (make test runs them too): docker-compose.yml on a real Docker engine,
# installed and started when missing (README, "Running the service").
test-compose: setup
	$(PY) -m pytest tests/compose

# The full soak under faults; its JSON report goes to out/soak.json.
soak: setup
	$(PY) tests/compose/soak.py --jobs 20 --workers 2 --kill-every 15 --out out/soak.json

serve: setup
	bash scripts/serve.sh start

serve-stop:
	bash scripts/serve.sh stop

bench: setup
	$(G4) bench scenes
