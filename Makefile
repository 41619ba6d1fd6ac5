# jaxplan: two-command quickstart. `make demo` and `make test` both create .venv on a bare machine.
#
# The project's own set-up installs the exact versions of requirements/dev.txt (a lock file with
# hashes, made by `make lock` from pyproject.toml's ranges), then jaxplan itself in editable mode:
# the build backend (scikit-build-core, CMakeLists.txt) compiles the native kernels into
# build/editable. Users install the package with pip instead (README, "Install").
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements/dev.txt
LOWEST_LOCK := requirements/lowest.txt
LOWEST_VENV := .venv-lowest
NATIVE_SOURCES := CMakeLists.txt jaxplan/native/layout.py $(wildcard jaxplan/native/*.cc jaxplan/native/*.h)
# the editable install: no build isolation (the build tools are in the lock), one build folder
EDITABLE := --no-deps --no-build-isolation -Cbuild-dir=build/editable -e .

.PHONY: install demo test test-all test-lowest test-wheel docs docs-serve lint format bench figures lock clean

$(STAMP): pyproject.toml $(LOCK) $(NATIVE_SOURCES)
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/pip install --quiet $(EDITABLE)
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/jaxplan demo --out figures

# the default suite (each test file on one worker: its module fixtures and compiled programs
# are made once), the documentation site (built strictly, its tutorials executed), then the
# package as users get it (a wheel in fresh venvs: tests/package)
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadfile
	$(MAKE) docs
	$(BIN)/python tests/package/check_wheel.py

# the site into build/site, strictly (a warning is an error: a broken link or reference, an
# undocumented parameter); the notebooks run in their small mode (docs/_ext/hooks.py)
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

docs-serve: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs serve

test-wheel: $(STAMP)
	$(BIN)/python tests/package/check_wheel.py

# every test, also the slow ones; the wheel also beside the newest jax on a newer Python (if one is
# installed); and the default suite once more at the lowest supported versions
test-all: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadfile -m "slow or not slow"
	$(BIN)/python tests/package/check_wheel.py --latest auto
	$(MAKE) test-lowest

# the default suite in a venv holding the lower bounds of pyproject.toml (requirements/lowest.txt)
test-lowest: $(LOWEST_VENV)/.installed
	$(LOWEST_VENV)/bin/python -m pytest -q -n 2 --dist loadfile -p no:cacheprovider

$(LOWEST_VENV)/.installed: pyproject.toml $(LOWEST_LOCK) $(NATIVE_SOURCES)
	test -x $(LOWEST_VENV)/bin/python || $(PY) -m venv $(LOWEST_VENV)
	$(LOWEST_VENV)/bin/pip install --quiet --require-hashes --no-deps -r $(LOWEST_LOCK)
	$(LOWEST_VENV)/bin/pip install --quiet --no-deps --no-build-isolation -Cbuild-dir=build/lowest -e .
	touch $@

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

# the peers of the benchmarks: requirements/bench.txt is requirements/dev.txt plus the bench extra
bench: $(STAMP)
	$(BIN)/pip install --quiet --require-hashes --no-deps -r requirements/bench.txt
	$(BIN)/python sweeps/bench.py

figures: $(STAMP)
	$(BIN)/python figures/make_figures.py

# regenerate the lock files from pyproject.toml's ranges (needs the registry; uv in a tool venv)
lock:
	test -x build/uv/bin/uv || ($(PY) -m venv build/uv && build/uv/bin/pip install --quiet uv)
	build/uv/bin/uv pip compile pyproject.toml requirements/build.in -c requirements/constraints.txt --extra test --extra lint --extra docs \
		--python-version 3.11 --generate-hashes --quiet -o $(LOCK)
	build/uv/bin/uv pip compile pyproject.toml requirements/build.in -c requirements/constraints.txt --extra test \
		--resolution lowest-direct --python-version 3.11 --generate-hashes --quiet -o $(LOWEST_LOCK)
	build/uv/bin/uv pip compile pyproject.toml requirements/build.in -c requirements/constraints.txt --extra test --extra lint --extra docs --extra bench \
		--python-version 3.11 --generate-hashes --quiet -o requirements/bench.txt

clean:
	rm -rf $(VENV) $(LOWEST_VENV) build dist .pytest_cache .ruff_cache .cache jaxplan/native/*.so
