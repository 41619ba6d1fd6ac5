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

.PHONY: install demo test test-all test-lowest test-sanitize test-wheel docs docs-serve lint format bench figures lock clean

$(STAMP): pyproject.toml $(LOCK) $(NATIVE_SOURCES)
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/pip install --quiet $(EDITABLE)
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m jaxplan demo --out figures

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
# installed); the native tests and the fuzz suite under the sanitizers; and the default suite once
# more at the lowest supported versions
test-all: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n 2 --dist loadfile -m "slow or not slow"
	$(BIN)/python tests/package/check_wheel.py --latest auto
	$(MAKE) test-sanitize
	$(MAKE) test-lowest

# the native kernels built with AddressSanitizer and UndefinedBehaviorSanitizer (CMake option
# JAXPLAN_SANITIZE) into build/sanitize, then the native tests and the fuzz suite against them:
# the library is named by JAXPLAN_NATIVE_LIB and the ASan runtime preloaded (Python is not built
# with it), with libstdc++ (ASan wraps its throw, which jaxlib uses); any report ends the process, so it fails the run. Leak checks are off (the
# interpreter never frees its own memory at exit).
SAN_BUILD := build/sanitize
SAN_LIB := $(SAN_BUILD)/libjaxplan_native.so
SAN_TESTS := tests/test_native.py tests/test_closing_native.py tests/test_trajectory_native.py \
	tests/test_apf_native.py tests/test_apf_simd.py tests/test_costs.py tests/test_cost_paths.py $(wildcard tests/test_fuzz*.py)
SAN_ENV := LD_PRELOAD="$$($(CXX) -print-file-name=libasan.so) $$($(CXX) -print-file-name=libstdc++.so)" JAXPLAN_NATIVE_LIB=$(abspath $(SAN_LIB)) \
	ASAN_OPTIONS=detect_leaks=0:halt_on_error=1:detect_stack_use_after_return=0 \
	UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1

$(SAN_LIB): $(STAMP) $(NATIVE_SOURCES)
	$(BIN)/cmake -S . -B $(SAN_BUILD) -G Ninja -DCMAKE_MAKE_PROGRAM=$(abspath $(BIN)/ninja) \
		-DJAXPLAN_SANITIZE=ON -DPython_EXECUTABLE=$(abspath $(BIN)/python) > $(SAN_BUILD).log
	$(BIN)/cmake --build $(SAN_BUILD) >> $(SAN_BUILD).log

# every native test, slow ones too, and the fuzz suite's fast slice; SAN_FUZZ=long adds its long
# run (test_long_*: over an hour on two cores under the sanitizers)
SAN_FUZZ ?= fast
SAN_SELECT := $(if $(filter long,$(SAN_FUZZ)),,-k "not test_long_")

test-sanitize: $(SAN_LIB)
	$(SAN_ENV) $(BIN)/python -m pytest -q -n 2 --dist loadfile -m "slow or not slow" $(SAN_SELECT) -p no:cacheprovider $(SAN_TESTS)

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
	$(BIN)/python -m jaxplan_experiments.bench

figures: $(STAMP)
	$(BIN)/python -m jaxplan_experiments.figures --out figures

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
