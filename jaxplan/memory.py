"""Memory: budgets, size estimates and out-of-memory errors that say what to change.

A planning run on a large map can ask for more memory than the machine has. jaxplan reports
that as :class:`MemoryBudgetError` (a :class:`MemoryError`), never as "no path" and never
as a silent kill:

* before any work, when the estimate of a run (:func:`plan_bytes`) exceeds the budget
  (``memory=`` of :func:`jaxplan.planner.plan_one`, ``jaxplan plan --memory``; by default
  the memory the operating system reports available);
* during the work, when XLA fails to allocate (``RESOURCE_EXHAUSTED``) or NumPy raises
  :class:`MemoryError` (:func:`named_oom`).

The message names the size asked for, the budget, and the option that changes it. The
command line exits with status 5 on it (``jaxplan plan --help``).
"""

from __future__ import annotations

import contextlib
import functools
import os
import re

import jax

__all__ = [
    "MemoryBudgetError",
    "available_bytes",
    "check_budget",
    "format_size",
    "named_oom",
    "oom_named",
    "parse_size",
    "plan_bytes",
]

_UNITS = {"": 1, "b": 1, "k": 2**10, "m": 2**20, "g": 2**30, "t": 2**40}


class MemoryBudgetError(MemoryError):
    """A run that does not fit in memory.

    Attributes:
        what: the work that was refused or failed (e.g. ``"hybrid plan on 4096 x 4096"``).
        need: the bytes it needs (the estimate, or the allocation XLA refused), or ``None``.
        budget: the budget in bytes, or ``None`` when the allocation itself failed.
        hint: what to change (an option or an argument).
    """

    def __init__(self, what: str, need: int | None, budget: int | None, hint: str):
        self.what, self.need, self.budget, self.hint = what, need, budget, hint
        size = "" if need is None else f" needs about {format_size(need)}"
        if budget is None:
            msg = f"out of memory: {what}{size} and the allocation failed; {hint}"
        else:
            msg = f"out of memory: {what}{size}, above the budget of {format_size(budget)}; {hint}"
        super().__init__(msg)


def format_size(n: int | float) -> str:
    """Bytes as a short human size: ``format_size(3 * 2**30) == '3.0 GiB'``."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB"):
        if abs(n) < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


def parse_size(text: str | int) -> int:
    """A size in bytes from ``"2G"``, ``"512MiB"``, ``"1.5g"`` or an integer of bytes.

    >>> parse_size("2G"), parse_size("512MiB"), parse_size(1000)
    (2147483648, 536870912, 1000)
    """
    if isinstance(text, int):
        value = text
    else:
        m = re.fullmatch(r"\s*([0-9]*\.?[0-9]+)\s*([kmgtKMGT]?)(?:i?[bB])?\s*", str(text))
        if m is None:
            raise ValueError(
                f"a memory size is a number with an optional unit K, M, G or T (e.g. 2G), got {text!r}"
            )
        value = int(float(m.group(1)) * _UNITS[m.group(2).lower()])
    if value <= 0:
        raise ValueError(f"a memory size must be positive, got {text!r}")
    return value


def available_bytes() -> int:
    """The memory available to a new allocation: ``MemAvailable`` of ``/proc/meminfo``
    where there is one, else the physical memory (``os.sysconf``), else 8 GiB."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES"))
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


# Bytes per map cell and fixed costs of one jaxplan plan run, from the peak RSS of the
# command on a CPU (the dated benchmark page "Large maps" of the documentation, 256 to 4096
# cells a side, first runs, which compile): the libraries and the compiler are the base
# (190-450 MiB measured), each planner's buffers the slope (hybrid 36, astar 16, apf 13 bytes
# per cell measured). The estimate stays above every measurement.
_BASE = 600 * 2**20
_PER_CELL = {"astar": 20, "apf": 20, "hybrid": 44, "replan": 48, "dwa": 24}
_PER_STEP = 48  # the recorded rollout and its metrics, per rollout step
_PER_PATH = 64  # the path and trajectory buffers, per path cell


def plan_bytes(shape: tuple[int, int], planner: str, *, max_path: int, max_steps: int = 0) -> int:
    """An estimate of the peak memory of one :func:`jaxplan.planner.plan_one` run.

    Args:
        shape: the map's ``(H, W)``.
        planner: ``"astar"``, ``"apf"``, ``"hybrid"``, ``"replan"`` or ``"dwa"``.
        max_path: the path buffer (cells).
        max_steps: the rollout cap (apf, hybrid, replan, dwa).

    Returns:
        Bytes.
    """
    cells = int(shape[0]) * int(shape[1])
    return _BASE + _PER_CELL[planner] * cells + _PER_PATH * int(max_path) + _PER_STEP * int(max_steps)


def check_budget(what: str, need: int, budget: int | None, hint: str) -> None:
    """Raise :class:`MemoryBudgetError` if ``need`` bytes exceed ``budget`` (``None``:
    :func:`available_bytes`).

    Args:
        what: the work, for the message.
        need: its estimated bytes.
        budget: the budget in bytes, or ``None``.
        hint: what to change, for the message.
    """
    budget = available_bytes() if budget is None else int(budget)
    if need > budget:
        raise MemoryBudgetError(what, need, budget, hint)


_RUNTIME_ERROR = getattr(jax.errors, "JaxRuntimeError", RuntimeError)
_BYTES = re.compile(r"allocating (\d+) bytes")


@contextlib.contextmanager
def named_oom(what: str, hint: str):
    """Turn an allocation failure inside the block into :class:`MemoryBudgetError`.

    XLA's ``RESOURCE_EXHAUSTED`` (the size it asked for is read from its message) and
    NumPy's :class:`MemoryError` become one error naming ``what`` and ``hint``; every other
    error passes through unchanged.

    Args:
        what: the work, for the message.
        hint: what to change, for the message.
    """
    try:
        yield
    except MemoryBudgetError:
        raise
    except MemoryError:
        raise MemoryBudgetError(what, None, None, hint) from None
    except _RUNTIME_ERROR as e:
        text = str(e)
        if "RESOURCE_EXHAUSTED" not in text:
            raise
        m = _BYTES.search(text)
        raise MemoryBudgetError(what, int(m.group(1)) if m else None, None, hint) from None


def oom_named(what: str, hint: str):
    """Decorator: the function runs inside :func:`named_oom` ``(what, hint)``.

    Args:
        what: the work, for the message.
        hint: what to change, for the message.
    """

    def wrap(f):
        @functools.wraps(f)
        def run(*args, **kwargs):
            with named_oom(what, hint):
                return f(*args, **kwargs)

        return run

    return wrap
