"""A fuzz case: one kernel, its static options, its input arrays; saved as one ``.npz``.

Arrays whose name starts with ``table_`` are shared by the lanes (the rollout engine's map
and trajectory tables, a map every lane searches); every other array has the lanes on its
leading axis, so :func:`take` can cut a case down to some of its lanes.
"""

from __future__ import annotations

import json
from typing import NamedTuple

import numpy as np


class Case(NamedTuple):
    kernel: str  # a name of fuzz.kernels.KERNELS
    config: dict  # the kernel's static options (JSON values)
    arrays: dict  # name -> np.ndarray: the inputs (lanes first, except table_*)
    note: str = ""  # how the lanes were drawn (generators, cell kinds), for the report


def lanes(case: Case) -> int:
    """The number of lanes (problems) of ``case``."""
    for name, a in case.arrays.items():
        if not name.startswith("table_"):
            return int(a.shape[0])
    return 1


def take(case: Case, idx) -> Case:
    """``case`` with only the lanes ``idx``."""
    idx = np.asarray(idx, np.int64)
    arrays = {k: (v if k.startswith("table_") else v[idx]) for k, v in case.arrays.items()}
    return case._replace(arrays=arrays, note=f"{case.note} lanes {idx.tolist()}")


def save(case: Case, path) -> str:
    """Write ``case`` to ``path`` (``.npz``); returns the path."""
    meta = json.dumps({"kernel": case.kernel, "config": case.config, "note": case.note})
    np.savez(path, __meta__=np.array(meta), **case.arrays)
    return str(path)


def load(path) -> Case:
    """The case saved in ``path``."""
    with np.load(path, allow_pickle=False) as f:
        meta = json.loads(str(f["__meta__"]))
        arrays = {k: f[k] for k in f.files if k != "__meta__"}
    return Case(meta["kernel"], meta["config"], arrays, meta.get("note", ""))
