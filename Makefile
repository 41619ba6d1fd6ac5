# jaxplan: two-command quickstart. `make demo` and `make test` both create .venv on a bare machine.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# the native kernels (jaxplan/native: A*, APF rollouts): optional, without a C++ compiler backend="auto" uses JAX
NATIVE := jaxplan/native/libjaxplan_native.so

.PHONY: install native demo test test-all lint format bench figures clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e ".[test]"
	touch $(STAMP)

$(NATIVE): jaxplan/native/astar.cc jaxplan/native/apf.cc jaxplan/native/pool.h jaxplan/native/status.h jaxplan/native/build.py $(STAMP)
	$(BIN)/python -m jaxplan.native.build --force

native: $(NATIVE)

install: $(STAMP) $(NATIVE)

demo: $(STAMP) $(NATIVE)
	$(BIN)/jaxplan demo --out figures

test: $(STAMP) $(NATIVE)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2

test-all: $(STAMP) $(NATIVE)
	$(BIN)/python -m pytest -q -n 2 -m "slow or not slow"

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP) $(NATIVE)
	$(BIN)/pip install --quiet -e ".[bench]"
	$(BIN)/python sweeps/bench.py

figures: $(STAMP) $(NATIVE)
	$(BIN)/python figures/make_figures.py

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache $(NATIVE)
