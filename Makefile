VENV ?= .venv
PY := $(VENV)/bin/python
G4 := $(VENV)/bin/g4splat
DEMO_OUT ?= out/demo

.PHONY: setup demo test serve serve-stop bench

$(VENV)/.setup-done: scripts/setup.sh shared/pyproject.toml services/reconstructor/pyproject.toml services/inpainter/pyproject.toml
	bash scripts/setup.sh
	touch $@

setup: $(VENV)/.setup-done

demo: setup
	bash scripts/demo.sh $(DEMO_OUT)

test: setup
	$(PY) -m pytest tests

serve: setup
	bash scripts/serve.sh start

serve-stop:
	bash scripts/serve.sh stop

bench: setup
	$(G4) bench scenes
