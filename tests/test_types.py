"""The jaxtyping shapes of the front doors hold: each entry point, wrapped in
``jaxtyping.jaxtyped(typechecker=beartype)``, accepts the shapes its annotations name and
refuses others (a wrong rank, a cell that is not ``(2,)``, moving obstacles whose ``M``
disagree) before any work."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from beartype import beartype
from jaxtyping import TypeCheckError, jaxtyped

import jaxplan
from jaxplan import apf, hybrid


def checked(fn):
    return jaxtyped(typechecker=beartype)(fn)


OCC = np.zeros((12, 12), bool)
OCC[3:9, 6] = True
START, GOAL = np.array([6, 3], np.int32), np.array([6, 9], np.int32)
ENDS = np.array([[[1.0, 1.0], [1.0, 4.0]]], np.float32)  # M = 1 moving obstacle
SPEED = np.array([0.5], np.float32)


def test_astar_shapes():
    res = checked(jaxplan.astar)(OCC, START, GOAL, 0.5)
    assert int(res.status) == 0
    assert int(checked(jaxplan.astar)(OCC.astype(np.int8), (6, 3), (6, 9)).status) == 0  # 0/1 ints, tuples
    with pytest.raises(TypeCheckError):
        checked(jaxplan.astar)(OCC[0], START, GOAL)  # a map of rank 1
    with pytest.raises(TypeCheckError):
        checked(jaxplan.astar)(OCC, np.array([6, 3, 0]), GOAL)  # a cell of 3 coordinates
    with pytest.raises(TypeCheckError):
        checked(jaxplan.astar)(OCC, START, GOAL, np.array([0.5, 1.0]))  # w is a scalar per call


def test_hybrid_plan_shapes_inside_jit():
    cfg = hybrid.HybridConfig(apf=apf.APFConfig(max_steps=400), close_concave=False)
    plan = jax.jit(lambda o, s, g, p: checked(jaxplan.hybrid_plan)(o, s, g, p, config=cfg))
    res = plan(jnp.asarray(OCC), jnp.asarray(START), jnp.asarray(GOAL), hybrid.default_params(step_apf=0.1))
    assert int(res.search_status) == 0
    p = hybrid.default_params()
    with pytest.raises(TypeCheckError):
        checked(jaxplan.hybrid_plan)(OCC[None], START, GOAL, p, config=cfg)  # a batch needs vmap
    with pytest.raises(TypeCheckError):  # M = 1 ends, M = 2 speeds
        checked(jaxplan.hybrid_plan)(OCC, START, GOAL, p, ENDS, np.array([0.5, 0.5]), config=cfg)


def test_apf_plan_and_rollout_shapes():
    cfg = apf.APFConfig(max_steps=50)
    free = np.zeros((9, 9), bool)
    start, goal = np.array([4.0, 2.0], np.float32), np.array([4.0, 6.0], np.float32)
    ro = checked(apf.rollout)(free, start, goal, apf.default_params(), config=cfg)
    assert ro.traj.shape == (51, 2)
    assert checked(jaxplan.apf_plan)(free, (4, 2), (4, 6), apf.default_params(), config=cfg).steps.shape == ()
    with pytest.raises(TypeCheckError):
        checked(apf.rollout)(free, start[:1], goal, apf.default_params(), config=cfg)
    with pytest.raises(TypeCheckError):  # trajectory points are (T, 2)
        checked(apf.rollout)(free, start, goal, apf.default_params(), traj=np.zeros((4, 3)), config=cfg)
    with pytest.raises(TypeCheckError):
        checked(jaxplan.apf_plan)(free, start, goal, apf.default_params(), ENDS, SPEED[:0], config=cfg)
