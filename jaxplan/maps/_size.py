"""The size limits every map reader applies before it reads a map's cells.

A reader learns the map's shape from the file's header (the ``.npy`` header, the image's
header, the ``.map`` header lines) and calls :func:`check_size` before reading the data:
a map of more than :data:`MAX_CELLS` cells is a ``ValueError`` (invalid input: ``jaxplan
plan`` exits 2), and one whose reading would need more memory than the budget is a
:class:`jaxplan.memory.MemoryBudgetError` (exit 5), both naming the file. A ``MemoryError``
while the data is read (an address-space limit lower than the memory the system reports)
becomes the same :class:`~jaxplan.memory.MemoryBudgetError` (:func:`reading`).
"""

from __future__ import annotations

import contextlib

from jaxplan.memory import check_budget, named_oom

MAX_CELLS = 1 << 26
"""The largest map a reader accepts (cells), against files that declare absurd sizes."""

HINT = "use a smaller or coarser map, or raise the budget (--memory / memory=)"


def check_size(name: str, shape: tuple[int, ...], bytes_per_cell: float, memory: int | None) -> None:
    """Refuse a map too large to read, before reading it.

    Args:
        name: the file, for the messages.
        shape: the map's shape as its header declares it.
        bytes_per_cell: the reader's peak bytes per cell (the data as stored plus the
            reader's copies of it).
        memory: the budget in bytes, or ``None`` for what the system reports available.

    Raises:
        ValueError: more than :data:`MAX_CELLS` cells.
        jaxplan.memory.MemoryBudgetError: the reading would not fit in the budget.
    """
    cells = 1
    for n in shape:
        cells *= int(n)
    dims = " x ".join(str(int(n)) for n in shape)
    if cells > MAX_CELLS:
        raise ValueError(f"{name}: {dims} is more than {MAX_CELLS} cells")
    check_budget(f"reading {name} ({dims} cells)", int(cells * bytes_per_cell), memory, HINT)


@contextlib.contextmanager
def reading(name: str):
    """The block reads ``name``'s data: a ``MemoryError`` in it is a
    :class:`~jaxplan.memory.MemoryBudgetError` naming the file."""
    with named_oom(f"reading {name}", HINT):
        yield


__all__ = ["HINT", "MAX_CELLS", "check_size", "reading"]
