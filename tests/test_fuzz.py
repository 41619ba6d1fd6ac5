"""The native kernels against their pure-JAX twins on drawn inputs (tests/fuzz).

Every example is one batch of lanes for one kernel, drawn by hypothesis (tests/fuzz/draw.py)
and run by a child process (tests/fuzz/pool.py) on both backends; every output field must
have the same bits, NaN-aware, or the same documented status where the docs let the buffers
differ. A crash, a hang or an exit of the child fails the test with the case saved under
``build/fuzz-crashes`` and the one-line command that replays it.

* the fast slice (default suite): every kernel, derandomized, NumPy maps of 1 x 1, 1 x 6,
  7 x 1 and 13 x 17 cells (the rollouts, the planner and the path stage on 13 x 17 only), one
  static configuration per kernel (its programs compile once per shape);
* the long run (``slow``, ``make test-all``): every generator of ``jaxplan.maps``, drawn
  static options, maps up to 4096 x 4096 cells (one lane each, rarely);
* the night's run: ``sweeps/fuzz_night.py --calls N --seed S --out DIR``.
"""

from __future__ import annotations

import os

import numpy as np
import pytest
from backends import needs_native
from fuzz import draw, kernels, pool
from fuzz.case import Case
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis.configuration import set_hypothesis_home_dir

pytestmark = needs_native
# hypothesis keeps a cache of constants beside its (unused: database=None) example database
set_hypothesis_home_dir(os.path.join(pool.ROOT, "build", "hypothesis"))

FAST = settings(
    max_examples=6,
    derandomize=True,
    database=None,
    deadline=None,
    suppress_health_check=list(HealthCheck),
    # no shrinking: a failing batch is saved as drawn (a crash is cut down to its lanes by
    # fuzz.pool), and every shrinking step would run in the child, a crash in a fresh one
    phases=(Phase.explicit, Phase.generate),
)
#: examples per kernel in the fast slice (the rollouts and the planner cost most per example)
FAST_EXAMPLES = {
    "astar": 5,
    "astar_cost": 2,
    "closing": 5,
    "path_stage": 4,
    "path_stage_cost": 1,
    "clearance": 4,
    "apf": 2,
    "hybrid": 2,
}
SLOW_EXAMPLES = {
    "astar": 40,
    "astar_cost": 30,
    "closing": 30,
    "path_stage": 30,
    "path_stage_cost": 20,
    "clearance": 30,
    "apf": 20,
    "hybrid": 15,
}


@pytest.fixture(scope="module")
def child():
    ch = pool.Child(timeout=float(os.environ.get("JAXPLAN_FUZZ_TIMEOUT", 600)))
    yield ch
    ch.close()


def check(child, case: Case) -> dict:
    rep = pool.save_failure(case, child.run(case))
    text = pool.failure_text(rep)
    assert not text, text
    return rep


def _kernel_test(kernel: str, layer: str, examples: int):
    @settings(FAST, max_examples=examples, derandomize=layer == "fast")
    @given(case=draw.STRATEGIES[kernel](layer))
    def test(child, case):
        check(child, case)

    return pytest.mark.slow(test) if layer == "slow" else test


for _k in kernels.KERNELS:
    globals()[f"test_fast_{_k}"] = _kernel_test(_k, "fast", FAST_EXAMPLES[_k])
    globals()[f"test_long_{_k}"] = _kernel_test(_k, "slow", SLOW_EXAMPLES[_k])


def test_a_crash_is_caught_saved_and_replayable(tmp_path):
    """The child dying by a signal fails the case, saves it with its replay command, and the
    next case runs in a fresh child."""
    ch = pool.Child(crash_dir=str(tmp_path), timeout=600)
    try:
        c = Case("clearance", dict(clear_cap=2.0, points=2), dict(
            occ=np.zeros((1, 3, 3), bool), points=np.ones((1, 2, 2), np.float32), n=np.array([2], np.int32)))  # fmt: skip
        rep = ch.run(c, op="crash")
        # under a sanitizer build (make test-sanitize) its runtime reports the SEGV and exits 1
        assert rep["crash"] in ("SIGSEGV", "exit status 1") and os.path.exists(rep["path"]), rep
        assert "child.py" in rep["replay"] and rep["path"].endswith(".npz")
        assert f"the child died ({rep['crash']})" in pool.failure_text(rep)
        again = ch.run(c)
        assert again["diffs"] == [] and again["lanes"] == 1 and ch.starts == 3  # fresh children
    finally:
        ch.close()


def test_a_difference_is_seen(child):
    """The comparison can fail: one bit of one native output flipped is reported."""
    c = Case("clearance", dict(clear_cap=2.0, points=2), dict(
        occ=np.eye(3, dtype=bool)[None], points=np.ones((1, 2, 2), np.float32), n=np.array([2], np.int32)))  # fmt: skip
    rep = child.run(c, op="perturb")
    assert [d["field"] for d in rep["diffs"]] == ["min_clearance"]
    assert kernels.same(np.float32([np.nan, 1.0]), np.float32([-np.nan, 1.0])).all()  # NaN-aware
    assert not kernels.same(np.float32([0.0]), np.float32([-0.0])).any()  # bits


@pytest.mark.slow
def test_astar_after_a_search_on_the_transposed_shape(child):
    """Fuzz finding 1: the kernel's scratch, once kept from a 6 x 1 map made the
    next search, on a 1 x 6 map, count a cell more (and write past the scratch with 8 lanes)."""
    cfg = dict(draw.ASTAR_FAST)
    first = Case("astar", cfg, dict(
        occ=np.array([[1], [0], [1], [0], [1], [0]], bool)[None], start=np.array([[3, 0]], np.int32),
        goal=np.array([[3, 0]], np.int32), w=np.array([0.75], np.float32)))  # fmt: skip
    second = Case("astar", cfg, dict(
        occ=np.zeros((1, 1, 6), bool), start=np.array([[0, 0]], np.int32), goal=np.array([[0, 3]], np.int32),
        w=np.array([0.5], np.float32)))  # fmt: skip
    check(child, first)  # 6 x 1 and 1 x 6: no other case of the slice has these shapes
    check(child, second)


def _refused_alike(rep):
    assert set(rep["status"]) == {"INVALID_INPUT"}, rep["status"]


def test_fuzz_finding_2_overflowing_gain(child):
    """Fuzz finding 2: ``k_att = 3.4e38`` overflowed the force to a NaN position, which the
    backends ended differently; the gains have finite ranges: refused alike."""
    _refused_alike(
        check(child, draw.apf_problems([((7, 6), (12, 11), dict(k_att=3.4e38))], np.zeros((13, 17), bool)))
    )


def test_fuzz_finding_3_jax_lanes_interfere(child):
    """Fuzz finding 3: next to a NaN lane the JAX engine gave a lane another result than alone
    (the overflowing values are refused)."""
    lanes = [((7, 6), (12, 11), dict(k_att=3.4e38)), ((7, 6), (12, 11), dict(stall_ratio=3.4e38))]
    _refused_alike(check(child, draw.apf_problems(lanes, np.zeros((13, 17), bool))))


def test_fuzz_finding_4_overflowing_speed(child):
    """Fuzz finding 4: a moving obstacle at speed 3.4e38 gave ``min_clear_moving`` NaN on the JAX
    engine and a number on the kernel; the speed range refuses it on both."""
    ends = np.array([[[4.45, 7.14], [4.48, 9.02]], [[-1e6, -1e6], [-1e6, -1e6]]], np.float32)
    moving = (ends, np.array([3.4e38, 0.0], np.float32))
    _refused_alike(check(child, draw.apf_problems([((6, 3), (6, 12), {})], np.zeros((13, 17), bool), moving)))


def test_the_rollouts_are_fuzzed_in_every_form_the_cpu_has(child):
    """An APF case runs the JAX engine, the native scalar form and each vector form that this
    CPU has (8 and 16 lanes), every native one compared with the JAX engine."""
    import jaxplan.native as jn

    rep = check(child, draw.apf_problems([((7, 6), (12, 11), {})], np.zeros((13, 17), bool)))
    assert rep["backends"] == sorted(["jax", *(f"native{k}" for k in jn.rollout_forms())])


@pytest.mark.slow
def test_the_night_script_runs_and_resumes(tmp_path):
    """sweeps/fuzz_night.py: counts per kernel, one JSON line per case, and a second call with
    the same folder goes on from the next round."""
    import json
    import subprocess
    import sys

    script = os.path.join(pool.ROOT, "sweeps", "fuzz_night.py")
    out = tmp_path / "night"
    cmd = [
        sys.executable,
        script,
        "--seed",
        "3",
        "--out",
        str(out),
        "--kernels",
        "clearance",
        "--per-round",
        "2",
    ]
    first = subprocess.run([*cmd, "--calls", "1"], capture_output=True, text=True, timeout=900)
    assert first.returncode == 0, first.stdout[-2000:] + first.stderr[-2000:]
    rows = [json.loads(ln) for ln in open(out / "results.jsonl")]
    assert rows and {r["kernel"] for r in rows} == {"clearance"} and rows[-1]["round"] == 0
    assert '"failures": 0' in first.stdout
    again = subprocess.run(
        [*cmd, "--calls", str(sum(r["lanes"] for r in rows) + 1)], capture_output=True, text=True, timeout=900
    )
    assert again.returncode == 0 and "from round 1" in again.stdout, again.stdout[-2000:]
    assert [json.loads(ln)["round"] for ln in open(out / "results.jsonl")][-1] == 1
