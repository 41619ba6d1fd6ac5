"""The fuzz suite's maps: every generator of :mod:`jaxplan.maps`, its fixed maps, and maps
drawn with NumPy for what the generators do not make (walls with doors, diagonal walls with
clutter, a checkerboard whose every cell is a turn, a zigzag corridor as long as the map).

A map has the shape its case asks for: a fixed map (the paper's 20 x 20 scenario, the two
cases, the arena sample) is cut or padded with free cells to it, and the generators of
:mod:`jaxplan.maps` draw at that shape. Those generators are compiled programs (one per
shape, seconds each on a loaded 2-core machine), so they are drawn once per shape, a few
maps per key batch, and kept under ``build/fuzz-maps`` (ignored by git) for later runs; the
fast slice of the default suite draws NumPy maps only.
"""

from __future__ import annotations

import functools
import os

import numpy as np

NUMPY_KINDS = ("empty", "full", "uniform", "walls_doors", "diagonal_clutter", "checker", "zigzag", "ring")
"""Maps drawn with NumPy (cheap: the fast slice uses these)."""
FIXED_KINDS = ("paper", "goal_near_obstacle", "u_trap", "arena")
"""The fixed maps of :mod:`jaxplan.maps`, cut or padded to the case's shape."""
JAX_KINDS = ("clutter", "traps", "rectangles", "rooms", "maze", "passages", "mixture", "random_map")
"""The keyed generators of :mod:`jaxplan.maps` (``structured.GENERATORS`` and ``random_map``)."""
ALL_KINDS = NUMPY_KINDS + FIXED_KINDS + JAX_KINDS

_ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
CACHE = os.path.join(_ROOT, "build", "fuzz-maps")
POOL = 4  # maps drawn per (generator, shape) on small maps (one on large ones)


def _walls_doors(rng, h, w, clutter):
    occ = np.zeros((h, w), bool)
    for _ in range(int(rng.integers(1, 4))):
        vertical = bool(rng.integers(2))
        n = w if vertical else h
        length = h if vertical else w
        at = int(rng.integers(n))
        wall = np.ones(length, bool)
        for _ in range(int(rng.integers(0, 3))):  # doors of 1-3 cells (none: a closed wall)
            d = int(rng.integers(1, 4))
            s = int(rng.integers(length))
            wall[s : s + d] = False
        if vertical:
            occ[:, at] |= wall
        else:
            occ[at, :] |= wall
    return occ | (rng.random((h, w)) < clutter)


def _diagonal_clutter(rng, h, w, clutter):
    occ = rng.random((h, w)) < clutter
    for _ in range(int(rng.integers(1, 5))):
        r, c = int(rng.integers(h)), int(rng.integers(w))
        dc = 1 if rng.integers(2) else -1
        for i in range(int(rng.integers(1, max(h, w) + 1))):
            if 0 <= r + i < h and 0 <= c + dc * i < w:
                occ[r + i, c + dc * i] = True
    return occ


def _zigzag(rng, h, w):
    """Walls on every other row, each open at one end, the ends alternating: one corridor."""
    occ = np.zeros((h, w), bool)
    for i, r in enumerate(range(1, h, 2)):
        occ[r, :] = True
        occ[r, w - 1 if i % 2 == 0 else 0] = False
    return occ


def numpy_map(kind: str, shape, seed: int, density: float = 0.2) -> np.ndarray:
    h, w = shape
    rng = np.random.default_rng(seed)
    if kind == "empty":
        return np.zeros((h, w), bool)
    if kind == "full":
        return np.ones((h, w), bool)
    if kind == "uniform":
        return rng.random((h, w)) < density
    if kind == "walls_doors":
        return _walls_doors(rng, h, w, min(density, 0.1))
    if kind == "diagonal_clutter":
        return _diagonal_clutter(rng, h, w, min(density, 0.15))
    if kind == "checker":  # obstacles on the cells of one colour: diagonal moves only
        occ = (np.add.outer(np.arange(h), np.arange(w)) % 2) == 1
        return occ if seed % 2 else ~occ
    if kind == "zigzag":
        return _zigzag(rng, h, w)
    if kind == "ring":
        occ = np.zeros((h, w), bool)
        occ[[0, -1], :] = occ[:, [0, -1]] = True
        return occ
    raise ValueError(kind)


@functools.cache
def _fixed(kind: str) -> np.ndarray:
    from jaxplan.maps import _cases as cases
    from jaxplan.maps import load_map, paper_scenario

    if kind == "paper":
        return np.asarray(paper_scenario().occ, bool)
    if kind == "arena":
        return np.asarray(load_map("sample:arena"), bool)
    return np.asarray(getattr(cases, kind)().occ, bool)


def fixed_map(kind: str, shape, seed: int) -> np.ndarray:
    """A fixed map cut (at a drawn offset) or padded with free cells to ``shape``."""
    src = _fixed(kind)
    rng = np.random.default_rng(seed)
    h, w = shape
    r0 = int(rng.integers(max(src.shape[0] - h, 0) + 1))
    c0 = int(rng.integers(max(src.shape[1] - w, 0) + 1))
    part = src[r0 : r0 + h, c0 : c0 + w]
    out = np.zeros((h, w), bool)
    out[: part.shape[0], : part.shape[1]] = part
    return out


def _generate(kind: str, shape, n: int, seed: int) -> np.ndarray:
    import jax

    from jaxplan.maps import random_map
    from jaxplan.maps._structured import GENERATORS

    if kind == "random_map":
        gen = lambda k: random_map(k, shape, 0.25)  # noqa: E731
    else:
        gen = lambda k: GENERATORS[kind](k, shape)  # noqa: E731
    keys = jax.random.split(jax.random.key(seed), n)
    return np.asarray(jax.jit(jax.vmap(gen))(keys), bool)


def generator_supports(kind: str, shape) -> bool:
    """Whether the generator draws at ``shape`` (``maze`` raises on maps under 3 cells a side)."""
    return not (kind == "maze" and min(shape) < 3)


@functools.cache
def _pool(kind: str, shape) -> np.ndarray:
    import jax

    n = POOL if shape[0] * shape[1] <= 256 * 256 else 1
    path = os.path.join(CACHE, f"{kind}-{shape[0]}x{shape[1]}-{n}-jax{jax.__version__}.npy")
    if os.path.exists(path):
        return np.load(path)
    maps = _generate(kind, tuple(shape), n, seed=sum(map(ord, kind)))
    os.makedirs(CACHE, exist_ok=True)
    tmp = f"{path}.{os.getpid()}.tmp.npy"
    np.save(tmp, maps)
    os.replace(tmp, path)
    return maps


def draw_map(kind: str, shape, seed: int, density: float = 0.2) -> np.ndarray:
    """A ``shape`` map of ``kind`` (one of :data:`ALL_KINDS`), drawn from ``seed``."""
    shape = (int(shape[0]), int(shape[1]))
    if kind in NUMPY_KINDS:
        return numpy_map(kind, shape, seed, density)
    if kind in FIXED_KINDS:
        return fixed_map(kind, shape, seed)
    if not generator_supports(kind, shape):
        return numpy_map("uniform", shape, seed, density)
    pool = _pool(kind, shape)
    occ = pool[seed % len(pool)]
    # a drawn transform of the pooled map: more maps from one compiled draw
    t = (seed // len(pool)) % 4
    if t == 1:
        occ = occ[::-1]
    elif t == 2:
        occ = occ[:, ::-1]
    elif t == 3:
        occ = occ[::-1, ::-1]
    return np.ascontiguousarray(occ)
