"""Random test problems drawn with NumPy (no jaxplan, no XLA program to compile).

The search, closing and rollout tests need many maps of many shapes as inputs; the library's
own generators (``jaxplan.maps``) are one compiled program per shape and count, and the tests
of those generators live in ``test_structured.py`` and the doctests. Here a map is drawn
cell by cell with probability ``density``, and the start and the goal are two distinct free
cells drawn uniformly (obstacle cells only where a map has fewer than two free cells), as
``jaxplan.maps.random_problems`` does, from a NumPy generator seeded by ``seed``.
"""

from __future__ import annotations

import os

import numpy as np


def random_problems(
    seed: int, n: int, shape: tuple[int, int], density
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(occ, start, goal)``: ``(n, H, W)`` bool maps and ``(n, 2)`` int32 cells.

    ``density``: one obstacle probability, or one per map (``(n,)``).
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    dens = np.broadcast_to(np.asarray(density, np.float64), (n,))
    occ = rng.random((n, h, w)) < dens[:, None, None]
    # the two best random scores among the free cells (obstacles rank last)
    scores = rng.random((n, h * w)) - 2.0 * occ.reshape(n, -1)
    top = np.argsort(-scores, axis=1, kind="stable")[:, :2]
    cells = np.stack([top // w, top % w], axis=-1).astype(np.int32)
    return occ, cells[:, 0], cells[:, 1]


COST_KINDS = ("uniform", "terrain", "inflated")
"""The cost-map draws of :func:`random_costs`."""


def random_costs(seed: int, occ: np.ndarray, kind: str, lethal: float = 0.05) -> np.ndarray:
    """float32 cost maps ``(n, H, W)`` for the maps ``occ (n, H, W)``, costs in [1, 100] and
    a fraction ``lethal`` of cells ``+inf``:

    * ``"uniform"``: each cell's cost uniform in [1, 100];
    * ``"terrain"``: white noise smoothed by repeated 3 x 3 box filters, scaled to [1, 100];
    * ``"inflated"``: ``1 + 99 * exp(-d / 2)`` of the Chebyshev distance ``d`` (cells) to the
      nearest obstacle, as an inflation layer (costs near walls high).
    """
    rng = np.random.default_rng(seed)
    n, h, w = occ.shape
    if kind == "uniform":
        c = 1.0 + 99.0 * rng.random((n, h, w))
    elif kind == "terrain":
        x = rng.random((n, h, w))
        for _ in range(4):
            p = np.pad(x, ((0, 0), (1, 1), (1, 1)), mode="edge")
            x = (
                sum(p[:, 1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] for dr in (-1, 0, 1) for dc in (-1, 0, 1))
                / 9.0
            )
        lo = x.min(axis=(1, 2), keepdims=True)
        hi = x.max(axis=(1, 2), keepdims=True)
        c = 1.0 + 99.0 * (x - lo) / np.maximum(hi - lo, 1e-12)
    elif kind == "inflated":
        d = np.where(occ, 0, h + w).astype(np.int64)
        for _ in range(h + w):  # Chebyshev distance by relaxation
            p = np.pad(d, ((0, 0), (1, 1), (1, 1)), constant_values=h + w)
            nb = np.min(
                [p[:, 1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w] for dr in (-1, 0, 1) for dc in (-1, 0, 1)],
                axis=0,
            )
            new = np.minimum(d, nb + 1)
            if np.array_equal(new, d):
                break
            d = new
        c = 1.0 + 99.0 * np.exp(-d / 2.0)
    else:
        raise ValueError(kind)
    c = c.astype(np.float32)
    c[rng.random((n, h, w)) < lethal] = np.inf
    return c


def office_costmap(folder) -> tuple[np.ndarray, str]:
    """A 24 x 32 room with a wall in its middle, and its nav2-style costmap (the inflation
    layer, radius 6, decay 0.5, inscribed radius 1) written as ``office.yaml`` in ``folder``:
    ``(occupancy, path of the YAML)``."""
    import jax.numpy as jnp

    from jaxplan import maps

    occ = np.zeros((24, 32), bool)
    occ[4:20, 14] = True
    path = os.path.join(str(folder), "office.yaml")
    maps.write_costmap(path, np.asarray(maps.inflation(jnp.asarray(occ), 6.0, 0.5, 1.0)), 0.05)
    return occ, path
