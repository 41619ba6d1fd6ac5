"""The paper's claims at scale: each of its single-map numbers tested on thousands of maps.

    python sweeps/claims.py --out runs/claims                # 10,000 maps per claim
    python sweeps/claims.py --quick --out /tmp/claims        # 128 maps per claim, for tests

Writes one figure per claim (PNG + PDF, 95 % confidence intervals) and ``findings.md`` (a
table per claim, the paper's own single-map number beside ours) into ``--out``:

1. ``claims_preprocessing``: concave closing on / off (Table 1): the reduction of expanded
   nodes and of batch search time, on maps with concave traps and on uniform clutter; the
   path cost is checked equal on every map.
2. ``claims_weights``: expanded nodes, cost over the optimum and key nodes after pruning,
   per ``w`` (Table 2).
3. ``claims_repulsion``: improved (eq. 21) against classic (eq. 17) repulsion, success rate
   of APF alone when the goal is next to an obstacle, per ``k_rep``.
4. ``claims_planners``: the hybrid, APF alone and plain A* + classic APF (the raw A* cells as
   trajectory points, no preprocessing or smoothing), without and with two moving
   obstacles: success, collisions, stalls, length, turning angle, clearance.
5. ``claims_symmetry``: forward and backward A* costs equal (and how often the reversed
   backward path is the same cells), and the discrete Frechet distance between the forward
   hybrid trajectory and the reversed backward one.

Maps: 20 x 20, the ``mixture`` generator (3 concave traps plus 5 % clutter, start and goal in
one free component at least 8 apart) unless a claim says otherwise; seeds fixed per claim.
"""

from __future__ import annotations

import argparse
import functools
import os
import time

import jax
import jax.numpy as jnp
import numpy as np

import jaxplan
from jaxplan import apf, grid, hybrid, maps, metrics, plot
from jaxplan import path as jpath
from jaxplan.backend import BACKENDS
from jaxplan.backend import resolve as resolve_backend
from jaxplan.status import Status
from jaxplan_experiments import timing

SIZE = (20, 20)
CHUNK = 2048
MIX = dict(base="traps", density=0.05, n=3)
W_ASTAR = np.float32(0.5)  # the A* weight of claims 1 and 5
OPTIONS = {"backend": "auto"}  # set by main (--backend) before anything compiles


def _problems(seed: int, n: int, generator: str = "mixture", params=None, n_moving: int = 0):
    """``n`` structured problems, batched (``Problem`` with a leading axis)."""
    params = MIX if params is None and generator == "mixture" else (params or {})
    keys = jax.random.split(jax.random.key(seed), n)
    make = jax.jit(
        jax.vmap(lambda k: maps.problem(k, SIZE, generator, params, min_sep=8.0, n_moving=n_moving))
    )
    return jax.tree.map(np.asarray, make(keys))


def _chunked(fn, *arrays):
    """``fn`` over leading-axis chunks of ``CHUNK`` (memory bounded), results concatenated."""
    n = arrays[0].shape[0]
    parts = [jax.tree.map(np.asarray, fn(*(a[i : i + CHUNK] for a in arrays))) for i in range(0, n, CHUNK)]
    return jax.tree.map(lambda *x: np.concatenate(x), *parts)


def _rate(ok) -> tuple[float, float, float]:
    ok = np.asarray(ok, bool)
    lo, hi = metrics.wilson_interval(int(ok.sum()), ok.size)
    return float(ok.mean()) if ok.size else float("nan"), lo, hi


def _histogram(ax, x, color, xlabel, bins=40, band=False):
    """A histogram over maps with its mean (black line; ``band``: its 95 % interval shaded);
    returns ``(mean, low, high)``."""
    ax.hist(x, bins=bins, color=color)
    m, lo, hi = metrics.mean_interval(x)
    ax.axvline(m, color="k", lw=1)
    if band:
        ax.axvspan(lo, hi, color="k", alpha=0.2)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("maps")
    return m, lo, hi


def _fmt(m, lo, hi, d=3):
    return f"{m:.{d}f} [{lo:.{d}f}, {hi:.{d}f}]"


@functools.cache
def _astar(closing: bool, w_batched: bool = False):
    def one(o, s, g, w):
        o2 = grid.close_concave(o, s, g) if closing else o
        r = jaxplan.astar(o2, s, g, w=w, backend=OPTIONS["backend"])
        pr = jpath.prune_path(o2, r.path, r.path_len)
        return r.status, r.cost, r.expanded, r.path, r.path_len, pr.n_nodes

    inner = jax.vmap(one, (None, None, None, 0)) if w_batched else one
    return jax.jit(jax.vmap(inner, (0, 0, 0, None)))


# --------------------------------------------------------------------------------------
# 1. preprocessing
# --------------------------------------------------------------------------------------


def claim_preprocessing(n: int, lines: list, out: str) -> list[str]:
    fams = {
        "traps": ("traps", {"n": 4, "min_size": 5, "max_size": 9}),
        "clutter": ("clutter", {"density": 0.2}),
    }
    rows, stats = [], {}
    for name, (gen, params) in fams.items():
        pb = _problems(1, n, gen, params)
        raw = _chunked(lambda o, s, g: _astar(False)(o, s, g, W_ASTAR), pb.occ, pb.start, pb.goal)
        cls = _chunked(lambda o, s, g: _astar(True)(o, s, g, W_ASTAR), pb.occ, pb.start, pb.goal)
        found = (raw[0] == Status.OK) & (cls[0] == Status.OK)
        same_cost = bool(np.all(np.abs(raw[1][found] - cls[1][found]) <= 1e-4 * np.maximum(raw[1][found], 1)))
        same_status = bool(np.all(raw[0] == cls[0]))
        red = 1.0 - cls[2][found] / np.maximum(raw[2][found], 1)
        # search time, closed vs raw map (compiled, interleaved, medians): one query at a time
        # over the first maps (the paper's setting), and one vmapped batch (which ends with its
        # slowest lane, so it follows the worst map rather than the mean)
        occ, s, g = (jnp.asarray(x[: min(n, CHUNK)]) for x in (pb.occ, pb.start, pb.goal))
        closed = jax.jit(jax.vmap(grid.close_concave))(occ, s, g)
        one = jax.jit(lambda o, a, b: jaxplan.astar(o, a, b, w=W_ASTAR, backend=OPTIONS["backend"]).expanded)
        batch = jax.jit(
            jax.vmap(lambda o, a, b: jaxplan.astar(o, a, b, w=W_ASTAR, backend=OPTIONS["backend"]).expanded)
        )
        n_one = min(n, 256)
        for m in (occ, closed):
            jax.block_until_ready(batch(m, s, g))
            jax.block_until_ready(one(m[0], s[0], g[0]))
        # 5 rounds, each: raw and closed back to back per query (drift cancels), then the batches
        calls, names = {}, {}
        for i in range(n_one):
            for kind, m in (("raw", occ), ("closed", closed)):
                calls[f"{i} {kind}"] = lambda m=m, i=i, f=one, s=s, g=g: jax.block_until_ready(
                    f(m[i], s[i], g[i])
                )
                names[f"{i} {kind}"] = f"{name}: one query, {kind} map"
        for kind, m in (("raw", occ), ("closed", closed)):
            calls[f"batch {kind}"] = lambda m=m, f=batch, s=s, g=g: jax.block_until_ready(f(m, s, g))
            names[f"batch {kind}"] = f"{name}: batch of {len(s)}, {kind} map"
        t = timing.interleave(calls, repeats=5, warmups=0, names=names)
        # (2, n_one): each query's median time
        med = np.array([[t[f"{i} {kind}"].median for i in range(n_one)] for kind in ("raw", "closed")])
        batch_t = np.array([t["batch raw"].values, t["batch closed"].values]).T
        t_one = metrics.mean_interval(1.0 - med[1] / med[0])  # per-map reduction, mean [CI]
        t_red = 1.0 - np.median(batch_t[:, 1]) / np.median(batch_t[:, 0])
        t_med = float(np.median(1.0 - med[1] / med[0]))
        stats[name] = (red, t_red)
        rows.append(
            f"| {name} | {int(found.sum())} / {n} | {_fmt(*metrics.mean_interval(red))} | "
            f"{np.median(red):.3f} | {_fmt(*t_one)} (median {t_med:.3f}) | {t_red:.3f} | "
            f"{same_cost and same_status} |"
        )
    fig, axes = plot.new_figure(2, size=3.4)
    fig.set_layout_engine("constrained")
    for ax, (name, (red, _)) in zip(axes, stats.items()):
        m, lo, hi = _histogram(ax, red * 100, "#1d4ed8", "expanded nodes saved (%)", bins=30, band=True)
        ax.set_title(f"concave closing, {name}: mean {m:.1f} % [{lo:.1f}, {hi:.1f}]", fontsize=8)
    lines += [
        "## 1. Concave closing on / off (paper Table 1: 95 -> 84 expanded, 11.6 %; time -18.6 %)",
        "",
        f"{n} maps per family, 20 x 20, w = 0.5. Reduction = 1 - closed / raw expanded nodes, "
        "mean with 95 % interval. Time reduction = 1 - closed / raw search time of the compiled "
        f"search: per map, one query at a time over the first {min(n, 256)} maps (the paper's setting; "
        "raw and closed back to back, each map's median of 5; mean over maps with 95 % interval; a "
        "20 x 20 query is short, so call overhead weighs), and for one vmapped batch of the first "
        f"{min(n, CHUNK)} maps, median of 5 (a batch ends with its slowest lane: it follows the worst map, not the mean). "
        "The closing itself is not timed (it is part of preprocessing in both the paper and here). "
        "The machine may be shared: these times are indicative only.",
        "",
        "| family | solved | expanded reduction, mean [95 % CI] | median | time reduction per query, mean [95 % CI] | time reduction, batch | cost and status unchanged |",
        "|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]
    return plot.save(fig, out, "claims_preprocessing")


# --------------------------------------------------------------------------------------
# 2. weights
# --------------------------------------------------------------------------------------

PAPER_TABLE2 = {0.0: (80, 22), 0.5: (84, 22), 0.75: (207, 19), 1.0: (351, 19)}


def claim_weights(n: int, lines: list, out: str) -> list[str]:
    pb = _problems(2, n)
    ws = jnp.array([0.0, 0.25, 0.5, 0.75, 1.0], jnp.float32)
    st, cost, exp, _, _, key_nodes = _chunked(
        lambda o, s, g: _astar(True, True)(o, s, g, ws), pb.occ, pb.start, pb.goal
    )
    found = np.all(st == Status.OK, axis=1)
    opt = cost[found, 4]  # w = 1: Dijkstra (the heuristic has no weight), optimal
    rows, series = [], {"expanded": [], "ratio": [], "key": []}
    for j, w in enumerate(np.asarray(ws)):
        e = metrics.mean_interval(exp[found, j])
        r = cost[found, j] / opt
        k = metrics.mean_interval(key_nodes[found, j])
        series["expanded"].append(e)
        series["ratio"].append(metrics.mean_interval(r))
        series["key"].append(k)
        paper = PAPER_TABLE2.get(float(w), ("-", "-"))
        rows.append(
            f"| {w:g} | {_fmt(*e, d=1)} | {r.mean():.4f} (max {r.max():.3f}) | {_fmt(*k, d=2)} | {paper[0]} | {paper[1]} |"
        )
    fig, axes = plot.new_figure(3, size=3.2)
    fig.set_layout_engine("constrained")
    for ax, (name, label) in zip(
        axes,
        [
            ("expanded", "expanded nodes"),
            ("ratio", "cost / optimum (w = 1)"),
            ("key", "key nodes after pruning"),
        ],
    ):
        m = np.array([v[0] for v in series[name]])
        lo = np.array([v[1] for v in series[name]])
        hi = np.array([v[2] for v in series[name]])
        ax.errorbar(np.asarray(ws), m, yerr=[m - lo, hi - m], marker="o", capsize=3)
        ax.set_xlabel("w")
        ax.set_title(f"{label} (mean, 95 % CI)", fontsize=9)
    lines += [
        "## 2. The weight w (paper Table 2, its map: nodes 80 / 84 / 207 / 351 for w = 0 / 0.5 / 0.75 / 1)",
        "",
        f"{int(found.sum())} of {n} maps solved at every w (mixture maps, concave closing on). "
        "Cost ratio to the optimum, the w = 1 (Dijkstra) cost; w = 0.5 is A* with an admissible heuristic, so its ratio must be 1; key nodes: the path after redundant-node removal.",
        "",
        "| w | expanded, mean [95 % CI] | cost / optimum | key nodes [95 % CI] | paper: nodes | paper: trajectory nodes |",
        "|---|---|---|---|---|---|",
        *rows,
        "",
    ]
    return plot.save(fig, out, "claims_weights")


# --------------------------------------------------------------------------------------
# 3. repulsion
# --------------------------------------------------------------------------------------


def _goal_next_to_obstacle(seed: int, n: int):
    """Clutter maps whose goal has an obstacle among its 4 neighbours, start >= 6 cells away."""
    key = jax.random.key(seed)
    h, w = SIZE

    def one(k):
        k1, k2, k3 = jax.random.split(k, 3)
        occ = jax.random.uniform(k1, SIZE) < 0.12
        free = ~occ
        nb = grid.shift(occ, 1, 0) | grid.shift(occ, -1, 0) | grid.shift(occ, 0, 1) | grid.shift(occ, 0, -1)
        cand = (free & nb).reshape(-1)
        g = jnp.argmax(jnp.where(cand, jax.random.uniform(k2, (h * w,)), -1.0))
        rows, cols = jnp.divmod(jnp.arange(h * w), w)
        far = free.reshape(-1) & (jnp.hypot(rows - g // w, cols - g % w) >= 6)
        s = jnp.argmax(jnp.where(far, jax.random.uniform(k3, (h * w,)), -1.0))
        return occ, jnp.stack([s // w, s % w]), jnp.stack([g // w, g % w]), jnp.any(cand) & jnp.any(far)

    return jax.tree.map(np.asarray, jax.jit(jax.vmap(one))(jax.random.split(key, n)))


def claim_repulsion(n: int, lines: list, out: str) -> list[str]:
    occ, s, g, ok = _goal_next_to_obstacle(3, n)
    occ, s, g = occ[ok], s[ok], g[ok]
    k_reps = [2.5, 5.0, 10.0, 20.0]
    res = {}
    for improved in (False, True):
        cfg = apf.APFConfig(max_steps=1500, improved=improved, record="none")
        for k in k_reps:
            p = apf.default_params(k_rep=k)
            run = jax.jit(jax.vmap(lambda o, a, b, cfg=cfg, p=p: apf.rollout(o, a, b, p, config=cfg)))
            ro = _chunked(run, occ, s.astype(np.float32), g.astype(np.float32))
            res[(improved, k)] = ro
    fig, (ax,) = plot.new_figure(1, size=3.8)
    rows = []
    for improved, name in ((False, "classic (eq. 17)"), (True, "improved (eq. 21)")):
        rates = [_rate(res[(improved, k)].status == Status.OK) for k in k_reps]
        m = np.array([r[0] for r in rates])
        ax.errorbar(
            k_reps,
            m,
            yerr=[m - [r[1] for r in rates], [r[2] for r in rates] - m],
            marker="o",
            capsize=3,
            label=name,
        )
        for k, r in zip(k_reps, rates):
            st = res[(improved, k)].status
            rows.append(
                f"| {name} | {k:g} | {_fmt(*r)} | {(st == Status.STALLED).mean():.3f} | {(st == Status.COLLISION).mean():.3f} |"
            )
    ax.set_xscale("log")
    ax.set_xticks(k_reps, [f"{k:g}" for k in k_reps])
    ax.minorticks_off()
    ax.set_xlabel("k_rep")
    ax.set_ylabel("goal reached (fraction, 95 % CI)")
    ax.legend(fontsize=7)
    lines += [
        "## 3. Improved vs classic repulsion, goal next to an obstacle (paper: the classic field cannot reach such a goal)",
        "",
        f"APF alone on {len(occ)} clutter maps (12 %) whose goal touches an obstacle (4-neighbour), "
        "Table 3 gains except k_rep, 1500 steps.",
        "",
        "| repulsion | k_rep | goal reached [95 % CI] | stalled | collided |",
        "|---|---|---|---|---|",
        *rows,
        "",
    ]
    return plot.save(fig, out, "claims_repulsion")


# --------------------------------------------------------------------------------------
# 4. planners
# --------------------------------------------------------------------------------------


def _plain_follow(cfg: apf.APFConfig):
    """Plain A* + APF: the raw A* cells (no preprocessing, no smoothing) as trajectory points."""

    def one(o, s, g, me, ms):
        r = jaxplan.astar(o, s, g, w=jnp.float32(0.5), backend=OPTIONS["backend"])
        n = jnp.maximum(r.path_len, 1)
        pts = jpath.fill_tail(r.path.astype(jnp.float32), n)
        ok = r.status == Status.OK
        ro = apf.rollout_one(
            o,
            pts,
            jnp.where(ok, s, g).astype(jnp.float32),
            g.astype(jnp.float32),
            apf.default_params(),
            me,
            ms,
            jnp.where(ok, n, 1),
            config=cfg,
            use_traj=True,
        )
        return jnp.where(ok, ro.status, r.status), ro

    return jax.jit(jax.vmap(one))


def claim_planners(n: int, lines: list, out: str) -> list[str]:
    pb = _problems(4, n, n_moving=2)
    park = np.full_like(pb.moving_ends, -1000.0)
    acfg = apf.APFConfig(max_steps=2000, record="none")
    classic = acfg._replace(improved=False)
    hcfg = hybrid.HybridConfig(apf=acfg)
    p = hybrid.default_params()
    planners = {
        "hybrid": jax.jit(
            jax.vmap(
                lambda o, s, g, me, ms: (lambda r: (r.status, r.rollout))(
                    hybrid.hybrid_plan(o, s, g, p, me, ms, config=hcfg)
                )
            )
        ),
        "APF alone": jax.jit(
            jax.vmap(
                lambda o, s, g, me, ms: (lambda r: (r.status, r))(
                    hybrid.apf_plan(o, s, g, p, me, ms, config=hcfg)
                )
            )
        ),
        "plain A* + classic APF": _plain_follow(classic),
    }
    rows, bars = [], {}
    for moving in (False, True):
        me = pb.moving_ends if moving else park
        for name, fn in planners.items():
            st, ro = _chunked(fn, pb.occ, pb.start, pb.goal, me, pb.moving_speed)
            okr = _rate(st == Status.OK)
            bars[(name, moving)] = okr
            good = st == Status.OK
            length = metrics.mean_interval(ro.length[good])
            turn = metrics.mean_interval(ro.turn_angle[good])
            clr = metrics.mean_interval(ro.min_clear_static[good])
            clr_m = metrics.mean_interval(ro.min_clear_moving[good]) if moving else (float("nan"),) * 3
            rows.append(
                f"| {name} | {'2 moving' if moving else 'static'} | {_fmt(*okr)} | {(st == Status.COLLISION).mean():.3f} | "
                f"{(st == Status.STALLED).mean():.3f} | {length[0]:.2f} | {turn[0]:.2f} | {clr[0]:.3f} | {clr_m[0]:.3f} |"
            )
    fig, (ax,) = plot.new_figure(1, size=4.2)
    names = list(planners)
    for i, moving in enumerate((False, True)):
        m = np.array([bars[(nm, moving)][0] for nm in names])
        lo = np.array([bars[(nm, moving)][1] for nm in names])
        hi = np.array([bars[(nm, moving)][2] for nm in names])
        x = np.arange(len(names)) + (i - 0.5) * 0.36
        ax.bar(
            x, m, 0.36, yerr=[m - lo, hi - m], capsize=3, label="2 moving obstacles" if moving else "static"
        )
    ax.set_xticks(np.arange(len(names)), names, fontsize=7)
    ax.set_ylabel("goal reached (fraction, 95 % CI)")
    ax.legend(fontsize=7)
    lines += [
        "## 4. Hybrid vs APF alone vs plain A* + classic APF (paper Figs. 14-16 and Table 4: the hybrid reaches the goal, the others fail)",
        "",
        f"{n} mixture maps (3 concave traps + 5 % clutter), Table 3 gains, 2000 steps; means over the runs that reached the goal.",
        "",
        "| planner | obstacles | goal reached [95 % CI] | collided | stalled | length | turning angle (rad) | min static clearance | min moving clearance |",
        "|---|---|---|---|---|---|---|---|---|",
        *rows,
        "",
    ]
    return plot.save(fig, out, "claims_planners")


# --------------------------------------------------------------------------------------
# 5. symmetry
# --------------------------------------------------------------------------------------


def claim_symmetry(n: int, lines: list, out: str) -> list[str]:
    pb = _problems(5, n)
    fw = _chunked(lambda o, s, g: _astar(True)(o, s, g, W_ASTAR), pb.occ, pb.start, pb.goal)
    bw = _chunked(lambda o, s, g: _astar(True)(o, s, g, W_ASTAR), pb.occ, pb.goal, pb.start)
    found = (fw[0] == Status.OK) & (bw[0] == Status.OK)
    same_cost = np.abs(fw[1] - bw[1]) <= 1e-5 * np.maximum(fw[1], 1)
    same_cells = np.asarray(jax.vmap(metrics.path_symmetric)(fw[3], fw[4], bw[3], bw[4]))
    k = 10  # trajectories recorded every 10 steps for the Frechet distance
    cfg = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=2000, record="every_k", record_every=k))
    p = hybrid.default_params()
    run = jax.jit(
        jax.vmap(
            lambda o, s, g: (lambda r: (r.status, r.rollout.traj, r.rollout.n_points))(
                hybrid.hybrid_plan(o, s, g, p, config=cfg)
            )
        )
    )
    sf, tf, nf = _chunked(run, pb.occ, pb.start, pb.goal)
    sb, tb, nbk = _chunked(run, pb.occ, pb.goal, pb.start)
    both = (sf == Status.OK) & (sb == Status.OK)
    fr = _chunked(jax.jit(jax.vmap(metrics.trajectory_symmetry)), tf[both], nf[both], tb[both], nbk[both])
    fig, (ax,) = plot.new_figure(1, size=3.8)
    m, lo, hi = _histogram(
        ax, fr, "#d62828", "discrete Frechet distance, forward vs reversed backward (cells)"
    )
    ax.set_title(f"hybrid, both directions reached: mean {m:.2f} [{lo:.2f}, {hi:.2f}]", fontsize=8)
    lines += [
        "## 5. Symmetry (paper: the trajectory is symmetric, the same path both ways)",
        "",
        f"{n} mixture maps. A* (w = 0.5, closing on) from s to g and from g to s; the hybrid both ways "
        f"(trajectories sampled every {k} steps).",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| A* solved both ways | {int(found.sum())} / {n} |",
        f"| equal cost both ways | {_fmt(*_rate(same_cost[found]))} |",
        f"| same cells (reversed backward path = forward path) | {_fmt(*_rate(same_cells[found]))} |",
        f"| hybrid reached the goal both ways | {int(both.sum())} / {n} |",
        f"| Frechet distance, mean [95 % CI] | {_fmt(m, lo, hi)} |",
        f"| Frechet distance, median / 90th percentile | {np.median(fr):.3f} / {np.percentile(fr, 90):.3f} |",
        "",
    ]
    return plot.save(fig, out, "claims_symmetry")


CLAIMS = {
    "preprocessing": claim_preprocessing,
    "weights": claim_weights,
    "repulsion": claim_repulsion,
    "planners": claim_planners,
    "symmetry": claim_symmetry,
}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default="runs/claims")
    ap.add_argument("--maps", type=int, default=10_000, help="maps per claim")
    ap.add_argument("--quick", action="store_true", help="128 maps per claim")
    ap.add_argument("--only", default=",".join(CLAIMS), help="comma list of " + ", ".join(CLAIMS))
    ap.add_argument("--backend", default="auto", choices=BACKENDS, help="A* backend")
    timing.add_options(ap, repeats=None)
    args = ap.parse_args(argv)
    n = 128 if args.quick else args.maps
    OPTIONS["backend"] = args.backend
    os.makedirs(args.out, exist_ok=True)
    lines = [
        f"# The paper's claims at scale ({n} maps per claim, {SIZE[0]} x {SIZE[1]})",
        "",
        f"Generated by `python sweeps/claims.py --out {args.out}"
        f"{' --quick' if args.quick else '' if n == 10_000 else f' --maps {n}'}` "
        f"with jax {jax.__version__} on {jax.default_backend()}; A* backend "
        f"{resolve_backend(args.backend)} (`--backend {args.backend}`).",
        "",
    ]
    names = args.only.split(",")
    unknown = [c for c in names if c not in CLAIMS]
    if unknown:
        ap.error(f"unknown claim(s) {', '.join(unknown)}; choose from {', '.join(CLAIMS)}")
    path = os.path.join(args.out, "findings.md")
    files = []
    t0 = time.perf_counter()
    suite = timing.Suite.from_args(args, "claims").__enter__()  # the search timings of "preprocessing"
    for i, name in enumerate(names):
        t = time.perf_counter()
        files += CLAIMS[name](n, lines, args.out)
        print(f"[{i + 1}/{len(names)}] {name}: {time.perf_counter() - t:.1f} s", flush=True)
        # findings so far, rewritten after every claim: an interrupted run keeps what it finished
        with open(path, "w") as fh:
            fh.write("\n".join([*lines, f"Time so far: {time.perf_counter() - t0:.0f} s."]) + "\n")
    suite.__exit__(None, None, None)
    lines.append(f"Total time: {time.perf_counter() - t0:.0f} s.")
    with open(path, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    for f in files + [path]:
        print(f)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
