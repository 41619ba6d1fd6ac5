"""The package as a library: declared ranges and the lock files that pin them, one version,
the files a package has, the build's refusal without a compiler, a deliberate pure-JAX
install, the optional extras' errors, and the repository commands outside a checkout.

The wheel itself, installed into fresh venvs beside a user's jax and numpy, is checked by
``tests/package/check_wheel.py`` (``make test`` runs it after this suite).
"""

from __future__ import annotations

import os
import pathlib
import re
import shutil
import subprocess
import sys
import tomllib
import types
import warnings
from importlib import metadata

import numpy as np
import pytest
from packaging.requirements import Requirement

import jaxplan
from jaxplan import _optional, backend, cli
from jaxplan import native as native_lib
from jaxplan.maps import _files as files
from jaxplan.maps import _movingai as movingai

ROOT = pathlib.Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text())
#: what ``import jaxplan`` and its core need; everything else is an extra
CORE = {"jax", "numpy", "optax", "jaxtyping", "tqdm"}


def locked(path: pathlib.Path) -> dict[str, str]:
    """``{name: version}`` of a ``uv pip compile`` lock file (every pin carries hashes)."""
    text = path.read_text()
    pins = dict(re.findall(r"^([A-Za-z0-9_.\-]+)==([^\s;\\]+)", text, re.M))
    assert pins, path
    assert text.count("--hash=sha256:") >= len(pins), f"{path}: a pin without its hashes"
    return {k.lower().replace("_", "-"): v for k, v in pins.items()}


def declared(extras=("test", "lint", "all", "plot", "io", "analysis")) -> list[Requirement]:
    reqs = [Requirement(r) for r in PYPROJECT["project"]["dependencies"]]
    for extra in extras:
        reqs += [Requirement(r) for r in PYPROJECT["project"]["optional-dependencies"][extra]]
    return [r for r in reqs if r.name != "jaxplan"]


def test_dependencies_are_ranges_and_only_the_core():
    reqs = [Requirement(r) for r in PYPROJECT["project"]["dependencies"]]
    assert {r.name for r in reqs} == CORE
    for items in PYPROJECT["project"]["optional-dependencies"].values():
        reqs += [Requirement(r) for r in items if not r.startswith("jaxplan[")]
    for r in reqs:
        ops = {s.operator for s in r.specifier}
        assert ops and ops <= {">=", "<"}, f"{r}: a range (a lower bound, an upper bound only where tested)"
        assert ">=" in ops, f"{r}: no lower bound"


def test_the_lock_files_pin_the_declared_ranges():
    """requirements/dev.txt satisfies every range; requirements/lowest.txt holds the lower
    bound of every runtime dependency and extra (make test-lowest runs the suite there)."""
    dev = locked(ROOT / "requirements" / "dev.txt")
    lowest = locked(ROOT / "requirements" / "lowest.txt")
    bench = locked(ROOT / "requirements" / "bench.txt")
    for r in declared():
        assert r.specifier.contains(dev[r.name], prereleases=False), (r, dev[r.name])
    for r in declared(("plot", "io", "analysis")):  # what a user's environment runs
        low = min(s.version for s in r.specifier if s.operator == ">=")
        assert lowest[r.name] in (low, low + ".0"), (r, lowest[r.name])
    for name, version in dev.items():  # the peers' lock moves nothing of the project's own set-up
        assert bench.get(name) == version, (name, version, bench.get(name))
    build = [Requirement(r) for r in PYPROJECT["build-system"]["requires"]]
    jaxlib = next(r for r in build if r.name == "jaxlib")
    assert str(jaxlib.specifier) == "==" + lowest["jaxlib"], "the kernels build against the lowest jaxlib"


def test_one_version_and_the_files_a_package_has():
    assert "version" in PYPROJECT["project"]["dynamic"]
    assert PYPROJECT["tool"]["scikit-build"]["metadata"]["version"]["input"] == "jaxplan/__init__.py"
    assert metadata.version("jaxplan") == jaxplan.__version__
    hits = [
        p
        for p in ("pyproject.toml", "CITATION.cff", "README.md")
        if jaxplan.__version__ in (ROOT / p).read_text()
    ]
    assert hits == [], f"the version is written in {hits} too"
    for name in ("LICENSE", "CITATION.cff", "CHANGELOG.md", "jaxplan/py.typed"):
        assert (ROOT / name).is_file(), name
    assert "MIT License" in (ROOT / "LICENSE").read_text() and PYPROJECT["project"]["license"] == "MIT"
    cff = (ROOT / "CITATION.cff").read_text()
    assert "cff-version:" in cff and "Artificial Potential Field Fusion" in cff
    assert PYPROJECT["tool"]["scikit-build"]["wheel"]["packages"] == ["jaxplan"]


def _cmake() -> str:
    exe = shutil.which("cmake", path=os.path.dirname(sys.executable)) or shutil.which("cmake")
    if exe is None:
        pytest.skip("cmake is not installed")
    return exe


def test_the_build_without_a_compiler_says_so_in_one_line(tmp_path):
    env = {**os.environ, "CXX": str(tmp_path / "no-such-compiler")}
    env.pop("CMAKE_GENERATOR", None)
    out = subprocess.run(
        [_cmake(), "-S", str(ROOT), "-B", str(tmp_path / "b")], capture_output=True, text=True, env=env
    )
    assert out.returncode != 0
    lines = (out.stdout + out.stderr).splitlines()
    said = [ln for ln in lines if "jaxplan: no C++ compiler found for the native kernels" in ln]
    assert len(said) == 1 and "JAXPLAN_PURE_JAX=1" in said[0], lines[-12:]
    assert not list((tmp_path / "b").glob("*.so"))


def test_a_pure_install_runs_jax_without_a_warning(monkeypatch, tmp_path):
    """An install built with JAXPLAN_PURE_JAX=1 (a purelib wheel without the library) chooses
    the JAX engine quietly under auto, and names itself under native; a library that went
    missing from a platform install still warns."""
    monkeypatch.setenv(native_lib.LIB_ENV, str(tmp_path / "missing.so"))
    monkeypatch.setattr(backend, "_said", set())
    native_lib._load.cache_clear()
    here = pathlib.Path(native_lib.__file__).resolve()

    def fake_distribution(purelib: bool):
        wheel = f"Wheel-Version: 1.0\nRoot-Is-Purelib: {'true' if purelib else 'false'}\n"
        return types.SimpleNamespace(read_text=lambda name: wheel, locate_file=lambda rel: here)

    try:
        for purelib in (True, False):
            native_lib.pure_install.cache_clear()
            monkeypatch.setattr(metadata, "distribution", lambda name, p=purelib: fake_distribution(p))
            native_lib._load.cache_clear()
            assert native_lib.pure_install() is purelib
            ok, why = native_lib.availability()
            assert not ok and (("JAXPLAN_PURE_JAX=1" in why) is purelib), why
            if purelib:
                with warnings.catch_warnings():
                    warnings.simplefilter("error")
                    assert backend.resolve("auto", kernel="APF") == "jax"
                with pytest.raises(native_lib.NativeUnavailableError, match="pure-JAX install"):
                    backend.resolve("native")
            else:
                with pytest.warns(RuntimeWarning, match="reinstall"):
                    assert backend.resolve("auto") == "jax"
    finally:
        native_lib.pure_install.cache_clear()
        native_lib._load.cache_clear()


def test_a_missing_extra_names_the_pip_command(monkeypatch, tmp_path, capsys):
    png = tmp_path / "m.png"
    png.write_bytes(b"")
    monkeypatch.setitem(sys.modules, "PIL", None)  # as if Pillow were not installed
    monkeypatch.delitem(sys.modules, "PIL.Image", raising=False)
    with pytest.raises(_optional.MissingExtraError, match=r"pip install 'jaxplan\[io\]'"):
        files.load_map(png)
    rc = cli.main(["plan", str(png), "--start", "0", "0", "--goal", "1", "1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "jaxplan[io]" in err, err
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # --out is refused before any planning
    rc = cli.main(
        ["plan", "sample:arena", "--start", "7", "1", "--goal", "46", "47", "--out", str(tmp_path / "f.png")]
    )
    out, err = capsys.readouterr()
    assert rc == 2 and out == "" and "jaxplan[plot]" in err and len(err.strip().splitlines()) == 1, (out, err)
    with pytest.raises(ModuleNotFoundError):  # not an extra: the import error itself
        _optional.require("no_such_module_of_jaxplan", "tests")


def test_the_shipped_sample_plans():
    occ = files.load_map("sample:arena")
    assert occ.shape == (49, 49) and occ.dtype == np.bool_
    assert movingai.sample_path("arena.map.scen").endswith("arena.map.scen")
    with pytest.raises(ValueError, match="arena.map"):
        movingai.sample_path("sample:nothing")
    with pytest.raises(ValueError, match="no shipped sample"):
        movingai.sample_path("../README.md")


def test_repository_commands_outside_a_checkout(monkeypatch, capsys):
    """A wheel holds no experiments: demo / bench / figures say so in one line, exit 2, name
    what to run from a checkout (make, or python -m with the same options) and never add a
    folder to sys.path."""
    real_import = cli.importlib.import_module

    def no_experiments(name, *a):
        if name.startswith("jaxplan_experiments"):
            raise ModuleNotFoundError(f"No module named {name!r}", name="jaxplan_experiments")
        return real_import(name, *a)

    monkeypatch.setattr(cli.importlib, "import_module", no_experiments)
    monkeypatch.setattr(cli, "__file__", "/nonexistent/site-packages/jaxplan/cli.py")
    before = list(sys.path)
    for command in cli.REPOSITORY_COMMANDS:
        assert cli.main([command, "--help"]) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "checkout of the jaxplan repository" in err, err
        assert cli.main([command, "--quick", "--out", "my figures"]) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert f"make {command}" in line, line
        assert line.endswith(f"python -m jaxplan_experiments.{command} --quick --out 'my figures'"), line
    assert sys.path == before
