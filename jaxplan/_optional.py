"""Optional dependencies: the extras that parts of jaxplan need, imported where they are used.

``import jaxplan`` needs only jax, numpy, optax, jaxtyping and tqdm. Plotting needs matplotlib
(``jaxplan[plot]``), image and ROS maps need Pillow and PyYAML (``jaxplan[io]``), sweep
tables as DataFrames need pandas (``jaxplan[analysis]``); ``jaxplan[all]`` brings all three.
"""

from __future__ import annotations

import importlib

#: importable module -> (distribution to install, extra that brings it)
EXTRAS = {
    "matplotlib": ("matplotlib", "plot"),
    "PIL": ("Pillow", "io"),
    "yaml": ("PyYAML", "io"),
    "pandas": ("pandas", "analysis"),
}


class MissingExtraError(ModuleNotFoundError):
    """An optional dependency is not installed; the message names the extra to install."""


def require(module: str, what: str):
    """Import ``module`` (e.g. ``"matplotlib.pyplot"``) for ``what`` (e.g. ``"PNG maps"``).

    Raises :class:`MissingExtraError` with the pip command when its top-level package is
    missing (any other import error propagates unchanged).

    >>> require("numpy", "arrays").__name__
    'numpy'
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        top = module.split(".")[0]
        if (e.name or "").split(".")[0] != top or top not in EXTRAS:
            raise
        dist, extra = EXTRAS[top]
        raise MissingExtraError(
            f"{what} need {dist}, which is not installed: pip install 'jaxplan[{extra}]'", name=top
        ) from None
