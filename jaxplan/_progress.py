"""The progress bar of long runs: the notebook widget where a Jupyter kernel has ipywidgets,
else tqdm's text bar (never ``tqdm.auto``'s "IProgress not found" warning)."""

from __future__ import annotations

import functools
import importlib.util
import sys


@functools.cache
def _in_notebook_with_widgets() -> bool:
    shell = sys.modules.get("IPython")
    if shell is None:
        return False
    try:
        ip = shell.get_ipython()
    except AttributeError:
        return False
    if ip is None or "IPKernelApp" not in getattr(ip, "config", {}):
        return False
    return importlib.util.find_spec("ipywidgets") is not None


def bar(*args, **kwargs):
    """A ``tqdm`` bar (same arguments), drawn as a widget in a notebook that can show one."""
    if _in_notebook_with_widgets():
        from tqdm.notebook import tqdm
    else:
        from tqdm import tqdm
    return tqdm(*args, **kwargs)
