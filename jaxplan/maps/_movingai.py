"""MovingAI grid benchmark files (N. Sturtevant, IEEE TCIAIG 4(2), 2012): ``.map`` and ``.scen``.

* ``.map``: ``type octile``, ``height H``, ``width W``, ``map``, then H rows of W characters.
  ``.`` and ``G`` are passable; ``@``, ``O``, ``T``, ``S`` (swamp) and ``W`` (water) are
  blocked (the plain benchmark's reading). Row 0 is the top row, as in jaxplan.
* ``.scen``: ``version 1``, then one query per line, 9 tab-separated fields: bucket, map
  file, map width, map height, start x, start y, goal x, goal y, optimal length. ``x`` is
  the column, ``y`` the row: a start is ``(row, col) = (start_y, start_x)``.

Optimal lengths are printed with ``%g`` (old files: ``1``, ``3.41421``) or 8 decimals (new
ones), and were computed in float32 by the benchmark's generator: one DAO file prints
``78.8822`` for ``11 + 48 sqrt 2 = 78.88225099``, more than half a unit of the last printed
digit below it. Compare with :attr:`ScenQueries.tolerance`: half a unit of the last printed
digit (:func:`printed_tolerance`) plus :data:`RELATIVE_SLACK` (``1e-5``) times the length,
which covers a float32 sum over the path (about ``n * 2**-24`` relative for ``n`` moves).

Malformed input raises ``ValueError`` naming the file and the (1-based) line.
"""

from __future__ import annotations

import math
import os
from typing import NamedTuple

import numpy as np
from jaxtyping import ArrayLike

from jaxplan.maps._size import check_size, reading

RELATIVE_SLACK = 1e-5
"""Relative slack on top of the printed precision: the printed optima are float32 sums over the
path (the rounding of each addition is at most ``2**-24`` of the running sum, so a float32
sum of ``n`` moves is within about ``n * 6e-8`` relative; ``1e-5`` covers ~160 moves at the
worst case and far more in practice, since the roundings mostly cancel), and some files use
``sqrt 2`` rounded to 9 decimals (``3.8e-10`` per diagonal move). The price: two paths whose
lengths differ by less than ``1e-5`` relative are not told apart."""
PASSABLE = frozenset(".G")
"""MovingAI terrain characters read as free."""
BLOCKED = frozenset("@OTSW")
"""MovingAI terrain characters read as obstacles."""


class ScenQueries(NamedTuple):
    """The queries of one ``.scen`` file, as arrays of length Q (one entry per query)."""

    bucket: np.ndarray  # (Q,), int32
    map_name: np.ndarray  # (Q,), str: the map file named by each query
    width: np.ndarray  # (Q,), int32: map width (columns)
    height: np.ndarray  # (Q,), int32: map height (rows)
    start_x: np.ndarray  # (Q,), int32: start column
    start_y: np.ndarray  # (Q,), int32: start row
    goal_x: np.ndarray  # (Q,), int32: goal column
    goal_y: np.ndarray  # (Q,), int32: goal row
    optimal: np.ndarray  # (Q,), float64: optimal length as printed
    optimal_text: tuple  # (Q,) str: the optimal length exactly as printed (for tolerances)

    @property
    def start_rc(self) -> np.ndarray:
        """``(Q, 2)`` int32 ``(row, col)`` starts."""
        return np.stack([self.start_y, self.start_x], axis=-1).astype(np.int32)

    @property
    def goal_rc(self) -> np.ndarray:
        """``(Q, 2)`` int32 ``(row, col)`` goals."""
        return np.stack([self.goal_y, self.goal_x], axis=-1).astype(np.int32)

    @property
    def tolerance(self) -> np.ndarray:
        """``(Q,)`` float64: half the last printed digit of each optimal length, plus
        :data:`RELATIVE_SLACK` times the length (float32 optima; see there)."""
        printed = np.array([printed_tolerance(t) for t in self.optimal_text], np.float64)
        return printed + RELATIVE_SLACK * self.optimal


SAMPLE_PREFIX = "sample:"
"""The prefix that names a map shipped with jaxplan (``sample:arena``): :func:`sample_path`."""


def sample_dir() -> str:
    """Folder of the MovingAI sample shipped inside the package: ``arena.map`` (49 x 49) and
    ``arena.map.scen`` (160 queries), with their attribution (``README.md`` there)."""
    return os.path.join(os.path.dirname(os.path.abspath(__file__)), "samples")


def sample_path(name: str) -> str:
    """The file of a shipped sample: ``"arena"``, ``"arena.map"``, ``"arena.map.scen"``, with or
    without the ``sample:`` prefix (``ValueError`` listing the samples for another name).

    Args:
        name: the sample's file name inside the package's sample folder, with or without the
            ``sample:`` prefix (:data:`jaxplan.maps.SAMPLE_PREFIX`); a name without an
            extension gets ``.map``.

    Returns:
        The absolute path of the shipped file.

    Raises:
        ValueError: no such file ships with the package (or the name has a folder part);
            the message lists the shipped ``.map`` and ``.scen`` files.

    >>> os.path.basename(sample_path("sample:arena"))
    'arena.map'
    """
    name = name[len(SAMPLE_PREFIX) :] if name.startswith(SAMPLE_PREFIX) else name
    if not os.path.splitext(name)[1]:
        name += ".map"
    path = os.path.join(sample_dir(), name)
    if os.path.basename(name) != name or not os.path.isfile(path):
        shipped = sorted(f for f in os.listdir(sample_dir()) if f.endswith((".map", ".scen")))
        raise ValueError(f"no shipped sample {name!r}; the samples are {', '.join(shipped)}")
    return path


def find(filename: str) -> str:
    """Path of a MovingAI sample file by name (``"den312d.map"``): in :func:`data_dir` (the
    repository's maps, or ``$JAXPLAN_MOVINGAI``) if it is there, else in :func:`sample_dir`.

    Args:
        filename: the file's name (or a path relative to those folders), e.g.
            ``"den312d.map"`` or ``"arena.map.scen"``.

    Returns:
        The path of the file: the data folder's copy when it exists there, else the one
        shipped in the package.

    Raises:
        FileNotFoundError: the file is in neither folder (a missing or unset data folder
            only skips the first).
    """
    try:
        folder = data_dir()
    except FileNotFoundError:
        folder = None
    if folder is not None and os.path.exists(os.path.join(folder, filename)):
        return os.path.join(folder, filename)
    shipped = os.path.join(sample_dir(), filename)
    if os.path.exists(shipped):
        return shipped
    raise FileNotFoundError(f"MovingAI file {filename!r} is neither in {folder or 'a checkout'} nor shipped")


def data_dir() -> str:
    """Folder of the repository's MovingAI maps: ``$JAXPLAN_MOVINGAI`` if set, else the copy in
    the repository checkout, ``tests/data/movingai`` (two maps with their ``.scen`` files and
    the attribution, ``README.md`` there; the third, ``arena``, ships in the package:
    :func:`sample_dir`).

    Raises ``FileNotFoundError`` when ``$JAXPLAN_MOVINGAI`` names no folder, or when it is
    unset and the package does not sit in a checkout (an installed wheel ships no sample).
    """
    env = os.environ.get("JAXPLAN_MOVINGAI")
    if env:
        if not os.path.isdir(env):
            raise FileNotFoundError(f"$JAXPLAN_MOVINGAI={env!r} is not a folder")
        return env
    repo = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    sample = os.path.join(repo, "tests", "data", "movingai")
    if not os.path.isdir(sample):
        raise FileNotFoundError(
            f"MovingAI sample not found at {sample} (not a repository checkout?): "
            "set $JAXPLAN_MOVINGAI to a folder of .map / .scen files"
        )
    return sample


def _err(path, line_no: int, msg: str) -> ValueError:
    return ValueError(f"{os.fspath(path)}:{line_no}: {msg}")


def _header_int(path, lines, i: int, name: str) -> int:
    if i >= len(lines):
        raise _err(path, i + 1, f"expected '{name} N', got end of file")
    parts = lines[i].split()
    if len(parts) != 2 or parts[0] != name:
        raise _err(path, i + 1, f"expected '{name} N', got {lines[i]!r}")
    try:
        v = int(parts[1])
    except ValueError:
        raise _err(path, i + 1, f"{name} must be an integer, got {parts[1]!r}") from None
    if v < 1:
        raise _err(path, i + 1, f"{name} must be positive, got {v}")
    return v


MAP_BYTES_PER_CELL = 4
"""Peak bytes per cell of :func:`read_map` (the text, its rows as strings, the bool map)."""


def read_map(path: str | os.PathLike, *, memory: int | None = None) -> np.ndarray:
    """Read a MovingAI ``.map`` file.

    The header is read first: the declared ``height`` x ``width`` is checked against
    :data:`jaxplan.maps._files.MAX_CELLS` and the reading's memory against ``memory``
    before the rows are read.

    Args:
        path: the ``.map`` file (``type octile``, ``height``, ``width``, ``map``, the rows).
        memory: the memory budget of the reading in bytes (:data:`MAP_BYTES_PER_CELL` per
            cell), or ``None`` for what the system reports available.

    Returns:
        The occupancy, ``(H, W)`` bool NumPy array, ``True`` = blocked (``@ O T W``).

    Raises:
        ValueError: a malformed file, naming the file and line, or one that declares more
            than :data:`~jaxplan.maps._files.MAX_CELLS` cells.
        jaxplan.memory.MemoryBudgetError: the reading does not fit in ``memory``.

    >>> import tempfile, os
    >>> p = os.path.join(tempfile.mkdtemp(), "t.map")
    >>> _ = open(p, "w").write("type octile\\nheight 2\\nwidth 3\\nmap\\n.@.\\nG.T\\n")
    >>> read_map(p).astype(int).tolist()
    [[0, 1, 0], [0, 0, 1]]
    """
    with open(path, encoding="ascii", errors="replace") as f:
        lines = [line.rstrip("\r\n") for line in (f.readline() for _ in range(4)) if line]
        if not lines or lines[0].split() != ["type", "octile"]:
            raise _err(path, 1, f"expected 'type octile', got {lines[0] if lines else ''!r}")
        h = _header_int(path, lines, 1, "height")
        w = _header_int(path, lines, 2, "width")
        if len(lines) < 4 or lines[3].strip() != "map":
            raise _err(path, 4, f"expected 'map', got {lines[3] if len(lines) > 3 else 'end of file'!r}")
        check_size(os.fspath(path), (h, w), MAP_BYTES_PER_CELL, memory)
        with reading(os.fspath(path)):
            rows = f.read().splitlines()
    while rows and not rows[-1].strip() and len(rows) > h:
        rows.pop()  # trailing blank lines
    if len(rows) != h:
        raise _err(path, 4 + min(len(rows), h) + 1, f"expected {h} map rows, found {len(rows)}")
    occ = np.zeros((h, w), bool)
    for r, row in enumerate(rows):
        line_no = 5 + r
        if len(row) != w:
            raise _err(path, line_no, f"expected {w} characters, found {len(row)}")
        for c, ch in enumerate(row):
            if ch in BLOCKED:
                occ[r, c] = True
            elif ch not in PASSABLE:
                raise _err(path, line_no, f"unknown terrain character {ch!r} at column {c}")
    return occ


def write_map(path: str | os.PathLike, occ: ArrayLike) -> None:
    """Write a map as a MovingAI ``.map`` file (``@`` blocked, ``.`` free).

    Args:
        path: the file to write.
        occ: the map, ``(H, W)``, truthy = blocked.
    """
    occ = np.asarray(occ, bool)
    if occ.ndim != 2:
        raise ValueError(f"occ must be 2-D (H, W), got shape {occ.shape}")
    h, w = occ.shape
    body = "\n".join("".join("@" if v else "." for v in row) for row in occ)
    with open(path, "w", encoding="ascii") as f:
        f.write(f"type octile\nheight {h}\nwidth {w}\nmap\n{body}\n")


def read_scen(path: str | os.PathLike) -> ScenQueries:
    """Read a MovingAI ``.scen`` file (``version 1``, 9 tab-separated fields per query).

    Args:
        path: the ``.scen`` file.

    Returns:
        The queries as :class:`ScenQueries`, one ``(Q,)`` array per field; ``x`` is the column
        and ``y`` the row, as in the file.

    Raises:
        ValueError: a malformed line, naming the file and line.
    """
    with open(path, encoding="ascii", errors="replace") as f:
        lines = f.read().splitlines()
    if not lines or lines[0].split() not in (["version", "1"], ["version", "1.0"]):
        raise _err(path, 1, f"expected 'version 1', got {lines[0] if lines else ''!r}")
    cols: list[list] = [[] for _ in range(9)]
    for i, line in enumerate(lines[1:], start=2):
        if not line.strip():
            continue
        parts = line.split("\t")
        if len(parts) != 9:
            parts = line.split()
        if len(parts) != 9:
            raise _err(path, i, f"expected 9 tab-separated fields, found {len(parts)}")
        try:
            ints = [int(parts[k]) for k in (0, 2, 3, 4, 5, 6, 7)]
            opt = float(parts[8])
        except ValueError as e:
            raise _err(path, i, f"bad number ({e})") from None
        b, w, h, sx, sy, gx, gy = ints
        if not (np.isfinite(opt) and opt >= 0):
            raise _err(path, i, f"optimal length must be finite and >= 0, got {parts[8]!r}")
        if w < 1 or h < 1 or not (0 <= sx < w and 0 <= gx < w and 0 <= sy < h and 0 <= gy < h):
            raise _err(path, i, f"start/goal outside the {w} x {h} map")
        for k, v in enumerate([b, parts[1], w, h, sx, sy, gx, gy, (opt, parts[8].strip())]):
            cols[k].append(v)
    i32 = lambda a: np.array(a, np.int32)  # noqa: E731
    return ScenQueries(
        bucket=i32(cols[0]),
        map_name=np.array(cols[1], dtype=str),
        width=i32(cols[2]),
        height=i32(cols[3]),
        start_x=i32(cols[4]),
        start_y=i32(cols[5]),
        goal_x=i32(cols[6]),
        goal_y=i32(cols[7]),
        optimal=np.array([o for o, _ in cols[8]], np.float64),
        optimal_text=tuple(t for _, t in cols[8]),
    )


def printed_tolerance(text: str, min_significant: int = 5) -> float:
    """Half a unit of the last printed digit of a decimal number.

    Args:
        text: the number as printed (a ``.scen`` file's optimal length).
        min_significant: significant digits a printed number is taken to carry at least.

    Returns:
        The tolerance of a comparison with the printed value.

    Old ``.scen`` files print with ``%g`` (trailing zeros stripped: ``1`` means ``1.00000``),
    so the printed number is taken to carry at least ``min_significant`` significant digits:
    the tolerance is the smaller of half the last printed digit and half a unit of the
    ``min_significant``-th significant digit (a printed ``0`` gets ``5e-5``).

    >>> printed_tolerance("3.41421"), printed_tolerance("2.41421356"), printed_tolerance("1")
    (5e-06, 5e-09, 5e-05)
    """
    text = text.strip().lower()
    mant, _, exp = text.partition("e")
    decimals = len(mant.partition(".")[2])
    e = int(exp) if exp else 0
    tol = 0.5 * 10.0 ** (e - decimals)
    v = abs(float(text))
    lead = math.floor(math.log10(v)) if v > 0 else 0
    return min(tol, 0.5 * 10.0 ** (lead - (min_significant - 1)))


def check_scen_map(scen: ScenQueries, occ: np.ndarray, path: str | os.PathLike = "scenario") -> None:
    """Raise ``ValueError`` if the queries do not fit the map (size, blocked start/goal).

    Args:
        scen: the queries (:func:`jaxplan.maps.read_scen`).
        occ: the map, ``(H, W)`` bool NumPy array, ``True`` = blocked
            (:func:`jaxplan.maps.read_map`).
        path: the name of the scenario in the messages (its file, usually).

    Raises:
        ValueError: naming the first query whose declared ``width`` x ``height`` is not the
            map's, or else the first whose start or goal is a blocked cell.
    """
    h, w = occ.shape
    bad = np.nonzero((scen.width != w) | (scen.height != h))[0]
    if bad.size:
        i = int(bad[0])
        raise ValueError(
            f"{path}: query {i} is for a {scen.width[i]} x {scen.height[i]} map, the map is {w} x {h}"
        )
    blocked = occ[scen.start_y, scen.start_x] | occ[scen.goal_y, scen.goal_x]
    if blocked.any():
        raise ValueError(f"{path}: query {int(np.nonzero(blocked)[0][0])} starts or ends on a blocked cell")


__all__ = [
    "data_dir",
    "BLOCKED",
    "MAP_BYTES_PER_CELL",
    "PASSABLE",
    "RELATIVE_SLACK",
    "SAMPLE_PREFIX",
    "ScenQueries",
    "check_scen_map",
    "find",
    "printed_tolerance",
    "read_map",
    "read_scen",
    "sample_dir",
    "sample_path",
    "write_map",
]
