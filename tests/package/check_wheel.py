"""The package as users get it: build the sdist and the wheel once, install the wheel into fresh
venvs outside the checkout that already hold a user's jax, jaxlib and numpy, and use it from
another folder.

``python tests/package/check_wheel.py`` (``make test`` runs it after the suite):

1. ``python -m build`` makes the sdist, then the wheel from the sdist (a source install from the
   registry goes the same way); the wheel must hold only the library (``jaxplan/`` and its
   ``dist-info``), the compiled kernels, ``py.typed`` and the shipped sample, under a
   ``py3-none-<platform>`` tag.
2. For the lowest supported versions (``requirements/lowest.txt``) and the newest
   (``requirements/dev.txt``): a fresh venv with that jax, jaxlib and numpy; ``pip install`` of
   the wheel must change none of the packages already there. Then, from an empty folder:
   both kernels resolve to native with no warning (``-W error``), the fusion on the paper
   scenario returns OK through the native A* and the native rollouts, ``jaxplan plan`` plans
   on the shipped sample map, ``jaxplan demo`` says in one line that it needs a checkout, and
   no file of the installed package changed.
   With ``--latest PYTHON`` (``make test-all``: ``--latest auto``), the same in a venv of a
   newer Python holding the newest jax, jaxlib and numpy of the registry.
3. A pure-JAX wheel (``JAXPLAN_PURE_JAX=1``) is ``py3-none-any``, holds no library, and runs
   the same smoke test on the JAX engine with no warning.

Exit status 0 when every check holds, else 1 with one line per failed check. ``--keep DIR``
leaves the wheels and venvs there (default: a temporary folder, removed).
"""

from __future__ import annotations

import argparse
import hashlib
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: the packages a user's venv holds before jaxplan arrives, read from the lock files
USER_PACKAGES = ("jax", "jaxlib", "numpy")

SMOKE = r"""
import json, sys, warnings
warnings.simplefilter("error")  # any warning fails the smoke test
import jax, jaxplan
from jaxplan import native
from jaxplan.maps import paper_scenario
from jaxplan.backend import resolve

expect = sys.argv[1]
out = {"jaxplan": jaxplan.__file__, "version": jaxplan.__version__, "jax": jax.__version__}
out["backends"] = [resolve("auto", kernel=k) for k in ("A*", "APF")]
out["pure"] = native.pure_install()
sc = paper_scenario()
fn = jax.jit(lambda o, s, g: jaxplan.hybrid_plan(o, s, g, jaxplan.hybrid.default_params()))
text = fn.lower(sc.occ, sc.start, sc.goal).as_text()
out["targets"] = [t for t in (native.target("astar"), native.target("apf")) if t in text]
res = fn(sc.occ, sc.start, sc.goal)
out["status"] = jaxplan.status_name(res.status)
try:
    import jaxplan_experiments  # noqa: F401
    out["experiments"] = True
except ModuleNotFoundError:
    out["experiments"] = False
print("SMOKE " + json.dumps(out))
"""


def run(cmd, *, cwd=None, env=None, check=True, timeout=900) -> subprocess.CompletedProcess:
    proc = subprocess.run(
        [str(c) for c in cmd], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout
    )
    if check and proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
        raise RuntimeError(f"{' '.join(map(str, cmd))} failed (exit {proc.returncode}):\n{tail}")
    return proc


def pins(lock: Path) -> dict[str, str]:
    found = dict(re.findall(r"^([A-Za-z0-9_.\-]+)==([^\s;\\]+)", lock.read_text(), re.M))
    return {name: found[name] for name in USER_PACKAGES}


def freeze(python: Path) -> dict[str, str]:
    lines = run([python, "-m", "pip", "freeze", "--all"]).stdout.splitlines()
    return dict(ln.split("==", 1) for ln in lines if "==" in ln)


def tree_digest(folder: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(folder.rglob("*")):
        if p.is_file() and p.suffix != ".pyc":
            h.update(str(p.relative_to(folder)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def build(out: Path, pure: bool) -> Path:
    env = {k: v for k, v in os.environ.items() if k != "JAXPLAN_PURE_JAX"}
    if pure:
        env["JAXPLAN_PURE_JAX"] = "1"
    dist = out / ("dist-pure" if pure else "dist")
    shutil.rmtree(dist, ignore_errors=True)
    run([sys.executable, "-m", "build", "--outdir", dist, ROOT], env=env)
    wheels = list(dist.glob("jaxplan-*.whl"))
    assert len(wheels) == 1, wheels
    return wheels[0]


def wheel_problems(wheel: Path, pure: bool) -> list[str]:
    names = zipfile.ZipFile(wheel).namelist()
    bad = []
    tops = {n.split("/")[0] for n in names}
    extra = sorted(t for t in tops if t != "jaxplan" and not t.endswith(".dist-info"))
    if extra:
        bad.append(f"{wheel.name}: holds more than the library: {extra}")
    libs = [n for n in names if re.match(r"jaxplan/native/.*\.(so|dylib|dll)$", n)]
    if pure != (not libs):
        bad.append(f"{wheel.name}: compiled kernels {libs or 'missing'}")
    tag = wheel.name.rsplit("-", 3)[-3:]
    if pure != (tag[-1] == "any.whl") or tag[0] != "py3" or tag[1] != "none":
        bad.append(f"{wheel.name}: tag {'-'.join(tag)}")
    for need in (
        "jaxplan/py.typed",
        "jaxplan/maps/samples/arena.map",
        "jaxplan/maps/samples/README.md",
        "jaxplan/presets/table3.json",
        "jaxplan/presets/general.json",
    ):
        if need not in names:
            bad.append(f"{wheel.name}: {need} missing")
    if any(n.endswith((".cc", ".h")) for n in names):
        bad.append(f"{wheel.name}: holds the kernel sources")
    return bad


def make_venv(folder: Path, versions: dict[str, str], base: str = sys.executable) -> Path:
    """A fresh venv of ``base`` holding ``versions`` (``"latest"``: the newest the registry has)."""
    shutil.rmtree(folder, ignore_errors=True)
    run([base, "-m", "venv", folder])
    python = folder / "bin" / "python"
    reqs = [k if v == "latest" else f"{k}=={v}" for k, v in versions.items()]
    run([python, "-m", "pip", "install", "--quiet", *reqs])
    return python


def newest_python() -> str | None:
    """An interpreter newer than this one (python3.13, python3.12 on the PATH or under pyenv),
    for the newest jax releases, which need it; None if there is none."""
    here = sys.version_info[:2]
    for minor in (14, 13, 12):
        if (3, minor) <= here:
            break
        found = sorted(Path.home().glob(f".pyenv/versions/3.{minor}.*/bin/python"))
        for exe in [shutil.which(f"python3.{minor}"), *map(str, found)]:
            ok = exe and subprocess.run([exe, "-c", "import venv"], capture_output=True).returncode == 0
            if ok:  # (a pyenv shim of a version that is not selected fails here)
                return exe
    return None


def smoke(python: Path, where: Path, label: str, pure: bool) -> list[str]:
    bad = []
    bindir = python.parent
    env = {**os.environ, "PATH": f"{bindir}{os.pathsep}{os.environ.get('PATH', '')}"}
    for var in ("PYTHONPATH", "JAXPLAN_NATIVE_LIB", "VIRTUAL_ENV"):
        env.pop(var, None)
    where.mkdir(parents=True, exist_ok=True)
    proc = run(
        [python, "-W", "error", "-c", SMOKE, "jax" if pure else "native"], cwd=where, env=env, check=False
    )
    line = next((ln for ln in proc.stdout.splitlines() if ln.startswith("SMOKE ")), None)
    if proc.returncode != 0 or line is None:
        tail = " | ".join((proc.stdout + proc.stderr).strip().splitlines()[-4:])
        return [f"{label}: smoke test failed: {tail}"]
    import json

    got = json.loads(line[len("SMOKE ") :])
    want_backend = "jax" if pure else "native"
    if got["backends"] != [want_backend, want_backend]:
        bad.append(f"{label}: kernels resolved to {got['backends']}, expected {want_backend}")
    if got["pure"] != pure:
        bad.append(f"{label}: pure_install() is {got['pure']}")
    if got["targets"] != ([] if pure else ["jaxplan_astar", "jaxplan_apf"]):
        bad.append(f"{label}: the fusion's program calls {got['targets']}")
    if got["status"] != "OK":
        bad.append(f"{label}: hybrid_plan on the paper scenario: {got['status']}")
    if got["experiments"]:
        bad.append(f"{label}: jaxplan_experiments is importable from the install")
    if not got["jaxplan"].startswith(str(python.parents[1])):
        bad.append(f"{label}: imported {got['jaxplan']}, not the installed package")
    jaxplan_cli = bindir / "jaxplan"
    plan = run(
        [
            jaxplan_cli,
            "plan",
            "sample:arena",
            "--start",
            "7",
            "1",
            "--goal",
            "46",
            "47",
            "--heuristic",
            "octile",
        ],
        cwd=where,
        env=env,
        check=False,
    )
    if plan.returncode != 0 or "status=OK" not in plan.stdout or "cost=62.154" not in plan.stdout:
        bad.append(
            f"{label}: jaxplan plan sample:arena: exit {plan.returncode} {plan.stdout.strip()} {plan.stderr.strip()[-200:]}"
        )
    demo = run([jaxplan_cli, "demo"], cwd=where, env=env, check=False)
    if demo.returncode != 2 or len(demo.stderr.strip().splitlines()) != 1 or "checkout" not in demo.stderr:
        bad.append(
            f"{label}: jaxplan demo outside a checkout: exit {demo.returncode}, {demo.stderr.strip()[-200:]!r}"
        )
    return bad


def check(out: Path, latest: str | None = None) -> list[str]:
    t0 = time.perf_counter()
    print(f"check_wheel: building the sdist and the wheel of {ROOT} ...", flush=True)
    wheel = build(out, pure=False)
    pure_wheel = build(out, pure=True)
    bad = wheel_problems(wheel, False) + wheel_problems(pure_wheel, True)
    print(f"check_wheel: {wheel.name}, {pure_wheel.name} ({time.perf_counter() - t0:.0f} s)", flush=True)
    sets = {
        "lowest": pins(ROOT / "requirements" / "lowest.txt"),
        "newest": pins(ROOT / "requirements" / "dev.txt"),
    }
    bases = dict.fromkeys(sets, sys.executable)
    if latest:  # the newest jax / jaxlib / numpy the registry has, on a newer Python
        sets["latest"] = dict.fromkeys(USER_PACKAGES, "latest")
        bases["latest"] = latest
    for label, versions in sets.items():
        t1 = time.perf_counter()
        python = make_venv(out / f"venv-{label}", versions, bases[label])
        before = freeze(python)
        if "latest" in versions.values():
            versions = {k: before.get(k, "?") for k in versions}
            versions["python"] = run(
                [python, "-c", "import platform; print(platform.python_version())"]
            ).stdout.strip()
        run([python, "-m", "pip", "install", "--quiet", wheel])
        after = freeze(python)
        changed = {k: (v, after.get(k)) for k, v in before.items() if after.get(k) != v}
        if changed:
            bad.append(f"{label}: pip changed the user's packages: {changed}")
        site = Path(
            run(
                [python, "-c", "import jaxplan, os; print(os.path.dirname(jaxplan.__file__))"], cwd=out
            ).stdout.strip()
        )
        digest = tree_digest(site)
        bad += smoke(
            python,
            out / "elsewhere",
            f"{label} ({', '.join(f'{k} {v}' for k, v in versions.items())})",
            False,
        )
        if tree_digest(site) != digest:
            bad.append(f"{label}: files were written into the installed package at run time")
        print(f"check_wheel: {label} {versions}: done ({time.perf_counter() - t1:.0f} s)", flush=True)
    # the pure-JAX wheel, in the newest venv in place of the native one
    python = out / "venv-newest" / "bin" / "python"
    run([python, "-m", "pip", "install", "--quiet", "--force-reinstall", "--no-deps", pure_wheel])
    bad += smoke(python, out / "elsewhere", "pure-JAX wheel", True)
    run(
        [python, "-m", "pip", "install", "--quiet", "--force-reinstall", "--no-deps", wheel]
    )  # left for --keep
    print(f"check_wheel: {len(bad)} problem(s), {time.perf_counter() - t0:.0f} s in all", flush=True)
    return bad


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--keep", metavar="DIR", help="build and install under DIR and leave it there")
    p.add_argument(
        "--latest",
        metavar="PYTHON",
        help="also a venv of PYTHON with the newest jax, jaxlib and numpy of the registry "
        "('auto': python3.12 or newer from the PATH or pyenv; make test-all)",
    )
    args = p.parse_args(argv)
    latest = newest_python() if args.latest == "auto" else args.latest
    if args.latest == "auto" and latest is None:
        print("check_wheel: no Python newer than this one found; --latest skipped", flush=True)
    if args.keep:
        out = Path(args.keep).resolve()
        out.mkdir(parents=True, exist_ok=True)
        bad = check(out, latest)
    else:
        with tempfile.TemporaryDirectory(prefix="jaxplan-wheel-") as tmp:
            bad = check(Path(tmp), latest)
    for line in bad:
        print(f"check_wheel: FAIL {line}", file=sys.stderr)
    if not bad:
        print("check_wheel: the wheel installs beside the user's jax / numpy and runs native with no warning")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
