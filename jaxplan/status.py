"""Status codes shared by every planner in jaxplan.

Every result NamedTuple carries a ``status`` field holding one of these integer codes
(``int32`` inside jitted code, so they batch like any other array). A planner never returns
a partial path silently: if it did not reach the goal, the status says why.
"""

from __future__ import annotations

import enum

import numpy as np
from jaxtyping import ArrayLike

from jaxplan.native import layout

#: Outcome of a search or a rollout (stored as ``int32``). The codes are defined once, in
#: :data:`jaxplan.native.layout.STATUS`, which the native kernels' header is generated from.
Status = enum.IntEnum("Status", [(name, code) for name, code, _ in layout.STATUS], module=__name__)
Status.__doc__ = "Outcome of a search or a rollout (stored as ``int32``):\n\n" + "\n".join(
    f"* ``{name} = {code}``: {what}" for name, code, what in layout.STATUS
)


def status_name(code: ArrayLike) -> str:
    """Readable name of a status code.

    Args:
        code: one status code: an int or a 0-d array (a result's ``status`` field).

    Returns:
        The :class:`Status` member's name, e.g. ``"OK"``.

    >>> status_name(6)
    'STALLED'
    """
    return Status(int(np.asarray(code))).name


def status_counts(codes: ArrayLike) -> dict[str, int]:
    """Histogram of a batch of status codes, keyed by name.

    Args:
        codes: status codes of any shape (a batched result's ``status``, e.g. ``(B,)`` or
            ``(B, K)``).

    Returns:
        ``{name: count}`` for the codes that occur, in code order.

    >>> status_counts([0, 0, 6, 1])
    {'OK': 2, 'NO_PATH': 1, 'STALLED': 1}
    """
    codes = np.asarray(codes).ravel()
    return {Status(int(c)).name: int((codes == c).sum()) for c in np.unique(codes)}
