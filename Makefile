# Two entry points for a fresh machine (Python 3.11 and a C compiler):
#   make demo   — install, build the FMUs, run the paper's experiment 1 and write its plots
#   make test   — install, build the FMUs, run the quick test suite
PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
SCENARIO ?= scenarios/experiment1.yaml
PYTEST_ARGS ?=

.PHONY: demo test test-full build install clean

$(BIN)/telecosim: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $@

install: $(BIN)/telecosim

build: install
	$(BIN)/telecosim build

demo: build
	$(BIN)/telecosim run $(SCENARIO)

test: build
	$(BIN)/pytest -q $(PYTEST_ARGS)

test-full: build
	$(BIN)/pytest -q --full $(PYTEST_ARGS)

clean:
	rm -rf build runs
