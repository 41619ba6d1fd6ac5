"""How many sweep rows replay alone bit for bit, on each backend (docs/benchmarks/2026-12-17-backends.md).

    python sweeps/replay_check.py --out runs/replay_check.json            # 1,000 rows
    python sweeps/replay_check.py --maps 16 --rows 50                     # a smoke test

Runs a hybrid sweep over four parameters (w, k_att, k_rep, rho0; 4 values each, 256
combinations) on ``--maps`` random 20 x 20 maps on the default backend, then reruns
``--rows`` rows drawn at random (seeded) alone with :func:`jaxplan.sweep.replay_rows`,
once on the native backend and once on the JAX engine, and reports the fraction of rows
whose every stored metric each rerun reproduces to the last bit.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time

import numpy as np

from jaxplan import backend as backends
from jaxplan.sweep import SweepSpec, replay_rows, run_sweep

GRID = {"w": [0.5, 0.6, 0.8, 1.0], "k_att": [10.0, 20.0, 30.0, 40.0], "k_rep": [5.0, 10.0, 20.0, 40.0]}
GRID["rho0"] = [1.0, 1.5, 2.0, 3.0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--maps", type=int, default=64)
    ap.add_argument("--rows", type=int, default=1000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    spec = SweepSpec("hybrid", args.maps, 20, 0.15, args.seed, GRID)
    res: dict = {"maps": args.maps, "combos": 256, "sweep_backend": backends.describe("auto")}
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_sweep(spec, tmp, progress=False, load=False)
        res["sweep_s"] = round(time.perf_counter() - t0, 1)
        rows = np.random.default_rng(args.seed).choice(args.maps * 256, size=args.rows, replace=False)
        for b in ("native", "jax"):
            t0 = time.perf_counter()
            ok = replay_rows(tmp, rows, backend=b)
            res[b] = {
                "rows": int(len(ok)),
                "reproduced": int(ok.sum()),
                "s": round(time.perf_counter() - t0, 1),
            }
            print(f"{b}: {ok.sum()} of {len(ok)} rows reproduced bit for bit ({res[b]['s']} s)", flush=True)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as fh:
            json.dump(res, fh, indent=1)
    return 0 if all(res[b]["reproduced"] == res[b]["rows"] for b in ("native", "jax")) else 1


if __name__ == "__main__":
    raise SystemExit(main())
