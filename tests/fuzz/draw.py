"""The hypothesis strategies of the fuzz suite: one case (one kernel call on a batch of lanes)
per example.

An example draws the kernel's static options (a few values per option, so the compiled
programs are reused across examples), a map shape from the layer's buckets, and per lane a
small recipe (map kind and seed, the kinds of the start and the goal, the parameters from
lists of extremes or from ranges); NumPy turns the recipes into the arrays (tests/fuzz/maps.py
for the maps). Every batch has the layer's lane count (a large map: one lane), so the shapes
of the programs stay few.

What is drawn on purpose: maps from 1 x 1 up (to 4096 x 4096 in the long run), starts and
goals on the border, in corners, adjacent, equal, on obstacles, off the map and at int32's
ends; goals at the path buffer's capacity, one cell over and far over (a straight line
carved to them); zigzag paths whose every cell is a key node; trajectories at their
capacity and over it; degenerate gains (0, tiny, huge, at a bound, past it, NaN); moving
obstacles on the start, on the goal, far off the map, at huge speed; every record mode.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from hypothesis import strategies as st

from fuzz import maps
from fuzz.case import Case
from jaxplan.apf import APFParams

I32 = np.iinfo(np.int32)


PALETTE_SEED = [0]
"""The seed of the layers' palettes of static options (``sweeps/fuzz_night.py --seed`` sets it)."""


class Layer(NamedTuple):
    shapes: tuple  # the map shapes of the batches of `lanes` lanes (per kernel: `kernel_shapes`)
    big: tuple  # shapes drawn with one lane, rarely
    big_odds: float  # chance of a big shape
    lanes: int
    kinds: tuple  # map kinds
    configs: str  # "fast": one static configuration per kernel; "full": drawn
    kernel_shapes: dict = {}  # kernel -> its shapes, where fewer (compiling costs most)
    overflow: bool = True  # draw finite values whose products overflow float32 (1e30, 3.4e38)
    palette: int = 0  # > 0: the static options come from this many per kernel (programs reused)
    kernel_lanes: dict = {}  # kernel -> its lanes per case, where not `lanes`


LAYERS = {
    "fast": Layer(
        ((1, 1), (1, 6), (7, 1), (13, 17)),
        (),
        0.0,
        8,
        maps.NUMPY_KINDS + maps.FIXED_KINDS,
        "fast",
        {"astar": ((1, 6), (13, 17)), "path_stage": ((13, 17),), "apf": ((13, 17),), "hybrid": ((13, 17),)},
        # the fast slice leaves out the finite gains that overflow (fuzz findings 2, 3; the
        # long run draws them, tests/test_fuzz.py holds the findings' cases)
        False,
    ),
    "slow": Layer(
        ((1, 1), (1, 6), (6, 1), (2, 2), (13, 17), (32, 32), (20, 61), (64, 64)),
        ((256, 256), (1024, 1024), (2048, 2048), (4096, 4096)),
        0.04,
        8,
        maps.ALL_KINDS,
        "full",
        {},
        True,
        8,  # a palette of 8 option sets per kernel: the long run compiles each program once
    ),
}
LAYERS["night"] = LAYERS["slow"]._replace(
    lanes=32,
    palette=12,
    big_odds=0.02,
    kernel_lanes={"astar": 96, "closing": 96, "clearance": 96, "path_stage": 64},
)
"""The night's run: the long run's draws, 32-96 lanes a case, 12 static options per kernel (drawn
from the run's seed), so most cases reuse a compiled program."""


def options(draw, layer: Layer, name: str, fn, *args):
    """A kernel's static options: ``fn(pick, *args)``, ``pick(seq)`` choosing one value; drawn
    freely, or one of the layer's palette (the same ``palette`` option sets for a seed)."""
    if layer.palette:
        i = draw(st.integers(0, layer.palette - 1))
        rng = np.random.default_rng([PALETTE_SEED[0], sum(map(ord, name)), i, *map(int, args)])
        return fn(lambda seq: seq[int(rng.integers(len(seq)))], *args)
    return fn(lambda seq: draw(st.sampled_from(seq)), *args)


# ---------------------------------------------------------------------------------------
# values
# ---------------------------------------------------------------------------------------

W_VALUES = (0.0, 0.5, 1.0, 0.25, 0.75, -0.0, 1e-8, 0.99999994, np.nan, -0.1, 1.1, np.inf)
GAIN_EXTREMES = (0.0, 1e-6, 1e6, 1e-30, 1e-45, 1e30, 3.4e38, np.inf, -1.0, np.nan)
"""At the bounds of ``jaxplan.apf.RANGES`` (1e-6, 1e6), past them, and non-finite."""


def f32(x) -> np.float32:
    return np.float32(x)


def floats(lo, hi):
    """float32 values in ``[lo, hi]`` (the bounds rounded to float32)."""
    return st.floats(float(np.float32(lo)), float(np.float32(hi)), width=32)


def choice_or_range(values, lo, hi):
    """A value from the list of extremes, or one from ``[lo, hi]``."""
    return st.one_of(st.sampled_from(values), floats(lo, hi))


# ---------------------------------------------------------------------------------------
# cells
# ---------------------------------------------------------------------------------------

START_KINDS = ("free",) * 6 + ("any", "border", "corner", "obstacle", "outside", "extreme")
GOAL_KINDS = START_KINDS + ("equal", "adjacent", "at_cap", "over_cap", "far_over_cap", "opposite")


def _free_cells(occ):
    r, c = np.nonzero(~occ)
    return np.stack([r, c], 1)


def cell(rng, occ, kind, other=None, cap=None):
    """A ``(row, col)`` int64 cell of ``kind``; ``other``: the start (for the goal's kinds);
    ``cap``: the path capacity (the at / over kinds carve a straight line to the goal)."""
    h, w = occ.shape
    free = _free_cells(occ)
    if kind == "free" and len(free):
        return free[rng.integers(len(free))]
    if kind == "border":
        side = rng.integers(4)
        return np.array(
            [[0, rng.integers(w)], [h - 1, rng.integers(w)], [rng.integers(h), 0], [rng.integers(h), w - 1]][
                side
            ]
        )
    if kind == "corner":
        return np.array([(0, 0), (0, w - 1), (h - 1, 0), (h - 1, w - 1)][rng.integers(4)])
    if kind == "obstacle":
        r, c = np.nonzero(occ)
        if len(r):
            i = rng.integers(len(r))
            return np.array([r[i], c[i]])
    if kind == "outside":
        return np.array([rng.choice([-1, h, -2, h + 3]), rng.integers(-1, w + 1)])[
            rng.permutation(2) if rng.integers(2) else [0, 1]
        ]
    if kind == "extreme":
        return np.array([rng.choice([I32.min, I32.max, -1, 0]), rng.choice([I32.min, I32.max, 0])])
    if other is not None and np.all((other >= 0) & (other < (h, w))):
        if kind == "equal":
            return other.copy()
        if kind == "adjacent":
            d = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)][rng.integers(8)]
            return other + np.array(d)
        if kind == "opposite":
            return np.array([h - 1 - other[0], w - 1 - other[1]])
        if kind in ("at_cap", "over_cap", "far_over_cap") and cap:
            d = {"at_cap": cap - 1, "over_cap": cap, "far_over_cap": 3 * cap}[kind]
            for _ in range(8):  # a king's line of d moves: a path of d + 1 cells if nothing blocks
                dr, dc = rng.choice([-1, 0, 1]), rng.choice([-1, 1])
                rows = (dr * d, dc * d) if rng.integers(2) else (dc * d, dr * d)
                g = other + np.array(rows)
                if 0 <= g[0] < h and 0 <= g[1] < w:
                    n = d + 1
                    rr = np.rint(np.linspace(other[0], g[0], n)).astype(int)
                    cc = np.rint(np.linspace(other[1], g[1], n)).astype(int)
                    occ[rr, cc] = False  # carve it (the map is the lane's own copy)
                    return g
    return np.array([rng.integers(h), rng.integers(w)])


START_VALID = ("free",) * 4 + ("border", "corner")
GOAL_VALID = ("free", "free", "equal", "adjacent", "at_cap", "over_cap", "far_over_cap", "opposite")
"""The kinds that give cells of the map (free unless the map is dense there)."""


@st.composite
def grid_lane(draw, layer: Layer, shape, cap=None, valid=False):
    """One search problem: ``(occ, start, goal, note)``; ``valid``: start and goal of the
    kinds that lie on the map."""
    kind = draw(st.sampled_from(layer.kinds))
    seed = draw(st.integers(0, 2**31 - 1))
    density = draw(st.sampled_from((0.0, 0.05, 0.15, 0.3, 0.5, 0.9)))
    sk = draw(st.sampled_from(START_VALID if valid else START_KINDS))
    gk = draw(st.sampled_from(GOAL_VALID if valid else GOAL_KINDS))
    rng = np.random.default_rng(seed)
    occ = maps.draw_map(kind, shape, seed, density).copy()
    s = cell(rng, occ, sk)
    g = cell(rng, occ, gk, s, cap)
    return occ, np.asarray(s, np.int64), np.asarray(g, np.int64), f"{kind}/{sk}->{gk}"


def _int32_cells(x):
    return np.clip(np.asarray(x, np.int64), I32.min, I32.max).astype(np.int32)


def _shape(draw, layer: Layer, kernel: str):
    # the odds from a NumPy draw: hypothesis favours the ends of a range (0 and 1 alike)
    if layer.big and np.random.default_rng(draw(st.integers(0, 2**32 - 1))).random() < layer.big_odds:
        return draw(st.sampled_from(layer.big)), 1
    shape = draw(st.sampled_from(layer.kernel_shapes.get(kernel, layer.shapes)))
    return shape, layer.kernel_lanes.get(kernel, layer.lanes)


def _stack_lanes(lanes):
    occ = np.stack([x[0] for x in lanes])
    s = _int32_cells(np.stack([x[1] for x in lanes]))
    g = _int32_cells(np.stack([x[2] for x in lanes]))
    return occ, s, g, "; ".join(x[3] for x in lanes)


# ---------------------------------------------------------------------------------------
# A*
# ---------------------------------------------------------------------------------------

HEURISTICS = ("euclidean", "manhattan", "chebyshev", "octile")
ASTAR_FAST = dict(
    heuristic="octile", diagonal="no_corner_cutting", max_path=12, max_expansions=None, shared=False
)
"""The fast slice's search options."""
DIAGONALS = ("no_corner_cutting", "no_squeeze", "allow")


def astar_options(pick, big):
    return dict(
        heuristic=pick(HEURISTICS),
        diagonal=pick(DIAGONALS),
        max_path=pick((None, 1, 12, 40) if not big else (256,)),
        max_expansions=pick((None, None, 1, 7, 200) if not big else (20000,)),
        shared=pick((False, True)),
    )


@st.composite
def astar_case(draw, layer_name="fast"):
    layer = LAYERS[layer_name]
    shape, n = _shape(draw, layer, "astar")
    big = shape[0] * shape[1] > 10**5
    cfg = dict(ASTAR_FAST) if layer.configs == "fast" else options(draw, layer, "astar", astar_options, big)
    from jaxplan.search._common import default_max_path

    cap = cfg["max_path"] or default_max_path(shape)
    lanes = [draw(grid_lane(layer, shape, cap)) for _ in range(n)]
    occ, s, g, note = _stack_lanes(lanes)
    w = np.array([draw(choice_or_range(W_VALUES, 0.0, 1.0)) for _ in range(n)], np.float32)
    arrays = dict(start=s, goal=g, w=w)
    if cfg["shared"]:
        arrays["table_occ"] = occ[0]
    else:
        arrays["occ"] = occ
    return Case("astar", cfg, arrays, note)


COST_VALUES = (
    0.0, -0.0, 1.0, 1.5, 100.0, 1e-45, 1e-38, 1e-30, 1e30, 3.4e38, np.inf, np.nan, -1.0, 2.0**-126,
)  # fmt: skip
"""Cell costs a cost map may hold at the edges of the model: zero (and -0), subnormal and
tiny ones (counted as 0 below 2**-126), sums that overflow, lethal (inf), invalid (NaN, < 0)."""


def cost_grid(draw, shape, n):
    """``(n, H, W)`` float32 cell costs: per map a mix of a uniform range, a constant, or a
    draw from :data:`COST_VALUES` with some lethal cells."""
    out = []
    for _ in range(n):
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        kind = draw(st.sampled_from(("uniform", "uniform", "constant", "extremes", "lethal")))
        if kind == "uniform":
            c = 1.0 + 99.0 * rng.random(shape)
        elif kind == "constant":
            c = np.full(shape, draw(st.sampled_from(COST_VALUES)))
        elif kind == "extremes":
            c = rng.choice(np.array(COST_VALUES, np.float64), size=shape)
        else:
            c = 1.0 + 9.0 * rng.random(shape)
            c[rng.random(shape) < 0.2] = np.inf
        out.append(c.astype(np.float32))
    return np.stack(out)


@st.composite
def astar_cost_case(draw, layer_name="fast"):
    """An A* case on cost maps: :func:`astar_case`'s problems with drawn costs and rule."""
    case = draw(astar_case(layer_name))
    a = dict(case.arrays)
    occ = a.get("occ", a.get("table_occ"))
    shape = occ.shape[-2:]
    n = len(a["start"])
    if case.config["shared"]:
        a["table_cost"] = cost_grid(draw, shape, 1)[0]
    else:
        a["cost"] = cost_grid(draw, shape, n)
    cfg = dict(case.config, cost_rule=draw(st.sampled_from(("mean", "entered"))))
    return Case("astar_cost", cfg, a, case.note)


# ---------------------------------------------------------------------------------------
# the closing
# ---------------------------------------------------------------------------------------

POCKETS = (-5, -1, 0, 1, 2, 3, 8, 8, 100, I32.max)
POCKET_FLOATS = (np.nan, 2.5, -0.5, 0.999, np.inf, -np.inf, 1e12, 8.0)


def closing_options(pick, big):
    return dict(max_sweeps=pick((None, None, 0, 1, 3) if not big else (2, 4)), pocket=pick(("int", "float")))


@st.composite
def closing_case(draw, layer_name="fast"):
    layer = LAYERS[layer_name]
    shape, n = _shape(draw, layer, "closing")
    big = shape[0] * shape[1] > 10**5
    if layer.configs == "fast":
        cfg = dict(max_sweeps=None, pocket="int")
    else:
        cfg = options(draw, layer, "closing", closing_options, big)
    lanes = [draw(grid_lane(layer, shape)) for _ in range(n)]
    occ, s, g, note = _stack_lanes(lanes)
    if cfg["pocket"] == "int":
        m = np.array([draw(st.sampled_from(POCKETS)) for _ in range(n)], np.int32)
    else:
        m = np.array([draw(choice_or_range(POCKET_FLOATS, -2.0, 12.0)) for _ in range(n)], np.float32)
    return Case("closing", cfg, dict(occ=occ, start=s, goal=g, max_pocket=m), note)


# ---------------------------------------------------------------------------------------
# paths (the path stage's inputs)
# ---------------------------------------------------------------------------------------

PATH_KINDS = ("bfs", "bfs", "walk", "zigzag", "straight", "cells", "empty", "one", "full_walk")


def bfs_path(occ, s, g, limit=200_000):
    """A shortest 8-connected path (no corner cutting), as the A* paths the stage gets; [] if
    none (or on maps past ``limit`` cells: not searched)."""
    h, w = occ.shape
    if h * w > limit or occ[tuple(s)] or occ[tuple(g)]:
        return []
    prev = -np.ones(h * w, np.int64)
    start, goal = s[0] * w + s[1], g[0] * w + g[1]
    prev[start] = start
    frontier = [start]
    moves = [(-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1)]
    while frontier and prev[goal] < 0:
        nxt = []
        for v in frontier:
            r, c = divmod(v, w)
            for dr, dc in moves:
                rr, cc = r + dr, c + dc
                if 0 <= rr < h and 0 <= cc < w and not occ[rr, cc] and prev[rr * w + cc] < 0:
                    if dr and dc and (occ[r, cc] or occ[rr, c]):
                        continue
                    prev[rr * w + cc] = v
                    nxt.append(rr * w + cc)
        frontier = nxt
    if prev[goal] < 0:
        return []
    out = [goal]
    while out[-1] != start:
        out.append(int(prev[out[-1]]))
    return [divmod(v, w) for v in out[::-1]]


def _path_cells(rng, occ, kind, p):
    h, w = occ.shape
    free = _free_cells(occ)

    def rand_cell():
        return free[rng.integers(len(free))] if len(free) else np.array([rng.integers(h), rng.integers(w)])

    if kind == "bfs":
        return bfs_path(occ, rand_cell(), rand_cell())[:p]
    if kind in ("walk", "full_walk"):
        n = p if kind == "full_walk" else int(rng.integers(1, p + 1))
        cur = np.array([rng.integers(h), rng.integers(w)])
        out = [tuple(cur)]
        for _ in range(n - 1):
            cur = np.clip(cur + rng.integers(-1, 2, 2), 0, (h - 1, w - 1))
            out.append(tuple(cur))
        return out
    if kind == "zigzag":  # every cell a turn, through a checkerboard: every cell a key node
        occ[:] = (np.add.outer(np.arange(h), np.arange(w)) % 2) == 1
        out, r, c = [], 0, 0
        while len(out) < p and c < w:
            out.append((r, c))
            r, c = (1 - r if h > 1 else 0), c + 1
        return out
    if kind == "straight":
        r = int(rng.integers(h))
        occ[r, :] = False
        return [(r, c) for c in range(min(w, p))]
    if kind == "cells":
        return [(int(rng.integers(h)), int(rng.integers(w))) for _ in range(int(rng.integers(1, p + 1)))]
    if kind == "one":
        return [tuple(rand_cell())]
    return []


CLEARANCES = (0.0, 0.25, 0.5, 1.0, 1.9999999, 2.0, -0.1, np.nan)
TRIMS = (0.0, 0.5, 2.0, 3.5, 1e6, 1e30, np.inf, -1.0)
TOLERANCES = (0.0, 0.05, 1e-7, 1.0, 1e30, -0.5, np.nan)
SPACINGS = (0.3, 0.5, 0.5, 1.0, 1e-3, 1e-30, 1e30, 0.0, -1.0, np.nan)


def path_params_valid(clearance, trim, spacing, clear_cap):
    """The rules of ``hybrid.prepare`` on the stage's parameters (others: INVALID_INPUT, and the
    stage's buffers may differ between the backends)."""
    c, t, s = (np.asarray(x, np.float32) for x in (clearance, trim, spacing))
    ok = np.isfinite(c) & (c >= 0) & np.isfinite(t) & (t >= 0) & np.isfinite(s) & (s > 0)
    if clear_cap is not None:
        ok &= c < np.float32(clear_cap)
    return ok


@st.composite
def path_lane(draw, layer: Layer, shape, p):
    kind = draw(st.sampled_from(layer.kinds))
    seed = draw(st.integers(0, 2**31 - 1))
    pk = draw(st.sampled_from(PATH_KINDS))
    rng = np.random.default_rng(seed)
    occ = maps.draw_map(kind, shape, seed, draw(st.sampled_from((0.0, 0.1, 0.25)))).copy()
    cells = _path_cells(rng, occ, pk, p)
    path = -np.ones((p, 2), np.int32)
    if cells:
        path[: len(cells)] = np.asarray(cells, np.int32)
    n = len(cells)
    if draw(st.integers(0, 9)) == 0:  # a count that does not match the cells
        n = draw(st.sampled_from((0, 1, p)))
    return occ, path, n, f"{kind}/{pk}"


def path_stage_options(pick, big):
    p = pick((2, 24, 64) if not big else (512,))
    return dict(
        p=p,
        capacity=pick((1, 2, 2 * p - 1, 2 * p + 2, 8 * p)),
        samples=pick((1, 2, 16)),
        clear_cap=pick((2.0, 2.0, 1.0, 3.5, None) if not big else (2.0,)),
        mode=pick(("segmented", "segmented", "none")),
        shared=pick((False, True)),
    )


@st.composite
def path_stage_case(draw, layer_name="fast"):
    layer = LAYERS[layer_name]
    shape, n = _shape(draw, layer, "path_stage")
    big = shape[0] * shape[1] > 10**5
    if layer.configs == "fast":
        cfg = dict(p=24, capacity=47, samples=16, clear_cap=2.0, mode="segmented", shared=False)
    else:
        cfg = options(draw, layer, "path_stage", path_stage_options, big)
    lanes = [draw(path_lane(layer, shape, cfg["p"])) for _ in range(n)]
    occ = np.stack([x[0] for x in lanes])
    path = np.stack([x[1] for x in lanes])
    plen = np.array([x[2] for x in lanes], np.int32)
    np_ = 1 if cfg["shared"] else n
    clr = np.array([draw(st.sampled_from(CLEARANCES)) for _ in range(np_)], np.float32)
    trim = np.array([draw(choice_or_range(TRIMS, 0.0, 5.0)) for _ in range(np_)], np.float32)
    # spacings at the trajectory's capacity: a straight path of L moves resampled at L / (T - 1)
    sp = []
    for i in range(np_):
        L = max(int(plen[i]) - 1, 1)
        cap = cfg["capacity"]
        sp.append(
            draw(
                st.one_of(
                    st.sampled_from(SPACINGS),
                    st.sampled_from((L / max(cap - 1, 1), L / cap, L / max(cap - 2, 1))),
                )
            )
        )
    sp = np.array(sp, np.float32)
    arrays = dict(occ=occ, path=path, path_len=plen)
    if cfg["shared"]:
        arrays.update(table_clearance=clr[0], table_trim=trim[0], table_spacing=sp[0])
    else:
        arrays.update(clearance=clr, trim=trim, spacing=sp)
    return Case("path_stage", cfg, arrays, "; ".join(x[3] for x in lanes))


@st.composite
def path_stage_cost_case(draw, layer_name="fast"):
    """A path-stage case on cost maps: :func:`path_stage_case`'s paths with drawn costs (their
    lethal cells added to the map, as the fusion searches it) and cost tolerances."""
    case = draw(path_stage_case(layer_name))
    a = dict(case.arrays)
    n = len(a["path_len"])
    a["cost"] = cost_grid(draw, a["occ"].shape[-2:], n)
    tol = np.array(
        [draw(st.sampled_from(TOLERANCES)) for _ in range(1 if case.config["shared"] else n)], np.float32
    )
    a["table_tolerance" if case.config["shared"] else "tolerance"] = tol[0] if case.config["shared"] else tol
    return Case("path_stage_cost", case.config, a, case.note)


@st.composite
def clearance_case(draw, layer_name="fast"):
    layer = LAYERS[layer_name]
    shape, n = _shape(draw, layer, "clearance")
    cfg = dict(
        clear_cap=options(draw, layer, "clearance", lambda pick: pick((2.0, 1.5, 3.0, None)))
        if layer.configs == "full"
        else 2.0,
        points=16,
    )
    h, w = shape
    occs, pts, ns, notes = [], [], [], []
    for _ in range(n):
        kind = draw(st.sampled_from(layer.kinds))
        seed = draw(st.integers(0, 2**31 - 1))
        rng = np.random.default_rng(seed)
        occs.append(maps.draw_map(kind, shape, seed, draw(st.sampled_from((0.0, 0.1, 0.3)))))
        lo, hi = (-2.5, -2.5), (h + 1.5, w + 1.5)
        start = rng.uniform(lo, hi)
        walk = start + np.cumsum(rng.normal(0, draw(st.sampled_from((0.0, 0.3, 1.0))), (cfg["points"], 2)), 0)
        pts.append(walk.astype(np.float32))
        ns.append(draw(st.integers(-1, cfg["points"] + 2)))
        notes.append(kind)
    arrays = dict(occ=np.stack(occs), points=np.stack(pts), n=np.array(ns, np.int32))
    return Case("clearance", cfg, arrays, "; ".join(notes))


# ---------------------------------------------------------------------------------------
# rollouts
# ---------------------------------------------------------------------------------------

APF_FIELDS = APFParams._fields
APF_DEFAULTS = (20.0, 20.0, 2.0, 3.0, 1.0, 0.05, 0.1, 0.1, 1.0, 1e-3)
APF_RANGES = {
    "k_att": (0.0, 60.0),
    "k_rep": (0.0, 60.0),
    "rho0": (0.05, 2.0),
    "k_att_tra": (0.0, 20.0),
    "rho0_tra": (0.0, 3.0),
    "step_apf": (0.01, 0.5),
    "goal_tol": (0.0, 1.0),
    "stall_ratio": (0.0, 1.0),
    "robot_speed": (0.1, 5.0),
    "eps": (1e-6, 0.1),
}


@st.composite
def apf_params(draw, rho0_max, overflow=True, extreme_ok=True):
    """One lane's gains: mostly the defaults, some fields from a range, and on about a third of
    the lanes one field extreme (at a bound of its range, past it, or not finite: most of
    those lanes are refused, so more than one extreme a lane would leave few rollouts to compare)."""
    extremes = (
        GAIN_EXTREMES
        if overflow
        else tuple(v for v in GAIN_EXTREMES if not (np.isfinite(v) and abs(v) >= 1e30))
    )
    extreme = draw(st.sampled_from(APF_FIELDS + (None,) * 2 * len(APF_FIELDS))) if extreme_ok else None
    out = {}
    for name, default in zip(APF_FIELDS, APF_DEFAULTS):
        if name == extreme:
            bounds = (rho0_max, np.nextafter(np.float32(rho0_max), np.float32(9))) if name == "rho0" else ()
            out[name] = draw(st.sampled_from(extremes + bounds))
        elif draw(st.integers(0, 2)) == 0:
            out[name] = draw(floats(*APF_RANGES[name]))
        else:
            out[name] = default
    return out


def point(rng, occ, kind, other=None):
    """A float ``(row, col)`` rollout point of ``kind``."""
    h, w = occ.shape
    if kind == "nan":
        return np.array([np.nan, rng.uniform(0, w)])
    if kind == "inf":
        return np.array([np.inf, -np.inf])
    if kind == "huge":
        return np.array([1e30, -1e30])
    if kind == "half":  # on a cell boundary (floor(v + 0.5) rounds up)
        return np.array([rng.integers(h) - 0.5, rng.integers(w) + 0.5])
    if kind == "near" and other is not None:
        return other + rng.normal(0, 0.05, 2)
    c = cell(rng, occ, kind if kind in START_KINDS + GOAL_KINDS else "free", other)
    jitter = rng.uniform(-0.49, 0.49, 2) if rng.integers(2) else 0.0
    return c + jitter


POINT_KINDS = (
    "free",
    "free",
    "free",
    "free",
    "free",
    "free",
    "free",
    "free",
    "border",
    "corner",
    "obstacle",
    "outside",
    "half",
    "nan",
    "inf",
    "huge",
)
GOAL_POINT_KINDS = POINT_KINDS + ("equal", "near", "opposite")
POINT_VALID = ("free", "free", "free", "half")
GOAL_POINT_VALID = ("free", "free", "free", "half", "equal", "near", "opposite")
BAD_ROLLOUT = (None,) * 5 + ("start", "goal", "gains", "moving")
"""Which input of a rollout lane is drawn out of its range (None: all in range): one at most,
so about half the lanes run (a lane with any input out of range is refused at step 0)."""
BAD_HYBRID = (None,) * 5 + ("cells", "hparams", "gains", "moving")


def moving_obstacles(rng, draw, m, start, goal, shape, overflow=True, valid=False):
    """``(m, 2, 2)`` segment ends and ``(m,)`` speeds, with extremes (``overflow``: speeds
    whose product with the time overflows float32 too; ``valid``: only values in range)."""
    h, w = shape
    ends = rng.uniform(-1, max(h, w), (m, 2, 2))
    speed = rng.uniform(0.2, 2.0, m)
    overflow = overflow and not valid
    for j in range(m):
        k = draw(st.sampled_from((0, 1, 2, 3, 4, 5, 8, 9) if valid else tuple(range(12))))
        if k == 0:
            ends[j, 0] = start  # on the start
        elif k == 1:
            ends[j] = goal  # parked on the goal
        elif k == 2:
            ends[j] = np.array([[-1e6, -1e6], [-1e6, -1e6 + 1]])  # far off the map
        elif k == 3:
            speed[j] = draw(
                st.sampled_from(
                    (1e6, np.nextafter(np.float32(1e6), np.float32(2e6)), 1e30, 3.4e38)
                    if overflow
                    else (1e6,)
                )
            )
        elif k == 4:
            speed[j] = 0.0
        elif k == 5:
            ends[j] = (
                np.array([[-1e9, 0], [1e9, 0]])
                if valid or rng.integers(2)
                else np.array([[-1e30, 0], [1e30, 0]])
            )
        elif k == 6:
            speed[j] = draw(st.sampled_from((np.inf, -1.0, np.nan)))  # invalid
        elif k == 7:
            ends[j, 1, 0] = np.nan  # invalid
    return ends.astype(np.float32), speed.astype(np.float32)


RECORDS = ("full", "every_k", "none")
APF_FAST = dict(max_steps=60, record="every_k", record_every=7, rho0_max=2.0, stall_window=20)
"""The fast slice's rollout configuration."""


def apf_options(pick, fusion: bool):
    cfg = dict(
        max_steps=pick((0, 1, 60, 300)),
        record=pick(RECORDS),
        record_every=pick((1, 7, 1000)),
        rho0_max=pick((2.0, 2.0, 0.5, 3.0)),
        stall_window=pick((1, 20, 160)),
        repulsion=pick(("sum", "sum", "nearest")),
        improved=pick((False, True)),
        border=pick(("wall", "wall", "open")),
    )
    if fusion:
        cfg.update(
            goal_attraction=pick(("final", "final", "always")),
            traj_gain=pick(("goal_scaled", "goal_scaled", "constant")),
            rep_goal=pick(("goal", "goal", "subgoal")),
        )
    return cfg


@st.composite
def apf_config(draw, layer: Layer, fusion: bool):
    if layer.configs == "fast":
        return dict(APF_FAST)
    return options(draw, layer, "apf_config", apf_options, fusion)


@st.composite
def apf_case(draw, layer_name="fast"):
    """The rollout kernel on the engine's packed problems (``engine.run_batch``): the JAX loop,
    the native scalar form and each vector form the CPU has (8 and 16 lanes)."""
    layer = LAYERS[layer_name]
    shape, n = _shape(draw, layer, "apf")
    use_traj = False if layer.configs == "fast" else draw(st.booleans())  # fast: the fusion in `hybrid`
    acfg = draw(apf_config(layer, use_traj))
    m = 2 if layer.configs == "fast" else options(draw, layer, "n_moving", lambda pick: pick((0, 1, 3)))
    t_cap = 12
    cfg = dict(apf=acfg, use_traj=use_traj, n_moving=m, t_cap=t_cap)
    nm = 2 if n > 1 else 1
    table = []
    for _ in range(nm):
        kind = draw(st.sampled_from(layer.kinds))
        table.append(
            maps.draw_map(
                kind, shape, draw(st.integers(0, 2**31 - 1)), draw(st.sampled_from((0.0, 0.1, 0.2)))
            )
        )
    table = np.stack(table)
    rows = {k: [] for k in ("map_id", "traj_id", "n_traj", "start", "goal", "ends", "speed")}
    params = {k: [] for k in APF_FIELDS}
    trajs, notes = [], []
    for i in range(n):
        rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
        mid = int(rng.integers(nm))
        bad = draw(st.sampled_from(BAD_ROLLOUT))  # at most one input out of range a lane
        sk = draw(st.sampled_from(POINT_KINDS if bad == "start" else POINT_VALID))
        gk = draw(st.sampled_from(GOAL_POINT_KINDS if bad == "goal" else GOAL_POINT_VALID))
        s = point(rng, table[mid], sk)
        g = point(rng, table[mid], gk, s)
        t = np.linspace(0, 1, t_cap)[:, None]
        a, b = (
            np.nan_to_num(s, nan=0.0, posinf=1e3, neginf=-1e3),
            np.nan_to_num(g, nan=0.0, posinf=1e3, neginf=-1e3),
        )
        tr = a + t * (b - a) + rng.normal(0, draw(st.sampled_from((0.0, 0.7, 5.0))), (t_cap, 2))
        trajs.append(tr)
        rows["map_id"].append(mid)
        rows["traj_id"].append(i)
        rows["n_traj"].append(draw(st.sampled_from((0, 1, 2, t_cap, t_cap))) if use_traj else 0)
        rows["start"].append(s)
        rows["goal"].append(g)
        e, v = moving_obstacles(rng, draw, m, s, g, shape, layer.overflow, bad != "moving")
        rows["ends"].append(e)
        rows["speed"].append(v)
        for k, v in draw(apf_params(acfg["rho0_max"], layer.overflow, bad == "gains")).items():
            params[k].append(v)
        notes.append(f"{sk}->{gk}")
    arrays = dict(
        table_occ=table,
        table_traj=np.stack(trajs).astype(np.float32),
        map_id=np.array(rows["map_id"], np.int32),
        traj_id=np.array(rows["traj_id"], np.int32),
        n_traj=np.array(rows["n_traj"], np.int32),
        start=np.array(rows["start"], np.float32),
        goal=np.array(rows["goal"], np.float32),
        moving_ends=np.stack(rows["ends"]).reshape(n, m, 2, 2),
        moving_speed=np.stack(rows["speed"]).reshape(n, m),
        **{f"p_{k}": np.array(v, np.float32) for k, v in params.items()},
    )
    return Case("apf", cfg, arrays, "; ".join(notes))


# ---------------------------------------------------------------------------------------
# the hybrid planner
# ---------------------------------------------------------------------------------------


def hybrid_options(pick, big):
    return dict(
        max_path=pick((None, 2, 24, 64) if not big else (None, 4096)),
        max_traj=pick((None, None, 1, 47)),
        samples=pick((16, 16, 1, 3)),
        clear_cap=pick((2.0, 2.0, 1.0, 3.5)),
        smoothing=pick(("segmented", "segmented", "none", "global") if not big else ("segmented",)),
        heuristic=pick(HEURISTICS),
        diagonal=pick(DIAGONALS),
        max_pocket=pick((8, 0, 2, 100)),
        close_concave=pick((False, True)),
        robot_radius=pick((0.0, 0.0, 1.0, 1.5)),
        n_moving=pick((0, 2, 3)),
    )


@st.composite
def hybrid_case(draw, layer_name="fast"):
    layer = LAYERS[layer_name]
    shape, n = _shape(draw, layer, "hybrid")
    big = shape[0] * shape[1] > 10**5
    acfg = draw(apf_config(layer, True))
    if layer.configs == "fast":
        cfg = dict(apf=acfg, max_path=24, max_traj=None, samples=16, clear_cap=2.0, smoothing="segmented",
                   heuristic="euclidean", diagonal="no_corner_cutting", max_pocket=8, close_concave=True,
                   robot_radius=0.0, n_moving=2)  # fmt: skip
    else:
        cfg = dict(apf=acfg, **options(draw, layer, "hybrid", hybrid_options, big))
    from jaxplan.search._common import default_max_path

    cap = cfg["max_path"] or default_max_path(shape)
    bads = [draw(st.sampled_from(BAD_HYBRID)) for _ in range(n)]
    lanes = [draw(grid_lane(layer, shape, cap, valid=b != "cells")) for b in bads]
    occ, s, g, note = _stack_lanes(lanes)
    below = float(np.nextafter(np.float32(cfg["clear_cap"]), np.float32(0)))
    ok_clear = tuple(c for c in (0.0, 0.25, 0.5, 0.5, 1.0, below) if c < cfg["clear_cap"])
    hp = {k: [] for k in ("w", "clearance", "corner_trim", "spacing")}
    for b in bads:
        out = b == "hparams"
        hp["w"].append(draw(choice_or_range(W_VALUES if out else W_VALUES[:8], 0.0, 1.0)))
        hp["clearance"].append(draw(st.sampled_from(CLEARANCES + (0.5, 0.5) if out else ok_clear)))
        hp["corner_trim"].append(
            draw(choice_or_range(TRIMS + (2.0, 2.0) if out else TRIMS[:6] + (2.0,), 0.0, 5.0))
        )
        hp["spacing"].append(
            draw(st.sampled_from(SPACINGS + (0.5, 0.25) if out else SPACINGS[:7] + (0.5, 0.25)))
        )
    params = {k: [] for k in APF_FIELDS}
    ends, speeds = [], []
    for i in range(n):
        for k, v in draw(apf_params(acfg["rho0_max"], layer.overflow, bads[i] == "gains")).items():
            params[k].append(v)
        rng = np.random.default_rng(draw(st.integers(0, 2**31 - 1)))
        e, v = moving_obstacles(
            rng,
            draw,
            cfg["n_moving"],
            s[i].astype(float),
            g[i].astype(float),
            shape,
            layer.overflow,
            bads[i] != "moving",
        )
        ends.append(e)
        speeds.append(v)
    m = cfg["n_moving"]
    arrays = dict(
        occ=occ,
        start=s,
        goal=g,
        moving_ends=np.stack(ends).reshape(n, m, 2, 2),
        moving_speed=np.stack(speeds).reshape(n, m),
        **{f"hp_{k}": np.array(v, np.float32) for k, v in hp.items()},
        **{f"p_{k}": np.array(v, np.float32) for k, v in params.items()},
    )
    return Case("hybrid", cfg, arrays, note)


STRATEGIES = {
    "astar": astar_case,
    "astar_cost": astar_cost_case,
    "closing": closing_case,
    "path_stage": path_stage_case,
    "path_stage_cost": path_stage_cost_case,
    "clearance": clearance_case,
    "apf": apf_case,
    "hybrid": hybrid_case,
}
"""kernel -> ``strategy(layer_name)`` drawing one :class:`~fuzz.case.Case`."""


@st.composite
def any_case(draw, layer_name="slow", kernels=tuple(STRATEGIES)):
    """A case of any of ``kernels``."""
    return draw(STRATEGIES[draw(st.sampled_from(kernels))](layer_name))


def apf_problems(lanes, occ, moving=None) -> Case:
    """An explicit rollout case in the fast slice's shapes (its programs are reused): ``lanes``
    of ``(start, goal, gains that differ from Table 3)`` on the ``(13, 17)`` map ``occ``, the
    last lane repeated up to the slice's lane count; two moving obstacles, parked far off the
    map unless ``moving`` gives ``(ends (2, 2, 2), speeds (2,))`` for every lane."""
    apf = APF_FAST
    n = LAYERS["fast"].lanes
    lanes = list(lanes) + [lanes[-1]] * (n - len(lanes))
    if moving is None:
        moving = (np.array([[[-1e6, -1e6], [-1e6, -1e6]]] * 2, np.float32), np.zeros(2, np.float32))
    arrays = dict(
        table_occ=np.stack([np.asarray(occ, bool)] * 2),
        table_traj=np.zeros((n, 12, 2), np.float32),
        map_id=np.zeros(n, np.int32),
        traj_id=np.zeros(n, np.int32),
        n_traj=np.zeros(n, np.int32),
        start=np.array([x[0] for x in lanes], np.float32),
        goal=np.array([x[1] for x in lanes], np.float32),
        moving_ends=np.broadcast_to(moving[0], (n, 2, 2, 2)).astype(np.float32),
        moving_speed=np.broadcast_to(moving[1], (n, 2)).astype(np.float32),
    )
    for k, d in zip(APF_FIELDS, APF_DEFAULTS):
        arrays[f"p_{k}"] = np.array([x[2].get(k, d) for x in lanes], np.float32)
    return Case("apf", dict(apf=apf, use_traj=False, n_moving=2, t_cap=12), arrays, "explicit")
