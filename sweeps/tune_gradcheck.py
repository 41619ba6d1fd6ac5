"""The surrogate's gradient against central differences of the smoothed real objective
(:func:`jaxplan.tune.gradient_check`) on a few families and gain sets.

    python sweeps/tune_gradcheck.py --out runs/gradcheck --families clutter35-64,passages-64 \\
        --gains table3,general --maps 32
    python sweeps/tune_gradcheck.py --quick --out /tmp/g      # a small mode

A family is a name of :data:`jaxplan.tune.FAMILIES`, or a generator with ``@DENSITY`` (32 x 32);
a gain set a preset name, a ``params.json`` or ``NAME:k=v/k=v...`` (Table 3 with those
gains set, e.g. ``corner:k_att=80/k_rep=2.5/rho0=0.5/k_att_tra=12``). The problems are the family's first
validation maps. Writes ``summary.md`` and ``results.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import time

import jax

from jaxplan import presets, tune
from jaxplan.tune import OBJECTIVES, gradient_check, max_steps_arg


def settings_of(family: str, quick: bool, max_steps: int | None = None) -> tune.TuneSettings:
    kw = dict(surrogate=tune.SurrogateConfig(horizon=40), max_steps=300) if quick else {}
    if max_steps is not None:
        kw["max_steps"] = max_steps
    if family in tune.FAMILIES:
        return tune.family_settings(family, **({"size": 12} if quick else {}), **kw)
    gen, _, dens = family.partition("@")
    return tune.TuneSettings(
        generator=gen, size=12 if quick else 32, density=float(dens) if dens else 0.2, **kw
    )


def gains_of(spec: str):
    """A gain set: a preset, a params.json, or ``NAME:k=v/k=v`` over Table 3."""
    if ":" not in spec:
        return presets.load(spec).apf
    _, kv = spec.split(":", 1)
    over = {k: float(v) for k, v in (x.split("=") for x in kv.split("/"))}
    return presets.load("table3", **over).apf


def rows(res: dict) -> list[str]:
    out = []
    for o in OBJECTIVES:
        r = res[o]
        fd = ", ".join(f"{x:+.3g}" for x in r["fd"])
        agree = sum(r["sign_agree"])
        out.append(
            f"| {res['family']} | {res['gains']} | {o} | {r['value']:.3f} | {fd} | "
            f"{r['cosine']:+.2f} | {agree}/{len(r['fd'])} | {r['descent_surrogate']:.3f} | {r['descent_fd']:.3f} |"
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", required=True)
    ap.add_argument("--families", default="clutter35-64,passages-64")
    ap.add_argument("--gains", default="table3,general")
    ap.add_argument(
        "--max-steps",
        type=max_steps_arg,
        default=None,
        help="rollout cap: N, or auto (derived from the maps; the FAMILIES' default; others: 1500)",
    )
    ap.add_argument("--maps", type=int, default=32, help="validation maps drawn per family")
    ap.add_argument("--n-smooth", type=int, default=16)
    ap.add_argument("--h", type=float, default=0.2)
    ap.add_argument("--sigma", type=float, default=0.2)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args(argv)
    if args.quick:
        args.maps, args.n_smooth = 4, 2
    os.makedirs(args.out, exist_ok=True)
    results = []
    for fam in [f.strip() for f in args.families.split(",")]:
        s = settings_of(fam, args.quick, args.max_steps)
        pb = tune.make_problems(s, "val", args.maps)
        s = tune.resolve_max_steps(s, pb)  # the FAMILIES derive their rollout cap from the maps
        for g in [g.strip() for g in args.gains.split(",")]:
            t0 = time.perf_counter()
            r = gradient_check(
                jax.random.key(0),
                pb,
                s,
                gains_of(g),
                h=args.h,
                sigma=args.sigma,
                n_smooth=args.n_smooth,
            )
            r |= {"family": fam, "gains": g.split(":")[0], "wall_s": time.perf_counter() - t0}
            results.append(r)
            print(*rows(r), sep="\n", flush=True)
    names = results[0]["names"]
    lines = [
        "# The surrogate's gradient against the smoothed real objective",
        "",
        f"jax {jax.__version__} on {jax.default_backend()}; h {args.h}, sigma {args.sigma}, "
        f"{args.n_smooth} smoothing draws, the first {args.maps} validation maps drawn (solvable kept). "
        f"Finite differences per gain ({', '.join(names)}), in unconstrained units.",
        "",
        "| family | gains | objective | J_sigma | central differences | cosine with the surrogate's | "
        "signs agree | J after a step along -surrogate | J after a step along -fd |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        lines += rows(r)
    lines += ["", "Surrogate gradients:", ""]
    for r in results:
        g = ", ".join(f"{x:+.3g}" for x in r["surrogate"]["grad"])
        lines.append(
            f"* {r['family']}, {r['gains']} ({r['n']} maps, {r['rollouts']} rollouts, {r['wall_s']:.0f} s): {g}"
        )
    with open(os.path.join(args.out, "summary.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")
    with open(os.path.join(args.out, "results.json"), "w") as fh:
        json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
