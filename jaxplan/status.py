"""Status codes shared by every planner in jaxplan.

Every result NamedTuple carries a ``status`` field holding one of these integer codes
(``int32`` inside jitted code, so they batch like any other array). A planner never returns
a partial path silently: if it did not reach the goal, the status says why.
"""

from __future__ import annotations

import enum

import numpy as np
from jaxtyping import ArrayLike


class Status(enum.IntEnum):
    """Outcome of a search or a rollout (stored as ``int32``)."""

    OK = 0  # goal reached (search: path found; rollout: robot within tolerance of the goal)
    NO_PATH = 1  # search: the goal is not reachable from the start
    INVALID_INPUT = 2  # start or goal outside the map / on an obstacle, w outside [0, 1] or NaN
    OUT_OF_STEPS = 3  # a static loop cap (expansions, rollout steps) was hit first
    PATH_OVERFLOW = 4  # search found the goal but the path does not fit the path buffer
    COLLISION = 5  # rollout: the robot entered an obstacle cell (static or moving)
    STALLED = 6  # rollout: no progress / oscillation (a local minimum of the potential)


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
