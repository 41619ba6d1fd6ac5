"""Random test problems drawn with NumPy (no jaxplan, no XLA program to compile).

The search, closing and rollout tests need many maps of many shapes as inputs; the library's
own generators (``jaxplan.maps``) are one compiled program per shape and count, and the tests
of those generators live in ``test_structured.py`` and the doctests. Here a map is drawn
cell by cell with probability ``density``, and the start and the goal are two distinct free
cells drawn uniformly (obstacle cells only where a map has fewer than two free cells), as
``jaxplan.maps.random_problems`` does, from a NumPy generator seeded by ``seed``.
"""

from __future__ import annotations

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
