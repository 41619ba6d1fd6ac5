"""Cost maps: the nav2 convention, cost-map files, the random cost fields, ``jaxplan plan --costs``.

The inflation layer is checked against a brute-force NumPy distance (every obstacle cell's
centre), the files against values written by hand, the CLI against ``jaxplan.astar`` on the
same costs.
"""

from __future__ import annotations

import math
import os

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from draws import office_costmap
from PIL import Image

import jaxplan
from jaxplan import maps
from jaxplan.cli import main


def test_nav2_convention():
    v = np.array([[0, 1, 126, 252, 253, 254, 255]])
    layer = maps.from_nav2(v)
    assert layer[0, :4].tolist() == [0.0, np.float32(1 / 252), 0.5, 1.0]
    assert np.all(np.isinf(layer[0, 4:]))
    assert maps.from_nav2(v, inscribed="cost")[0, 4] == 1.0
    assert maps.from_nav2(v, unknown="free")[0, 6] == 0.0
    assert maps.from_nav2(v, unknown=0.25)[0, 6] == np.float32(0.25)
    np.testing.assert_array_equal(maps.to_nav2(maps.from_nav2(v[:, :4])), v[:, :4])
    with pytest.raises(ValueError, match="0-255"):
        maps.from_nav2(np.array([[256]]))
    with pytest.raises(ValueError, match="unknown must be"):
        maps.from_nav2(v, unknown="maybe")


def test_cell_costs():
    layer = jnp.array([[0.0, 0.25, 1.0, jnp.inf]])
    assert maps.cell_costs(layer, 0.0).tolist() == [[1.0, 1.0, 1.0, math.inf]]
    assert maps.cell_costs(layer, 8.0).tolist() == [[1.0, 3.0, 9.0, math.inf]]


def _write_yaml(d, name, pixels, mode, negate=0):
    Image.fromarray(np.asarray(pixels, np.uint8), mode="L").save(os.path.join(d, name + ".pgm"))
    path = os.path.join(d, name + ".yaml")
    with open(path, "w") as fh:
        fh.write(
            f"image: {name}.pgm\nresolution: 0.1\norigin: [1.0, 2.0, 0.0]\nnegate: {negate}\n"
            f"occupied_thresh: 0.65\nfree_thresh: 0.196\nmode: {mode}\n"
        )
    return path


def test_read_costmap_modes(tmp_path):
    d = str(tmp_path)
    raw = _write_yaml(d, "raw", [[0, 126, 252, 253, 254, 255]], "raw")
    cm = maps.read_costmap(raw)
    assert cm.layer[0, :3].tolist() == [0.0, 0.5, 1.0] and np.all(np.isinf(cm.layer[0, 3:]))
    assert (
        cm.unknown.tolist() == [[False] * 5 + [True]] and cm.resolution == 0.1 and cm.origin[:2] == (1.0, 2.0)
    )
    assert maps.read_costmap(raw, unknown="free").layer[0, 5] == 0.0
    # scale: p = (255 - v) / 255; lethal above 0.65, free below 0.196, graded between
    v = np.array([[255, 230, 153, 100, 0]])
    p = (255 - v) / 255.0
    scale = maps.read_costmap(_write_yaml(d, "scale", v, "scale")).layer
    assert scale[0, 0] == 0.0 and scale[0, 1] == 0.0
    assert scale[0, 2] == pytest.approx((p[0, 2] - 0.196) / (0.65 - 0.196), rel=1e-6)
    assert scale[0, 3] == pytest.approx((p[0, 3] - 0.196) / (0.65 - 0.196), rel=1e-6)
    assert np.isinf(scale[0, 4])
    trinary = maps.read_costmap(_write_yaml(d, "tri", v, "trinary"))
    assert trinary.unknown.tolist() == [[False, False, True, True, False]]
    assert np.all(np.isinf(trinary.layer[0, 2:]))
    negated = maps.read_costmap(_write_yaml(d, "neg", 255 - v, "scale", negate=1)).layer
    np.testing.assert_array_equal(negated, scale)


def test_read_costmap_other_formats(tmp_path):
    img = tmp_path / "m.png"
    Image.fromarray(np.array([[255, 0, 153]], np.uint8), mode="L").save(img)
    layer = maps.read_costmap(str(img)).layer
    assert layer[0, 0] == 0.0 and np.isinf(layer[0, 1]) and 0.0 < layer[0, 2] < 1.0
    npy = tmp_path / "c.npy"
    np.save(npy, np.array([[0.0, 0.5, np.inf]], np.float32))
    assert maps.read_costmap(str(npy)).layer.tolist() == [[0.0, 0.5, math.inf]]
    np.save(npy, np.array([[0.0, 1.5]], np.float32))
    with pytest.raises(ValueError, match=r"c\.npy: a float \.npy cost layer .* 1 values outside"):
        maps.read_costmap(str(npy))
    binary = maps.read_costmap("sample:arena").layer
    occ = maps.load_map("sample:arena")
    np.testing.assert_array_equal(np.isinf(binary), occ)
    assert np.all(binary[~occ] == 0.0)


def test_costmap_round_trip(tmp_path):
    layer = np.array([[0.0, 0.2, 1.0], [np.inf, 0.7, 0.0]], np.float32)
    path = str(tmp_path / "rt.yaml")
    maps.write_costmap(path, layer, 0.05, (3.0, 4.0))
    cm = maps.read_costmap(path)
    np.testing.assert_allclose(cm.layer, layer, atol=0.5 / 252)
    assert cm.resolution == 0.05 and cm.origin == (3.0, 4.0, 0.0)


def _distance_ref(occ):
    """Euclidean distance from each cell centre to the nearest obstacle cell centre."""
    obs = np.argwhere(occ)
    h, w = occ.shape
    rr, cc = np.mgrid[:h, :w]
    if len(obs) == 0:
        return np.full((h, w), np.inf)
    d = np.hypot(rr[..., None] - obs[:, 0], cc[..., None] - obs[:, 1])
    return d.min(axis=-1)


def test_inflation_against_numpy():
    rng = np.random.default_rng(3)
    occ = rng.random((4, 18, 21)) < 0.05
    radius = np.array([0.0, 2.5, 4.0, 7.0], np.float32)
    decay = np.array([1.0, 0.5, 2.0, 0.3], np.float32)
    r_ins = np.array([0.0, 1.0, 1.5, 2.0], np.float32)
    f = jax.jit(jax.vmap(lambda o, r, k, i: maps.inflation(o, r, k, i, max_radius=8)))
    layer = np.asarray(f(occ, radius, decay, r_ins))
    assert f._cache_size() == 1
    for b in range(4):
        d = _distance_ref(occ[b])
        want = np.where(d <= radius[b], np.exp(-decay[b] * (d - r_ins[b])), 0.0)
        want = np.where(d <= r_ins[b], 1.0, want)
        want = np.where(occ[b], np.inf, want)
        np.testing.assert_allclose(layer[b], want, rtol=2e-6, atol=1e-7)
    lethal = np.asarray(maps.inflation(occ[1], 2.5, 0.5, 1.0, inscribed="lethal"))
    assert np.array_equal(np.isinf(lethal), _distance_ref(occ[1]) <= 1.0)


def test_terrain_fields():
    keys = jax.random.split(jax.random.key(4), 3)
    t = jax.vmap(lambda k: maps.terrain(k, (30, 40), 6))(keys)
    assert t.shape == (3, 30, 40)
    np.testing.assert_array_equal(t[1], maps.terrain(keys[1], (30, 40), 6))  # batched == single
    assert np.allclose(t.min(axis=(1, 2)), 0.0) and np.allclose(t.max(axis=(1, 2)), 1.0)
    # smooth: neighbouring cells differ far less than independent noise would (about 1/3)
    assert float(jnp.mean(jnp.abs(jnp.diff(t, axis=-1)))) < 0.08
    p = jax.vmap(lambda k: maps.terrain_clutter(k, (30, 40), 0.15))(keys)
    assert np.array_equal(np.isinf(p.layer), p.occ) and 0.1 < float(p.occ.mean()) < 0.2
    with pytest.raises(ValueError, match="scale"):
        maps.terrain(keys[0], (8, 8), 0)


def test_cli_plan_costs(tmp_path, capsys):
    _, path = office_costmap(tmp_path)
    fig = str(tmp_path / "plan.png")
    rc = main(
        [
            "plan",
            path,
            "--start",
            "12",
            "3",
            "--goal",
            "12",
            "28",
            "--costs",
            "--cost-scale",
            "6",
            "--out",
            fig,
        ]
    )
    out = capsys.readouterr().out
    assert rc == 0 and "status=OK" in out and "integrated_cost=" in out and os.path.getsize(fig) > 0
    cost = np.asarray(maps.cell_costs(maps.read_costmap(path).layer, 6.0))
    want = jaxplan.astar(np.isinf(cost), (12, 3), (12, 28), cost=cost)
    assert f"cost={float(want.cost):.6f}" in out
    rc = main(["plan", path, "--start", "12", "3", "--goal", "12", "28", "--costs", "--planner", "dwa",
               "--cost-rule", "entered"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "'mean' rule" in err


def test_cli_plan_bad_costmap(tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("image: missing.pgm\nresolution: 0.05\norigin: [0, 0, 0]\nmode: raw\n")
    rc = main(["plan", str(bad), "--start", "0", "0", "--goal", "1", "1", "--costs"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "missing.pgm" in err[0]
    npy = tmp_path / "c.npy"
    np.save(npy, np.array([[0.0, -1.0]], np.float32))
    rc = main(["plan", str(npy), "--start", "0", "0", "--goal", "0", "1", "--costs"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "cost layer" in err[0]
