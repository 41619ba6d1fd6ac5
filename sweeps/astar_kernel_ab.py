"""Versions of the native A* kernel against each other on one thread, alternating (docs/benchmarks).

    python sweeps/astar_kernel_ab.py main=b16ae21 ring=<commit>:-DJAXPLAN_BUCKET_SHIFT=13 \\
        [--rounds 7] [--passes 3] [--sets corner20,corner64,random512] [--rule none] [--cachegrind] [--out PATH]

Each version is ``NAME=COMMIT[:FLAGS]``: ``jaxplan/native/astar.cc`` of that commit (``-`` for
the working tree) built into ``sweeps/astar_kernel_timing.cc`` as the wheel builds it (g++
``-O2 -ffp-contract=off``, FLAGS added) under ``build/kernel_ab``. Each round runs every version
once on each query set (best of ``--passes`` passes), so drift hits all of them; the table gives
the median ns per expansion over the rounds, its ratio to the first version and the checksum of
every lane's cost bits, counts and path (equal checksums: the versions searched alike);
``--rule mean`` or ``entered`` searches the timing program's cost map instead of the binary map.
``--cachegrind`` adds instructions and simulated branch mispredictions per expansion (valgrind,
one pass over a subset: 1024 / 128 / 40 evenly spaced queries of the three sets). The query sets
are those of ``python sweeps/astar_expansion_bench.py --dump runs/astar`` (written first when
missing). The machine's load is printed before and after: the numbers are only as quiet as it.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import statistics
import subprocess
import sys

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SUBSET = {"corner20": 1024, "corner64": 128, "random512": 40}


def include_flags() -> list[str]:
    import jax.ffi

    return [f"-I{jax.ffi.include_dir()}", "-Ibuild/editable/generated", "-Ijaxplan/native"]


def build(name: str, spec: str, out_dir: str) -> str:
    """The timing program of one version (``COMMIT[:FLAGS]``); returns its path."""
    commit, _, flags = spec.partition(":")
    src = os.path.join(out_dir, f"astar_{name}.cc")
    if commit == "-":
        text = open(os.path.join(ROOT, "jaxplan/native/astar.cc")).read()
    else:
        text = subprocess.run(
            ["git", "show", f"{commit}:jaxplan/native/astar.cc"],
            cwd=ROOT,
            check=True,
            capture_output=True,
            text=True,
        ).stdout
    with open(src, "w") as f:
        f.write(text)
    exe = os.path.join(out_dir, f"timing_{name}")
    rel = os.path.relpath(src, os.path.join(ROOT, "sweeps"))
    cmd = ["g++", "-std=c++17", "-O2", "-ffp-contract=off", *include_flags(), *flags.split()]
    cmd += [f'-DASTAR_SRC="{rel}"', "sweeps/astar_kernel_timing.cc", "-o", exe]
    subprocess.run(cmd, cwd=ROOT, check=True, stderr=subprocess.DEVNULL)
    return exe


def subset(path: str, k: int, out: str) -> None:
    """k evenly spaced queries of a query set, in the same format."""
    raw = open(path, "rb").read()
    m, h, w, q = (int(x) for x in np.frombuffer(raw[:32], np.int64))
    occ = np.frombuffer(raw[32 : 32 + m * h * w], np.uint8).reshape(m, h, w)
    off = 32 + m * h * w
    s = np.frombuffer(raw[off : off + 8 * q], np.int32).reshape(q, 2)
    g = np.frombuffer(raw[off + 8 * q : off + 16 * q], np.int32).reshape(q, 2)
    idx = np.linspace(0, q - 1, k).astype(np.int64)
    maps = occ if m == 1 else occ[idx]
    with open(out, "wb") as f:
        f.write(np.array([maps.shape[0], h, w, k], np.int64).tobytes())
        f.write(maps.tobytes())
        f.write(s[idx].tobytes())
        f.write(g[idx].tobytes())


def run(exe: str, path: str, passes: int, rule: str) -> tuple[float, str]:
    out = subprocess.run([exe, path, str(passes), rule], check=True, capture_output=True, text=True).stdout
    ns = float(re.search(r"([\d.]+) ns/expansion", out).group(1))
    return ns, re.search(r"checksum (\w+)", out).group(1)


def cachegrind(exe: str, path: str, rule: str) -> tuple[float, float]:
    """Instructions and simulated mispredictions per expansion (one pass, less a run of none)."""

    def counts(passes: int):
        cmd = [
            "valgrind",
            "--tool=cachegrind",
            "--cache-sim=no",
            "--branch-sim=yes",
            "--cachegrind-out-file=/dev/null",
        ]
        p = subprocess.run([*cmd, exe, path, str(passes), rule], check=True, capture_output=True, text=True)
        text = p.stdout + p.stderr
        num = lambda key: int(re.search(key + r":\s*([\d,]+)", text).group(1).replace(",", ""))  # noqa: E731
        exp = re.search(r"([\d.]+) expansions/query", text)
        return num(r"I\s+refs"), num("Mispredicts"), float(exp.group(1)) if exp else 0.0

    ir1, mp1, per_query = counts(1)
    ir0, mp0, _ = counts(0)
    q = int(np.frombuffer(open(path, "rb").read(32), np.int64)[3])
    n = per_query * q
    return (ir1 - ir0) / n, (mp1 - mp0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("versions", nargs="+", help="NAME=COMMIT[:FLAGS], the first the baseline")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--passes", type=int, default=3)
    ap.add_argument("--sets", default="corner20,corner64,random512")
    ap.add_argument("--queries", default="runs/astar", help="the folder of the query sets")
    ap.add_argument("--rule", default="none", help="none (binary maps), or a cost map's rule: mean, entered")
    ap.add_argument("--cachegrind", action="store_true")
    ap.add_argument("--out", default=None, help="write the results as JSON")
    args = ap.parse_args()
    os.chdir(ROOT)
    sets = args.sets.split(",")
    if not all(os.path.exists(os.path.join(args.queries, f"{s}.bin")) for s in sets):
        subprocess.run(
            [sys.executable, "sweeps/astar_expansion_bench.py", "--dump", args.queries], check=True
        )
    out_dir = os.path.join("build", "kernel_ab")
    os.makedirs(out_dir, exist_ok=True)
    versions = dict(v.split("=", 1) for v in args.versions)
    exes = {name: build(name, spec, out_dir) for name, spec in versions.items()}
    cpu = next(
        (ln.split(":", 1)[1].strip() for ln in open("/proc/cpuinfo") if ln.startswith("model name")), "?"
    )
    load0 = os.getloadavg()
    print(
        f"# {cpu} x {os.cpu_count()}, load {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}; rule {args.rule}; {versions}"
    )
    ns = {(s, n): [] for s in sets for n in versions}
    check = {}
    for s in sets:
        for _ in range(args.rounds):
            for name, exe in exes.items():
                t, c = run(exe, os.path.join(args.queries, f"{s}.bin"), args.passes, args.rule)
                ns[(s, name)].append(t)
                check[(s, name)] = c
    load1 = os.getloadavg()
    print(f"# load after {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    base = next(iter(versions))
    rows = []
    for s in sets:
        for name in versions:
            med = statistics.median(ns[(s, name)])
            ratio = statistics.median(ns[(s, base)]) / med
            row = dict(
                set=s,
                version=name,
                median_ns=med,
                faster=ratio,
                runs=ns[(s, name)],
                checksum=check[(s, name)],
            )
            if args.cachegrind:
                small = os.path.join(out_dir, f"{s}_subset.bin")
                subset(os.path.join(args.queries, f"{s}.bin"), SUBSET[s], small)
                row["instructions"], row["mispredictions"] = cachegrind(exes[name], small, args.rule)
            rows.append(row)
            extra = (
                f"  {row['instructions']:.1f} instr {row['mispredictions']:.2f} mispred"
                if args.cachegrind
                else ""
            )
            runs = " ".join(f"{x:.1f}" for x in row["runs"])
            print(
                f"{s:10} {name:10} {med:6.1f} ns/expansion  {ratio:5.3f}x  [{runs}]  {row['checksum']}{extra}"
            )
    if args.out:
        with open(args.out, "w") as f:
            json.dump(
                dict(
                    cpu=cpu, load_before=load0, load_after=load1, rule=args.rule, versions=versions, rows=rows
                ),
                f,
                indent=1,
            )


if __name__ == "__main__":
    main()
