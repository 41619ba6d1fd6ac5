"""Parameter sweeps over thousands of random maps: chunked, resumable, sharded.

A sweep is the cartesian product of a set of random problems (``n_maps`` maps of one size
and density, each with a free start and goal, drawn from ``jax.random.fold_in(key(seed), i)``
so any map can be regenerated alone) and a grid of parameter values. Each chunk of maps runs
as one ``jit(vmap(vmap(kind)))`` call over maps x parameter combinations, so changing the
values never recompiles. Results are written chunk by chunk as ``chunk_XXXXX.npz`` (atomic
rename) under the output folder, with a ``manifest.json`` holding the spec, the versions
and the root seed; rerunning the same command skips finished chunks, so an interrupted run
loses at most the chunk in flight. With several devices the map axis of a chunk is sharded
with ``jax.sharding`` (``Mesh`` + ``NamedSharding``); with several processes
(``jax.distributed``) each process takes the chunks ``i % process_count == process_index``
and writes its own files.
"""

from __future__ import annotations

import csv
import itertools
import json
import os
import time
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxplan.maps.generators import random_problem
from jaxplan.sweep.kinds import KINDS, get_kind


class SweepSpec(NamedTuple):
    """What a sweep runs (all plain Python values, saved in the manifest)."""

    kind: str  # a key of jaxplan.sweep.kinds.KINDS ("astar", "hybrid", "apf")
    n_maps: int  # number of random problems
    size: int  # maps are size x size
    density: float  # obstacle probability per cell
    seed: int  # root seed; map i uses fold_in(key(seed), i)
    params: dict  # parameter name -> list of values (cartesian product)
    chunk: int = 256  # maps per chunk (one compiled call per chunk)
    static: dict = {}  # static options of the kind (heuristic, diagonal, preprocess, ...)

    def combos(self) -> list[dict]:
        names = sorted(self.params)
        return [dict(zip(names, vals)) for vals in itertools.product(*(self.params[n] for n in names))]

    def n_chunks(self) -> int:
        return (self.n_maps + self.chunk - 1) // self.chunk

    def to_json(self) -> dict:
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in self._asdict().items()}


def problems_for(spec: SweepSpec, indices: np.ndarray):
    """The random problems with the given map indices: ``occ (n, S, S)``, ``start``, ``goal``."""
    root = jax.random.key(spec.seed)
    keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(jnp.asarray(indices, jnp.uint32))
    shape = (spec.size, spec.size)
    return jax.vmap(lambda k: random_problem(k, shape, spec.density))(keys)


def _chunk_fn(spec: SweepSpec):
    kind = get_kind(spec.kind)
    static = dict(spec.static)

    def one(occ, start, goal, params):
        return kind(occ, start, goal, params, **static)

    over_params = jax.vmap(one, in_axes=(None, None, None, 0))
    return jax.jit(jax.vmap(over_params, in_axes=(0, 0, 0, None)))


def _param_arrays(spec: SweepSpec) -> dict:
    combos = spec.combos()
    return {n: jnp.asarray([c[n] for c in combos], jnp.float32) for n in sorted(spec.params)}


def _shard(x, mesh):
    from jax.sharding import NamedSharding
    from jax.sharding import PartitionSpec as P

    spec = P("maps", *([None] * (x.ndim - 1)))
    return jax.device_put(x, NamedSharding(mesh, spec))


def _write_atomic(path: str, arrays: dict) -> None:
    tmp = path + ".tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def run_sweep(spec: SweepSpec, out_dir: str, *, progress: bool = True, max_chunks: int | None = None) -> dict:
    """Run (or resume) a sweep; returns :func:`load_results` of the folder.

    ``max_chunks`` stops after that many new chunks (for tests of interruption).
    """
    from tqdm.auto import tqdm

    if spec.kind not in KINDS:
        raise ValueError(f"kind must be one of {sorted(KINDS)}, got {spec.kind!r}")
    if spec.n_maps < 1 or spec.chunk < 1 or spec.size < 2:
        raise ValueError(
            f"n_maps, chunk must be >= 1 and size >= 2, got {spec.n_maps}, {spec.chunk}, {spec.size}"
        )
    if not spec.params:
        raise ValueError("params must name at least one swept parameter")
    os.makedirs(out_dir, exist_ok=True)
    manifest_path = os.path.join(out_dir, "manifest.json")
    manifest = {
        "spec": spec.to_json(),
        "combos": spec.combos(),
        "jax": jax.__version__,
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.devices()],
    }
    if os.path.exists(manifest_path):
        with open(manifest_path) as fh:
            old = json.load(fh)
        if old["spec"] != manifest["spec"]:
            raise ValueError(f"{out_dir} holds a different sweep ({old['spec']}); use another --out")
    elif jax.process_index() == 0:
        with open(manifest_path, "w") as fh:
            json.dump(manifest, fh, indent=1)

    fn = _chunk_fn(spec)
    params = _param_arrays(spec)
    n_dev = jax.local_device_count()
    mesh = None
    if n_dev > 1:
        from jax.sharding import Mesh

        mesh = Mesh(np.array(jax.devices()), ("maps",))
    mine = [i for i in range(spec.n_chunks()) if i % jax.process_count() == jax.process_index()]
    todo = [i for i in mine if not os.path.exists(_chunk_path(out_dir, i))]
    n_done = len(mine) - len(todo)
    if max_chunks is not None:
        todo = todo[:max_chunks]
    bar = tqdm(total=len(mine), initial=n_done, disable=not progress, desc=f"sweep {spec.kind}", unit="chunk")
    try:
        for ci in todo:
            t0 = time.perf_counter()
            lo = ci * spec.chunk
            hi = min(lo + spec.chunk, spec.n_maps)
            # every chunk is padded to the full chunk size (one compiled shape), and to a
            # multiple of the device count when sharding
            n_pad = spec.chunk + (-spec.chunk) % n_dev
            idx = np.arange(lo, lo + n_pad) % spec.n_maps
            occ, start, goal = problems_for(spec, idx)
            if mesh is not None:
                occ, start, goal = (_shard(x, mesh) for x in (occ, start, goal))
            out = jax.block_until_ready(fn(occ, start, goal, params))
            arrays = {k: np.asarray(v)[: hi - lo] for k, v in out.items()}
            arrays["map_index"] = np.arange(lo, hi)
            arrays["start"] = np.asarray(start)[: hi - lo]
            arrays["goal"] = np.asarray(goal)[: hi - lo]
            arrays["wall_s"] = np.float64(time.perf_counter() - t0)
            _write_atomic(_chunk_path(out_dir, ci), arrays)
            bar.update(1)
    except KeyboardInterrupt:
        bar.close()
        print(f"\ninterrupted: finished chunks are kept in {out_dir}; rerun the same command to resume")
        raise
    bar.close()
    return load_results(out_dir)


def _chunk_path(out_dir: str, i: int) -> str:
    return os.path.join(out_dir, f"chunk_{i:05d}.npz")


def load_results(out_dir: str) -> dict:
    """All finished chunks of a sweep folder, concatenated along the map axis.

    Returns a dict: every metric as ``(n_done_maps, n_combos)``, ``map_index (n,)``,
    ``combos`` (list of parameter dicts), ``spec`` and ``complete`` (all chunks present).
    """
    with open(os.path.join(out_dir, "manifest.json")) as fh:
        manifest = json.load(fh)
    spec = SweepSpec(**manifest["spec"])
    files = sorted(
        f for f in os.listdir(out_dir) if f.startswith("chunk_") and f.endswith(".npz") and ".tmp" not in f
    )
    parts = [dict(np.load(os.path.join(out_dir, f))) for f in files]
    out: dict = {"combos": manifest["combos"], "spec": spec, "complete": len(files) == spec.n_chunks()}
    if parts:
        for k in parts[0]:
            if k == "wall_s":
                out[k] = np.array([p[k] for p in parts])
            else:
                out[k] = np.concatenate([p[k] for p in parts])
    return out


def write_csv(results: dict, path: str) -> None:
    """Long-format CSV: one row per (map, parameter combination)."""
    combos = results["combos"]
    metrics = [
        k
        for k, v in results.items()
        if isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[1] == len(combos)
    ]
    names = sorted(combos[0]) if combos else []
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(["map_index", *names, *metrics])
        for i, mi in enumerate(results.get("map_index", [])):
            for j, c in enumerate(combos):
                wr.writerow([int(mi), *[c[n] for n in names], *[results[m][i, j].item() for m in metrics]])


__all__ = ["SweepSpec", "load_results", "problems_for", "run_sweep", "write_csv"]
