"""Drawing helpers: a big map costs about a byte per cell to draw, not a float RGBA copy."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

pytest.importorskip("matplotlib")


def test_drawing_a_big_map_holds_no_full_size_colour_copy(tmp_path):
    """``jaxplan plan BIG --out FIG`` doubled the run's peak memory (+640 MB on a 3000 x 3000
    map): matplotlib coloured the whole map as float RGBA (32 bytes a cell) before shrinking it
    to the figure's pixels. Drawn as bytes and shrunk first, the figure is the same."""
    from matplotlib.figure import Figure
    from PIL import Image

    from jaxplan import plot

    occ = np.random.default_rng(0).random((800, 1000)) < 0.2
    pngs = []
    for stage in ("rgba", None):  # None: what draw_map does
        fig = Figure(figsize=(5, 5))
        ax = fig.add_subplot()
        tracemalloc.start()
        plot.draw_map(ax, occ, paper_ticks=False)
        if stage is not None:  # the colour-first route, for the picture to compare with
            ax.images[0].set_interpolation_stage(stage)
        pngs.append(tmp_path / f"{stage}.png")
        fig.savefig(pngs[-1], dpi=150)
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        if stage is None:
            assert peak < 16 * occ.size, f"{peak / occ.size:.1f} bytes per cell at the peak"
    a, b = (np.asarray(Image.open(p)) for p in pngs)
    assert a.shape == b.shape and np.array_equal(a, b)
