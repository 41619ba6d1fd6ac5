"""The one contract between Python and the native kernels (jaxplan/native/layout.py): every
Python table is the layout's, the kernels' header is generated from it, the built library
reports the same digest, and a library built from another layout is refused at load."""

from __future__ import annotations

import pathlib
import subprocess
import sys

import numpy as np
import pytest
from backends import needs_native

import jaxplan.native
from jaxplan import Status, grid
from jaxplan.apf import APFParams
from jaxplan.apf import _engine as engine
from jaxplan.apf import _native as apf_native
from jaxplan.native import layout

ROOT = pathlib.Path(__file__).resolve().parent.parent


def test_the_python_side_reads_the_layout():
    assert [(s.name, int(s)) for s in Status] == [(n, c) for n, c, _ in layout.STATUS]
    assert [tuple(m) for m in grid.OFFSETS.tolist()] == list(layout.MOVES)
    assert APFParams._fields == layout.PARAMS
    assert (
        engine.LANE_FLOATS == layout.LANE_FLOATS
        and engine.LANE_INTS == layout.LANE_INTS
        and engine.PROBLEM_INTS == layout.PROBLEM_INTS
    )
    names = engine._pf_names(2)
    assert names[: len(layout.GOAL_FLOATS)] == layout.GOAL_FLOATS
    assert names[len(layout.GOAL_FLOATS) : len(layout.GOAL_FLOATS) + len(layout.PARAMS)] == layout.PARAMS
    assert names[-len(layout.MOVING_FLOATS) :] == tuple(f"m1_{x}" for x in layout.MOVING_FLOATS)
    assert (apf_native.MAX_MOVING, apf_native.MAX_WINDOW_CELLS) == (
        layout.MAX_MOVING,
        layout.MAX_WINDOW_CELLS,
    )
    # the largest window the kernel takes is that of rho0_max = 7.5
    assert len(engine.window_cells(7.5)) <= layout.MAX_WINDOW_CELLS < len(engine.window_cells(8.0))


def test_the_header_is_generated_from_the_tables(tmp_path):
    out = tmp_path / "jaxplan_layout.h"
    subprocess.run([sys.executable, str(ROOT / "jaxplan" / "native" / "layout.py"), str(out)], check=True)
    text = out.read_text()
    assert text == layout.header() and layout.fingerprint() in text
    assert "enum Param : int { kKAtt, kKRep, kRho0," in text and "constexpr int32_t kStalled = 6;" in text
    # the kernels spell no index, code or limit of the layout themselves
    for src in ("apf.cc", "astar.cc"):
        code = (ROOT / "jaxplan" / "native" / src).read_text()
        assert '#include "jaxplan_layout.h"' in code
        for own in ("enum F ", "enum I ", "enum P ", "kMaxMoving =", "constexpr int32_t kOk", "kDr[8] ="):
            assert own not in code, (src, own)
    # a changed table changes the digest (so a library built from it is refused)
    saved, before = layout.PARAMS, layout.fingerprint()
    try:
        layout.PARAMS = ("k_rep", "k_att", *saved[2:])
        assert layout.fingerprint() != before and "enum Param : int { kKRep, kKAtt," in layout.header()
    finally:
        layout.PARAMS = saved


@needs_native
def test_the_library_reports_this_layout():
    import ctypes

    ok, path = jaxplan.native.availability()
    assert ok
    assert jaxplan.native.library_layout(ctypes.cdll.LoadLibrary(path)) == layout.fingerprint()


@needs_native
def test_a_library_built_from_another_layout_is_refused():
    code = (
        "from jaxplan.native import layout\n"
        "layout.fingerprint = lambda: '0123456789abcdef'\n"
        "import jaxplan.native as n\n"
        "ok, why = n.availability()\n"
        "print(ok, why)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.startswith("False") and "built from another layout" in out and "reinstall" in out, out


def test_status_codes_fit_int32():
    assert all(np.int32(c) == c for _, c, _ in layout.STATUS)
    with pytest.raises(ValueError):
        Status(99)
