"""The contract between the Python side and the native kernels, written once.

Everything the two sides must agree on lives in the tables below: the handlers the library
exports, the status codes, the move
order of the grid, the order of the APF parameters, of the rollout lanes' float and int rows
and of a problem's packed floats, the codes of the static options passed as attributes, the
kernels' fixed buffer limits, and the constants of the shared turning-angle polynomial. The
Python side imports them (:mod:`jaxplan.status`, :mod:`jaxplan.grid`, :mod:`jaxplan.search`,
:mod:`jaxplan.apf` and its kernel wrapper, the float32 formulas of ``jaxplan/_f32.py``); the build
runs this file as a script to write the C++ header ``jaxplan_layout.h`` that the kernels
include (``CMakeLists.txt``), so the C++ never spells an index, a code or a limit itself.

The header also carries :func:`fingerprint`, a digest of every table; the library exports
it (``JaxplanLayoutFingerprint``) and :mod:`jaxplan.native` refuses a library whose digest is
not this module's: a kernel built from another layout (a stale build) is never called.

This module imports nothing but the standard library, so the build can run it before jax or
jaxplan is importable: ``python jaxplan/native/layout.py OUT.h``.
"""

from __future__ import annotations

import hashlib
import math
import struct
import sys

__all__ = [
    "HANDLERS",
    "STATUS",
    "MOVES",
    "PARAMS",
    "LANE_FLOATS",
    "LANE_INTS",
    "PROBLEM_INTS",
    "GOAL_FLOATS",
    "MOVING_FLOATS",
    "RECORD_CODES",
    "REPULSION_CODES",
    "MAX_MOVING",
    "MAX_WINDOW_CELLS",
    "MAX_WINDOW_OFFSET",
    "SQRT2_NUMERATOR",
    "ATAN_COEFFS",
    "TAN_PI_8",
    "PI",
    "f32",
    "fingerprint",
    "header",
]

HANDLERS = (
    ("astar", "JaxplanAStar", "the exact A* search, on binary and cost maps (astar.cc)"),
    ("apf", "JaxplanApf", "the APF / fusion rollouts (apf.cc, apf_avx2.cc)"),
    ("apf_force", "JaxplanApfForce", "the rollouts' force at given points (apf.cc)"),
    ("close", "JaxplanClose", "the concave closing of the fusion's search map (close.cc)"),
    (
        "trajectory",
        "JaxplanTrajectory",
        "the fusion's pruning, smoothing and trajectory points, on binary and cost maps (trajectory.cc)",
    ),
    ("min_clearance", "JaxplanMinClearance", "a point set's least clearance (trajectory.cc)"),
)
"""``(kernel, symbol, what)`` of every XLA FFI handler the library exports: the loader
(:mod:`jaxplan.native`) registers each ``symbol`` as the CPU custom-call target
``"jaxplan_" + kernel`` (:func:`jaxplan.native.target`), and the wrappers call it by that name."""

STATUS = (
    ("OK", 0, "goal reached (search: path found; rollout: robot within tolerance of the goal)"),
    ("NO_PATH", 1, "search: the goal is not reachable from the start"),
    ("INVALID_INPUT", 2, "start or goal outside the map / on an obstacle, a parameter out of range or NaN"),
    ("OUT_OF_STEPS", 3, "a static loop cap (expansions, rollout steps) was hit first"),
    ("PATH_OVERFLOW", 4, "search found the goal but the path does not fit the path buffer"),
    ("COLLISION", 5, "rollout: the robot entered an obstacle cell (static or moving)"),
    ("STALLED", 6, "rollout: no progress / oscillation (a local minimum of the potential)"),
)
"""``(name, code, meaning)`` of every status a planner reports (:class:`jaxplan.Status`)."""

MOVES = ((-1, 0), (0, 1), (1, 0), (0, -1), (-1, 1), (1, 1), (1, -1), (-1, -1))
"""The 8 grid moves ``(d_row, d_col)`` (:data:`jaxplan.grid.OFFSETS`): the straight moves first
(N, E, S, W), then the diagonals (NE, SE, SW, NW)."""

PARAMS = (
    "k_att",
    "k_rep",
    "rho0",
    "k_att_tra",
    "rho0_tra",
    "step_apf",
    "goal_tol",
    "stall_ratio",
    "robot_speed",
    "eps",
)
""":class:`jaxplan.apf.APFParams` field order: a problem's parameters in this order."""
LANE_FLOATS = (
    "q_r",
    "q_c",
    "t",
    "clr_s",
    "clr_m",
    "length",
    "turn",
    "max_curv",
    "prev_r",
    "prev_c",
    "head_r",
    "head_c",
)
"""Rows of a rollout lane's float state (and of the kernel's ``out_f``)."""
LANE_INTS = ("prob", "done", "status", "steps", "sub", "n_turns", "has_head")
"""Rows of a rollout lane's int state (and of the kernel's ``out_i``)."""
PROBLEM_INTS = ("cell_base", "traj_base", "n_traj")
"""A problem's packed ints: its map's first cell row, its trajectory's first point, its points."""
GOAL_FLOATS = ("goal_r", "goal_c")
"""A problem's packed floats begin with its goal ``(row, col)``, then :data:`PARAMS`, then
:data:`MOVING_FLOATS` per moving obstacle."""
MOVING_FLOATS = ("ar", "ac", "br", "bc", "speed")
"""A moving obstacle's packed floats: its segment's ends ``a``, ``b`` as ``(row, col)`` and its
speed in cells per unit time."""

RECORD_CODES = {"none": 0, "every_k": 1, "full": 2}
"""Integer attribute codes of ``APFConfig.record`` for the rollout kernel."""
REPULSION_CODES = {"sum": 0, "nearest": 1}
"""Integer attribute codes of ``APFConfig.repulsion`` for the rollout kernel."""

MAX_MOVING = 64
"""The most moving obstacles a rollout problem may have (the kernel's per-step buffer)."""
MAX_WINDOW_CELLS = 256
"""The most cells of a repulsion window (``rho0_max`` up to 7.5)."""
MAX_WINDOW_OFFSET = 64
"""The largest repulsion window offset (cells from the robot's cell) the kernel accepts."""

ATAN_COEFFS = (-0.333327054977417, 0.19969891011714935, -0.13803236186504364, 0.07835227996110916)
"""The turning angle's arctan2 (``turn_atan2`` of ``jaxplan/_f32.py``): ``atan(u) = u + u * z *
(c0 + z * (c1 + z * (c2 + z * c3)))`` with ``z = u^2`` for ``|u| <= tan(pi / 8)``, fitted to
arctan (relative error 4e-8 in exact arithmetic); float32 values."""
TAN_PI_8 = 0.41421356237309503
"""``tan(pi / 8)``: the turning angle's arctan2 reduces its argument below it."""
PI = math.pi
"""``pi``, rounded to float32 where the kernels use it."""


def f32(x: float) -> float:
    """``x`` rounded to float32 (as a Python float)."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


SQRT2_NUMERATOR = round(f32(math.sqrt(2.0)) * 2**23)
"""``float32(sqrt 2) == SQRT2_NUMERATOR / 2**23`` exactly (24 significant bits): the diagonal
move cost both searches count in integers."""
assert SQRT2_NUMERATOR / 2**23 == f32(math.sqrt(2.0))


def _tables() -> dict:
    return {
        "HANDLERS": [(k, sym) for k, sym, _ in HANDLERS],
        "STATUS": [(n, c) for n, c, _ in STATUS],
        "MOVES": MOVES,
        "PARAMS": PARAMS,
        "LANE_FLOATS": LANE_FLOATS,
        "LANE_INTS": LANE_INTS,
        "PROBLEM_INTS": PROBLEM_INTS,
        "GOAL_FLOATS": GOAL_FLOATS,
        "MOVING_FLOATS": MOVING_FLOATS,
        "RECORD_CODES": sorted(RECORD_CODES.items()),
        "REPULSION_CODES": sorted(REPULSION_CODES.items()),
        "LIMITS": (MAX_MOVING, MAX_WINDOW_CELLS, MAX_WINDOW_OFFSET),
        "SQRT2_NUMERATOR": SQRT2_NUMERATOR,
        "ATAN": [f32(c).hex() for c in (*ATAN_COEFFS, TAN_PI_8, PI, PI / 2, PI / 4)],
    }


def fingerprint() -> str:
    """A digest of every table of this module (16 hex digits)."""
    return hashlib.sha256(repr(sorted(_tables().items())).encode()).hexdigest()[:16]


def _camel(name: str) -> str:
    """``"max_curv"`` -> ``"kMaxCurv"``, ``"q_r"`` -> ``"kQR"``."""
    return "k" + "".join(part[:1].upper() + part[1:] for part in name.split("_"))


def _enum(name: str, items, count: str) -> str:
    body = ", ".join(_camel(x) for x in items)
    return f"enum {name} : int {{ {body}, {count} }};"


def _float(x: float) -> str:
    """A C++ literal of ``x`` as float32 (the shortest decimal that reads back to it)."""
    v = f32(x)
    for digits in range(6, 10):
        text = f"{v:.{digits}g}"
        if f32(float(text)) == v:
            break
    if "e" not in text and "." not in text:
        text += ".0"
    return text + "f"


def header() -> str:
    """The text of ``jaxplan_layout.h``."""
    dr = ", ".join(str(m[0]) for m in MOVES)
    dc = ", ".join(str(m[1]) for m in MOVES)
    straight = {m: k for k, m in enumerate(MOVES) if 0 in m}
    side_r = ", ".join(str(straight[(m[0], 0)]) if 0 not in m else "0" for m in MOVES)
    side_c = ", ".join(str(straight[(0, m[1])]) if 0 not in m else "0" for m in MOVES)
    lines = [
        "// Generated from jaxplan/native/layout.py by the build: do not edit (edit the tables there).",
        "#ifndef JAXPLAN_NATIVE_LAYOUT_H_",
        "#define JAXPLAN_NATIVE_LAYOUT_H_",
        "",
        "#include <cstdint>",
        "",
        "namespace jaxplan_native {",
        "",
        f'constexpr char kLayoutFingerprint[] = "{fingerprint()}";',
        "",
        "// status codes (jaxplan.Status)",
        *(f"constexpr int32_t {_camel(n.lower())} = {c};  // {what}" for n, c, what in STATUS),
        "",
        "// the grid moves (jaxplan.grid.OFFSETS), and for each diagonal the straight moves whose cells it passes",
        f"constexpr int kDr[{len(MOVES)}] = {{{dr}}};",
        f"constexpr int kDc[{len(MOVES)}] = {{{dc}}};",
        f"constexpr int kSideRow[{len(MOVES)}] = {{{side_r}}};",
        f"constexpr int kSideCol[{len(MOVES)}] = {{{side_c}}};",
        f"// float32(sqrt 2) == {SQRT2_NUMERATOR} / 2**23 exactly",
        f"constexpr int64_t kSqrt2Numerator = {SQRT2_NUMERATOR};",
        "",
        "// rollout lanes: float rows, int rows; a problem's packed ints; its parameters (APFParams)",
        _enum("LaneFloat", LANE_FLOATS, "kNumLaneFloats"),
        _enum("LaneInt", LANE_INTS, "kNumLaneInts"),
        _enum("ProblemInt", PROBLEM_INTS, "kNumProblemInts"),
        _enum("Param", PARAMS, "kNumParams"),
        "// a problem's packed floats: the goal, the parameters, then per moving obstacle",
        _enum("GoalFloat", GOAL_FLOATS, "kNumGoalFloats"),
        _enum("MovingFloat", (f"mov_{x}" for x in MOVING_FLOATS), "kNumMovingFloats"),
        "constexpr int kFirstParam = kNumGoalFloats;",
        "constexpr int kFirstMoving = kNumGoalFloats + kNumParams;",
        "",
        "// static options passed as integer attributes",
        *(f"constexpr int64_t {_camel('record_' + k)} = {v};" for k, v in RECORD_CODES.items()),
        *(f"constexpr int64_t {_camel('repulsion_' + k)} = {v};" for k, v in REPULSION_CODES.items()),
        "",
        "// the rollout kernel's fixed buffers",
        f"constexpr int kMaxMoving = {MAX_MOVING};",
        f"constexpr int kMaxWindowCells = {MAX_WINDOW_CELLS};",
        f"constexpr int kMaxWindowOffset = {MAX_WINDOW_OFFSET};",
        "",
        "// the turning angle's arctan2 polynomial (jaxplan._f32.turn_atan2)",
        f"constexpr float kAtan[{len(ATAN_COEFFS)}] = {{{', '.join(_float(c) for c in ATAN_COEFFS)}}};",
        f"constexpr float kTanPi8 = {_float(TAN_PI_8)};",
        f"constexpr float kPi = {_float(PI)}, kPi2 = {_float(PI / 2)}, kPi4 = {_float(PI / 4)};",
        "",
        "}  // namespace jaxplan_native",
        "",
        "#endif  // JAXPLAN_NATIVE_LAYOUT_H_",
        "",
    ]
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: python jaxplan/native/layout.py OUT.h", file=sys.stderr)
        return 2
    text = header()
    try:
        with open(argv[0]) as fh:
            if fh.read() == text:  # unchanged: keep the file's time (no rebuild)
                return 0
    except FileNotFoundError:
        pass
    with open(argv[0], "w") as fh:
        fh.write(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
