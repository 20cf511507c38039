# Two entry points on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install demo test clean infinigen-env

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# The CPU build of torch is pinned here, not in pyproject, so library users keep their own.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e ".[test,photos]"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/coralmeter demo --out demo_out

test: $(STAMP)
	$(PY) -m pytest -q -x tests

clean:
	rm -rf demo_out .pytest_cache

# Infinigen (Blender's bpy) pins numpy < 2, trimesh < 3.23 and scikit-image < 0.20, which clash with
# coralmeter's own: it lives in a venv of its own, which `generate --generator infinigen` runs as a
# worker. Not part of `make test` or CI (scikit-image builds from source here, ~20 minutes).
INFINIGEN_VENV := .venv-infinigen
infinigen-env: $(INFINIGEN_VENV)/.installed

$(INFINIGEN_VENV)/.installed:
	test -x $(INFINIGEN_VENV)/bin/python || $(PYTHON) -m venv $(INFINIGEN_VENV)
	$(INFINIGEN_VENV)/bin/python -m pip install -q --upgrade pip
	INFINIGEN_MINIMAL_INSTALL=True $(INFINIGEN_VENV)/bin/python -m pip install -q bpy==4.2.0 infinigen==1.15.5
	touch $@
