# Every target creates or reuses .venv; a fresh clone needs only `make demo` or `make test`.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.hmjax-installed
PYTEST_ARGS ?=

.PHONY: setup demo test test-fast bench bench-quick bench-features bench-protocol bench-stream bench-serve serve \
	lint clean notebooks notebooks-small notebooks-strip

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -c constraints.txt -e '.[dev,bench]'
	touch $(STAMP)

setup: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/hmjax demo

# The service and its page at http://127.0.0.1:8765/ (Ctrl-C stops it); SERVE_ARGS: options.
serve: $(STAMP)
	$(VENV)/bin/hmjax serve $(SERVE_ARGS)

# make lint first: the layer contracts in pyproject.toml (lint-imports) and ruff.
test: lint
	$(PY) -m pytest -n 2 $(PYTEST_ARGS)
	JAX_ENABLE_X64=1 $(PY) -m pytest -n 2 -q -m core

test-fast: $(STAMP)
	$(PY) -m pytest -n 2 -m "not slow" $(PYTEST_ARGS)

bench: $(STAMP)
	$(PY) benchmarks/em_speed.py

bench-quick: $(STAMP)
	$(PY) benchmarks/em_speed.py --quick

bench-features: $(STAMP)
	$(PY) benchmarks/feature_speed.py

bench-protocol: $(STAMP)
	$(PY) benchmarks/protocol_speed.py

bench-stream: $(STAMP)
	$(PY) benchmarks/stream_speed.py

bench-serve: $(STAMP)
	$(PY) benchmarks/serve_load.py

# Notebooks are committed without outputs; executed copies go to outputs/notebooks/.
notebooks: $(STAMP)
	$(PY) tools/notebooks.py run

notebooks-small: $(STAMP)
	$(PY) tools/notebooks.py run --small

notebooks-strip: $(STAMP)
	$(PY) tools/notebooks.py strip

lint: $(STAMP)
	$(VENV)/bin/lint-imports
	$(VENV)/bin/ruff check hmjax experiments tests benchmarks tools
	$(VENV)/bin/ruff format --check hmjax experiments tests benchmarks tools

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
