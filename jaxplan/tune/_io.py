"""``params.json``: what a tuning run writes (the gains, the settings, the run's numbers and
the versions) and reads back.
"""

from __future__ import annotations

import datetime
import json
import os
import platform

import numpy as np

from jaxplan import hybrid
from jaxplan.apf import APFParams
from jaxplan.tune._methods import TuneResult
from jaxplan.tune._settings import PLAN_FIELDS, SPLIT_OFFSETS, TuneSettings, hybrid_config


def versions() -> dict:
    """Versions of the packages a result depends on."""
    from importlib import metadata

    import jax
    import optax

    import jaxplan

    return {
        "jaxplan": jaxplan.__version__,
        "jax": jax.__version__,
        "jaxlib": metadata.version("jaxlib"),
        "optax": optax.__version__,
        "numpy": np.__version__,
        "python": platform.python_version(),
        "backend": jax.default_backend(),
    }


def params_doc(result: TuneResult, settings: TuneSettings, extra: dict | None = None) -> dict:
    """The content of ``params.json``: the tuned values keyed by the ``APFParams`` field
    names (every field: the tuned ones and those held fixed), the fixed ``HybridParams``
    search and smoothing values, the configuration, the run's numbers and the versions."""
    p = result.params
    opt_name = "adam"
    doc = {
        "planner": settings.planner,
        "params": {n: float(getattr(p, n)) for n in APFParams._fields},
        "tuned": list(settings.names()),
        "initial": {n: float(getattr(result.initial, n)) for n in settings.names()},
        "hybrid": {n: float(getattr(hybrid.default_params(), n)) for n in PLAN_FIELDS},
        "config": {
            **settings.to_json(),
            "optimizer": {
                "name": opt_name,
                "schedule": "warmup_cosine_decay",
                "lr": settings.lr,
                "warmup": settings.warmup,
                "end_lr": settings.lr * settings.end_lr,
                "clip_global_norm": settings.clip,
            },
            "apf_config": {k: v for k, v in hybrid_config(settings).apf._asdict().items()},
            "rho0_range": [settings.rho0_min, hybrid_config(settings).apf.rho0_max],
            "map_seeds": {
                split: f"maps {off} + i of the sweep runner's draw, fold_in(key({settings.seed}), {off} + i)"
                for split, off in SPLIT_OFFSETS.items()
            }
            | {"minibatches": f"fold_in(fold_in(key({settings.seed}), 2**31), step)"},
        },
        "result": {
            "best_step": result.best_step,
            "steps_run": result.steps_run,
            "stopped_early": result.stopped_early,
            "val_rate": result.history["val_rate"][result.history["eval_step"].index(result.best_step)],
            "n_train": result.n_train,
            "n_val": result.n_val,
            "rollouts": result.rollouts,
            "skipped_steps": result.skipped,
            "wall_s": result.wall_s,
            "interrupted": result.interrupted,
        },
        "history": result.history,  # the learning curve's data
        "versions": versions(),
        "date": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
    }
    if extra:
        doc.update(extra)
    return doc


def save_params(path: str, doc: dict) -> None:
    """Write ``doc`` (from :func:`params_doc`) as JSON (atomic rename)."""
    tmp = path + ".tmp"
    with open(tmp, "w") as fh:
        json.dump(doc, fh, indent=1, default=_json_default)
        fh.write("\n")
    os.replace(tmp, path)


def _json_default(x):
    if isinstance(x, (np.integer,)):
        return int(x)
    if isinstance(x, (np.floating,)):
        return float(x)
    if isinstance(x, np.ndarray):
        return x.tolist()
    if hasattr(x, "_asdict"):
        return x._asdict()
    raise TypeError(f"not JSON serialisable: {type(x).__name__}")


def load_params(path: str) -> tuple[hybrid.HybridParams, dict]:
    """Read ``params.json``: the :class:`jaxplan.hybrid.HybridParams` it describes (its
    ``apf`` field holds the tuned gains) and the whole document (the reader of
    :func:`jaxplan.presets.load`, which also takes the shipped presets' names)."""
    from jaxplan import presets

    return presets.load(path), presets.describe(path)


def preset_doc(doc: dict, name: str, description: str) -> dict:
    """A gain preset (``jaxplan/presets/NAME.json``) from a ``params.json`` document: its
    gains, settings, numbers, versions, date and command, without the learning curve.

    Args:
      doc: the content of ``params.json`` (:func:`params_doc`).
      name: the preset's name.
      description: one sentence on what the gains were tuned on.

    Returns:
      The preset's document (:func:`jaxplan.presets.describe` reads it back).
    """
    keep = ("planner", "params", "tuned", "initial", "hybrid")
    out = {"name": name, "description": description, **{k: doc[k] for k in keep if k in doc}}
    out["provenance"] = {
        "command": doc.get("command"),
        "date": doc.get("date"),
        "seed": doc["config"]["seed"],
        "map_seeds": doc["config"]["map_seeds"],
        "config": {k: v for k, v in doc["config"].items() if k != "map_seeds"},
        "result": doc.get("result"),
        "versions": doc.get("versions"),
    }
    return out


__all__ = [
    "preset_doc",
    "load_params",
    "params_doc",
    "save_params",
]
