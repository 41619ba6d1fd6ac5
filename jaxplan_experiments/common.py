"""What the experiment modules share: timing, the paper's numbers, figure styling, where
outputs go."""

from __future__ import annotations

import pathlib
import time

import jax

#: The paper's own numbers (its Tables 1, 2 and 4), printed beside ours.
PAPER_TABLE1 = [("no", 95, 0.1921), ("yes", 84, 0.1563)]
PAPER_TABLE2 = [(0.0, 80, 22, 0.2425), (0.5, 84, 22, 0.2705), (0.75, 207, 19, 0.9437), (1.0, 351, 19, 2.5598)]
PAPER_TABLE4 = [("Algorithm in this paper", 33.8398, 27.9249), ("Ref. [34] algorithm", 107.0641, 28.6325)]

#: Legend placement of the two-panel figures (below the panels).
LEGEND = dict(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=3, frameon=False)

#: Help text of the ``--out`` option of ``jaxplan figures`` and ``jaxplan demo``.
OUT_HELP = (
    "output folder; default ./figures of the current directory, but required inside the repository"
    " checkout (whose figures/ holds the committed figures: pass --out figures to rewrite them)"
)


def median_time(call, repeats: int, warmup=None, *, name: str | None = None) -> tuple[float, list[float]]:
    """``(median seconds, all times)`` of ``repeats`` calls of ``call()`` after one warm-up
    call (``warmup()`` if given, else ``call()``; it compiles on first use). ``call`` must
    block until its results are ready. :func:`jaxplan_experiments.timing.measure` times it
    (under an active ``timing.Suite`` the measurement joins it, as ``name``)."""
    from jaxplan_experiments import timing

    m = timing.measure(call, name=name, repeats=repeats, warmup=warmup)
    return m.median, m.values


SHOW_TIMES = [False]
"""Whether the demo's tables carry this machine's timings (``jaxplan demo --times``); off, the
committed ``figures/tables.md`` is the same on every run."""


def clock(seconds: float, scale: float = 1e3, digits: int = 3) -> str:
    """``seconds * scale`` with ``digits`` decimals, or ``-`` when the timings are left out."""
    return f"{seconds * scale:.{digits}f}" if SHOW_TIMES[0] else "-"


def timed(fn, *args, repeats: int = 7):
    """``(result, median seconds, first-call seconds)`` of a jitted ``fn`` on ``args``.

    The first call includes compilation (or hits the jit cache); the median is over
    ``repeats`` later calls, each wrapped in ``block_until_ready``, made only when the
    timings are shown (:data:`SHOW_TIMES`; else the median is NaN).
    """
    t0 = time.perf_counter()
    out = jax.block_until_ready(fn(*args))
    t_first = time.perf_counter() - t0
    if not SHOW_TIMES[0]:
        return out, float("nan"), t_first
    med, _ = median_time(lambda: jax.block_until_ready(fn(*args)), repeats, warmup=lambda: None)
    return out, med, t_first


def checkout_root() -> pathlib.Path | None:
    """The repository checkout this package is imported from, or ``None`` (an installed copy)."""
    root = pathlib.Path(__file__).resolve().parent.parent
    return root if (root / "pyproject.toml").is_file() and (root / "figures").is_dir() else None


def output_dir(out: str | None, prog: str, cwd=None) -> str:
    """``out`` if given; else ``figures`` in the current directory when that is not inside
    the checkout. Raises ``ValueError`` inside the checkout (nothing is written there unless
    asked)."""
    if out is not None:
        return out
    here = pathlib.Path.cwd() if cwd is None else pathlib.Path(cwd)
    here = here.resolve()
    root = checkout_root()
    if root is not None and (here == root or root in here.parents):
        raise ValueError(
            f"{prog}: inside the repository checkout ({root}) give --out: --out figures rewrites the"
            " committed figures, another folder keeps them"
        )
    return "figures"
