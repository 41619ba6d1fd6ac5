"""The fuzz suite's night run: the native kernels against their JAX twins on many drawn cases.

    python sweeps/fuzz_night.py --calls 20000 --seed 0 --out runs/fuzz-night
    python sweeps/fuzz_night.py --calls 200 --seed 1 --out /tmp/fuzz --kernels astar closing   # a smoke run

Draws cases as the long run of ``tests/test_fuzz.py`` does (``tests/fuzz``: every generator of
``jaxplan.maps``, walls with doors, diagonal walls with clutter, maps up to 4096 x 4096, the
extremes of every input), in the ``night`` layer: 32 to 96 lanes a case and, per kernel, a palette
of 12 static option sets drawn from ``--seed`` (so most cases reuse a compiled program). Each
case runs in a child process on both backends (for the rollouts: the JAX engine, the native
scalar form and the 8-lane form); a kernel call is one lane of one case, run on every backend.

Incremental and resumable: every case appends one JSON line to ``OUT/results.jsonl``; a crash,
a hang or a difference saves the case under ``OUT/crashes`` with its replay command and appends
it to ``OUT/findings.md``. Run again with the same ``--out`` to go on from the next round (a
round is one hypothesis run of ``--per-round`` examples seeded by ``(seed, round)``) until
``--calls`` are done. Prints the counts per kernel and every failure; exit status 1 if there
was one.
"""

from __future__ import annotations

import argparse
import collections
import importlib.util
import json
import os
import platform
import sys
import time
import warnings

#: the fuzz suite's package (tests/ is not a package and not on the path)
FUZZ = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tests", "fuzz")


def import_fuzz():
    """Import ``tests/fuzz`` as ``fuzz`` from its folder (no ``sys.path`` entry): its modules
    then import one another as ``fuzz.*``, and its child process finds its own helpers."""
    if "fuzz" not in sys.modules:
        spec = importlib.util.spec_from_file_location(
            "fuzz", os.path.join(FUZZ, "__init__.py"), submodule_search_locations=[FUZZ]
        )
        module = importlib.util.module_from_spec(spec)
        sys.modules["fuzz"] = module
        spec.loader.exec_module(module)
    return sys.modules["fuzz"]


def machine() -> str:
    cpu = platform.processor() or ""
    try:
        with open("/proc/cpuinfo") as fh:
            cpu = next(ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def load(path: str) -> list[dict]:
    if not os.path.exists(path):
        return []
    with open(path) as fh:
        return [json.loads(ln) for ln in fh if ln.strip()]


def summary(rows: list[dict]) -> dict:
    per = collections.defaultdict(
        lambda: dict(cases=0, calls=0, failures=0, seconds=0.0, status=collections.Counter())
    )
    for r in rows:
        k = per[r["kernel"]]
        k["cases"] += 1
        k["calls"] += r["lanes"]
        k["failures"] += int(bool(r.get("failure")))
        k["seconds"] += r.get("seconds", 0.0)
        k["status"].update(r.get("status", {}))
    return {
        name: dict(v, status=dict(v["status"]), seconds=round(v["seconds"], 1))
        for name, v in sorted(per.items())
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument(
        "--calls", type=int, default=20000, help="kernel calls (lanes run on every backend) in all"
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", required=True, help="folder: results.jsonl, findings.md, crashes/")
    ap.add_argument("--kernels", nargs="+", default=None, help="default: every kernel")
    ap.add_argument("--per-round", type=int, default=20, help="examples per hypothesis round")
    ap.add_argument(
        "--timeout", type=float, default=900.0, help="seconds a case may run before it counts as a hang"
    )
    ap.add_argument("--layer", default="night", choices=("night", "slow"))
    args = ap.parse_args(argv)

    warnings.simplefilter("ignore")
    import jax

    import_fuzz()
    from fuzz import draw, kernels, pool
    from hypothesis import HealthCheck, Phase, given, seed, settings
    from hypothesis.configuration import set_hypothesis_home_dir

    set_hypothesis_home_dir(os.path.join(pool.ROOT, "build", "hypothesis"))
    kinds = tuple(args.kernels or kernels.KERNELS)
    unknown = set(kinds) - set(kernels.KERNELS)
    if unknown:
        ap.error(f"unknown kernels {sorted(unknown)}; the kernels are {kernels.KERNELS}")
    draw.PALETTE_SEED[0] = args.seed
    os.makedirs(args.out, exist_ok=True)
    results = os.path.join(args.out, "results.jsonl")
    findings = os.path.join(args.out, "findings.md")
    crash_dir = os.path.join(args.out, "crashes")
    rows = load(results)
    done = sum(r["lanes"] for r in rows)
    first_round = max((r["round"] for r in rows), default=-1) + 1
    print(f"fuzz night: seed {args.seed}, {done} of {args.calls} calls done, from round {first_round}; "
          f"kernels {', '.join(kinds)}; jax {jax.__version__}; {machine()}", flush=True)  # fmt: skip
    child = pool.Child(crash_dir=crash_dir, timeout=args.timeout, minimise=True)
    t_run = time.perf_counter()
    state = dict(done=done, round=first_round)

    @settings(max_examples=args.per_round, database=None, deadline=None, derandomize=False,
              suppress_health_check=list(HealthCheck), phases=(Phase.generate,))  # fmt: skip
    @given(case=draw.any_case(args.layer, kinds))
    def one(case):
        if state["done"] >= args.calls:
            return
        rep = pool.save_failure(case, child.run(case), crash_dir)
        rep.pop("previous", None)
        text = pool.failure_text(rep)
        row = dict(round=state["round"], kernel=case.kernel, lanes=rep["lanes"] or 0, config=case.config,
                   status=rep.get("status", {}), flags=rep.get("flags", {}), seconds=rep.get("seconds", 0.0),
                   failure=text, path=rep.get("path"), replay=rep.get("replay"), note=case.note[:300])  # fmt: skip
        with open(results, "a") as fh:
            fh.write(json.dumps(row, default=str) + "\n")
        state["done"] += row["lanes"]
        if text:
            print(f"FAILURE round {state['round']}: {text}", flush=True)
            with open(findings, "a") as fh:
                fh.write(
                    f"## round {state['round']}, {case.kernel}\n\n```\n{text}\n```\n\nnote: {case.note[:500]}\n\n"
                )

    try:
        while state["done"] < args.calls:
            seed(args.seed * 1_000_003 + state["round"])(one)()
            rows = load(results)
            per = summary(rows)
            line = "; ".join(f"{k} {v['calls']} ({v['failures']} failed)" for k, v in per.items())
            print(
                f"round {state['round']}: {state['done']} calls, {time.perf_counter() - t_run:.0f} s: {line}",
                flush=True,
            )
            state["round"] += 1
    finally:
        child.close()
    rows = load(results)
    per = summary(rows)
    failures = [r for r in rows if r.get("failure")]
    print(json.dumps(dict(seed=args.seed, calls=sum(v["calls"] for v in per.values()), kernels=per,
                          failures=len(failures), jax=jax.__version__, machine=machine()), indent=1))  # fmt: skip
    for r in failures:
        print(f"- round {r['round']} {r['kernel']}: {r['failure'].splitlines()[0]}\n  replay: {r['replay']}")
    return 1 if failures else 0


if __name__ == "__main__":
    raise SystemExit(main())
