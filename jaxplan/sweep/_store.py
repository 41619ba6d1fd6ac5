"""A sweep folder: the chunk files (written by atomic rename), the manifest with the spec, the
versions and the kernels that ran, and reading it back: :func:`load_results`,
:func:`load_frame`, :func:`write_csv` (streamed chunk by chunk, each row with its provenance)."""

from __future__ import annotations

import csv
import json
import os
import time
from typing import TYPE_CHECKING

import jax
import numpy as np

from jaxplan.status import Status
from jaxplan.sweep._records import (
    failed_records,
)
from jaxplan.sweep._spec import SweepSpec

if TYPE_CHECKING:
    import pandas


def _write_atomic(path: str, arrays: dict) -> None:
    tmp = path + ".tmp.npz"
    np.savez(tmp, **arrays)
    os.replace(tmp, path)


def chunk_path(out_dir: str, i: int) -> str:
    return os.path.join(out_dir, f"chunk_{i:05d}.npz")


def _manifest(spec: SweepSpec, chunk: int) -> dict:
    return {
        "spec": spec.to_json(),
        "chunk_maps": chunk,
        "n_chunks": -(-spec.n_maps // chunk),
        "combos": spec.combos(),
        "jax": jax.__version__,
        "jaxplan": _jaxplan_version(),
        "backend": jax.default_backend(),
        "devices": [str(d) for d in jax.local_devices()],
        "kernels": _kernels(spec),
    }


def _kernels(spec: SweepSpec) -> dict:
    """Which implementation ran each stage (``"native"`` or ``"jax"``): the static ``backend``
    option (default ``"auto"``) as resolved on this machine (:func:`jaxplan.backend.resolve`;
    both give the same rows bit for bit, a row still says which one computed it)."""
    from jaxplan import backend

    want = (spec.static or {}).get("backend", "auto")
    out = {"search": backend.resolve(want, "A*")}
    if spec.kind != "astar":
        out["rollouts"] = backend.resolve(want, "APF")
    return out


def _jaxplan_version() -> str:
    from jaxplan import __version__

    return __version__


PROVENANCE = ("kind", "generator", "generator_params", "size", "density", "seed", "jax", "jaxplan", "kernels")
"""Columns every CSV row carries before its parameters: where the row's map came from and what
computed it (``map_index`` i is the map of ``fold_in(key(seed), i)`` of the generator)."""


def provenance(manifest: dict) -> dict:
    """The :data:`PROVENANCE` values of a sweep folder's manifest (JSON for the generator's
    parameters; ``"unknown"`` for versions a manifest written before they were recorded lacks).

    Args:
        manifest: the manifest (:func:`jaxplan.sweep.read_manifest`): its ``spec`` and,
            where recorded, ``jax``, ``jaxplan`` and ``kernels``.

    Returns:
        Column -> value for ``kind``, ``generator`` (``"clutter"`` when absent),
        ``generator_params`` (sorted-key JSON), ``size``, ``density``, ``seed``, ``jax``,
        ``jaxplan`` and ``kernels`` (``"kernel=impl;..."`` sorted by kernel), in that order.

    Raises:
        KeyError: the manifest has no ``spec``, or its spec lacks ``kind``, ``size``,
            ``density`` or ``seed``.
    """
    spec = manifest["spec"]
    return {
        "kind": spec["kind"],
        "generator": spec.get("generator", "clutter"),
        "generator_params": json.dumps(spec.get("generator_params", {}), sort_keys=True),
        "size": spec["size"],
        "density": spec["density"],
        "seed": spec["seed"],
        "jax": manifest.get("jax", "unknown"),
        "jaxplan": manifest.get("jaxplan", "unknown"),
        "kernels": ";".join(f"{k}={v}" for k, v in sorted(manifest["kernels"].items()))
        if "kernels" in manifest
        else "unknown",
    }


def _open_folder(spec: SweepSpec, out_dir: str):
    """The manifest of ``out_dir`` if it holds this sweep (None if new); raises if another."""
    path = os.path.join(out_dir, "manifest.json")
    if not os.path.exists(path):
        return None
    with open(path) as fh:
        old = json.load(fh)
    if SweepSpec(**old["spec"]).to_json() != spec.to_json():  # fields added later take defaults
        raise ValueError(f"{out_dir} holds a different sweep ({old['spec']}); use another --out")
    return old


def _await_manifest(spec: SweepSpec, out_dir: str, wait: float) -> dict:
    """The manifest of ``out_dir`` once process 0 has written it (at most ``wait`` seconds)."""
    deadline = time.monotonic() + wait
    while (old := _open_folder(spec, out_dir)) is None:
        if time.monotonic() > deadline:
            raise TimeoutError(
                f"no manifest.json in {out_dir} after {wait:g} s: process 0 plans the sweep and writes "
                "it first; is process 0 running, with the same --out?"
            )
        time.sleep(0.2)
    return old


def _write_atomic_json(path: str, obj) -> None:
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(obj, fh, indent=1)
    os.replace(tmp, path)


def _chunk_files(out_dir: str) -> list[str]:
    return sorted(
        f for f in os.listdir(out_dir) if f.startswith("chunk_") and f.endswith(".npz") and ".tmp" not in f
    )


def read_manifest(out_dir: str) -> dict:
    """The ``manifest.json`` of a sweep folder.

    Args:
        out_dir: the sweep folder.

    Returns:
        The manifest: the spec, the parameter combinations, the chunk size and count, the
        versions and kernels.

    Raises:
        FileNotFoundError: the folder holds no manifest (not a sweep folder).
    """
    path = os.path.join(out_dir, "manifest.json")
    if not os.path.exists(path):
        raise FileNotFoundError(f"{out_dir} has no manifest.json: not a sweep folder")
    with open(path) as fh:
        return json.load(fh)


def load_results(out_dir: str) -> dict:
    """All finished chunks of a sweep folder, concatenated along the map axis.

    Args:
        out_dir: the sweep folder.

    Returns:
        A dict: every metric as ``(n, C)`` for the ``n`` maps done and ``C`` combinations,
        ``map_index`` ``(n,)``, ``combos`` (the list of parameter dicts), ``spec``,
        ``manifest``, ``complete`` (all chunks present), ``missing`` (indices of absent
        chunks) and ``failed`` (those of them recorded as failed, :func:`failed_chunks`).
    """
    manifest = read_manifest(out_dir)
    spec = SweepSpec(**manifest["spec"])
    n_chunks = manifest["n_chunks"]
    files = _chunk_files(out_dir)
    present = {int(f[6:11]) for f in files}
    missing = [i for i in range(n_chunks) if i not in present]
    parts = [dict(np.load(os.path.join(out_dir, f))) for f in files]
    out: dict = {
        "combos": manifest["combos"],
        "spec": spec,
        "manifest": manifest,
        "complete": not missing,
        "missing": missing,
        "failed": sorted(failed_records(out_dir)),
    }
    if parts:
        for k in parts[0]:
            if k == "wall_s":
                out[k] = np.array([p[k] for p in parts])
            else:
                out[k] = np.concatenate([p[k] for p in parts])
    return out


#: per-map arrays of a chunk that are not metrics (``start`` / ``goal`` are ``(maps, 2)``,
#: which a sweep of two combinations would otherwise take for a metric)
PER_MAP = ("map_index", "start", "goal", "placed", "wall_s")


def metric_names(part: dict, n_combos: int) -> list[str]:
    """The metrics of a chunk (or of :func:`load_results`): its ``(maps, combinations)`` arrays."""
    return [
        k
        for k, v in part.items()
        if k not in PER_MAP and isinstance(v, np.ndarray) and v.ndim == 2 and v.shape[1] == n_combos
    ]


def write_csv(source: str | os.PathLike | dict, path: str) -> int:
    """Long-format CSV, one row per (map, parameter combination).

    Each row holds the :data:`PROVENANCE` columns (kind, generator and its parameters, size,
    density, seed, jax and jaxplan versions, the kernels that ran: native or jax),
    ``map_index``, the combination's parameters and the metrics, so a row read alone says
    how to regenerate its map and rerun it.

    Args:
        source: a sweep folder (streamed chunk by chunk, memory bounded) or a dict from
            :func:`load_results`.
        path: the CSV file to write.

    Returns:
        The number of rows written.
    """
    if isinstance(source, (str, os.PathLike)):
        manifest = read_manifest(str(source))
        parts = (dict(np.load(os.path.join(source, f))) for f in _chunk_files(str(source)))
    else:
        manifest = source["manifest"]
        parts = iter([source])
    combos = manifest["combos"]
    const = list(provenance(manifest).values())
    names = list(combos[0]) if combos else []
    rows = 0
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        header = None
        for part in parts:
            metrics = metric_names(part, len(combos))
            if header is None:
                header = metrics
                wr.writerow([*PROVENANCE, "map_index", *names, *_with_status_names(metrics)])
            for i, mi in enumerate(part.get("map_index", [])):
                for j, c in enumerate(combos):
                    values = []
                    for m in header:
                        v = part[m][i, j].item()
                        values += [v, _STATUS_NAMES[v]] if _is_status(m) else [v]
                    wr.writerow([*const, int(mi), *[c[n] for n in names], *values])
                    rows += 1
    return rows


_STATUS_NAMES = tuple(s.name for s in sorted(Status))  # by code: the codes are 0, 1, ...


def _is_status(metric: str) -> bool:
    """``status``, ``rollout_status``, ``search_status``: codes that get a name column."""
    return metric == "status" or metric.endswith("_status")


def _with_status_names(metrics: list[str]) -> list[str]:
    """The metric columns with ``<status>_name`` after each status code column."""
    out = []
    for m in metrics:
        out += [m, f"{m}_name"] if _is_status(m) else [m]
    return out


def load_frame(out_dir: str) -> pandas.DataFrame:
    """A sweep folder as a pandas DataFrame (the ``analysis`` extra:
    ``pip install "jaxplan[analysis]"``).

    Args:
        out_dir: the sweep folder.

    Returns:
        One row per (map, combination), the columns of :func:`write_csv`.
    """
    from jaxplan._optional import require

    pd = require("pandas", "sweep tables as DataFrames")
    res = load_results(str(out_dir))
    manifest, combos = res["manifest"], res["combos"]
    n = len(res.get("map_index", []))
    cols: dict = {k: np.repeat(v, n * len(combos)) for k, v in provenance(manifest).items()}
    cols["map_index"] = np.repeat(np.asarray(res.get("map_index", []), np.int64), len(combos))
    for name in combos[0] if combos else []:
        cols[name] = np.tile(np.array([c[name] for c in combos]), n)
    for k in metric_names(res, len(combos)):
        cols[k] = res[k].reshape(-1)
        if _is_status(k):  # the code's name, as a categorical of every status
            cols[f"{k}_name"] = pd.Categorical.from_codes(cols[k], categories=_STATUS_NAMES)
    return pd.DataFrame(cols)


__all__ = [
    "PER_MAP",
    "PROVENANCE",
    "chunk_path",
    "load_frame",
    "load_results",
    "metric_names",
    "provenance",
    "read_manifest",
    "write_csv",
]
