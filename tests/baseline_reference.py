"""Independent NumPy references for the baselines (``jaxplan.baselines``): replanning A* and
the dynamic window follower, written again from their documented definitions, scalar by
scalar in ``np.float32`` (NumPy never fuses a multiply and an add).

The searches are :func:`reference.astar_ref` (a heapq A* with the documented tie-break), the
moving obstacles :func:`apf_reference.moving_position`; nothing of the planners' code is used.
The status codes come from the layout table (as in ``apf_reference``).
"""

from __future__ import annotations

import math

import numpy as np
from apf_reference import STATUS, moving_position, norm, turn_atan2
from reference import astar_ref

f32 = np.float32


def _positions(moving, t):
    return [moving_position(a[0], a[1], b[0], b[1], s, t) for (a, b), s in moving]


def _square_distance(p_r, p_c, c_r, c_c):
    g_r = f32(p_r - c_r)
    g_r = f32(g_r - np.clip(g_r, f32(-0.5), f32(0.5)))
    g_c = f32(p_c - c_c)
    g_c = f32(g_c - np.clip(g_c, f32(-0.5), f32(0.5)))
    return norm(g_r, g_c)


def _hits(occ, q, t, moving):
    cell = (math.floor(q[0] + 0.5), math.floor(q[1] + 0.5))
    h, w = occ.shape
    if not (0 <= cell[0] < h and 0 <= cell[1] < w) or occ[cell]:
        return True
    return any(abs(f32(q[0] - p[0])) <= 0.5 and abs(f32(q[1] - p[1])) <= 0.5 for p in _positions(moving, t))


def _marked(cell, moving, t, margin, horizon):
    for (_, s), p in zip(moving, _positions(moving, t)):
        reach = f32(f32(margin) + f32(f32(s) * f32(horizon)))
        if _square_distance(f32(cell[0]), f32(cell[1]), p[0], p[1]) <= reach:
            return True
    return False


def _stalled(traj, q, n, window, ratio, step):
    if n < window:
        return False
    b = traj[n - window]
    return norm(f32(q[0] - b[0]), f32(q[1] - b[1])) < f32(f32(ratio) * f32(f32(window) * f32(step)))


def _end(hit, reached, stall):
    if hit:
        return STATUS["COLLISION"]
    if reached:
        return STATUS["OK"]
    return STATUS["STALLED"] if stall else STATUS["OUT_OF_STEPS"]


def replan_ref(
    occ, start, goal, p: dict, moving, max_steps: int, stall_window: int = 160, max_ahead: int = 32
):
    """Replanning A* (``jaxplan.baselines`` module docstring of ``_replan``).

    ``moving``: ``[((a, b), speed), ...]``. Returns ``dict(status, steps, replans, traj)``.
    """
    occ = np.asarray(occ, bool)
    first = astar_ref(occ, tuple(start), tuple(goal), p["w"])
    if not first.found:
        return dict(status=STATUS["NO_PATH"], steps=0, replans=0, traj=[(f32(start[0]), f32(start[1]))])
    dt = f32(f32(p["step"]) / f32(p["robot_speed"]))
    q = (f32(start[0]), f32(start[1]))
    traj = [q]
    n, replans, path, j = 0, 0, [], 0
    while True:
        t = f32(f32(n) * dt)
        # the replan: from the cell ahead when it is not marked, else the robot's own cell
        here = (math.floor(q[0] + 0.5), math.floor(q[1] + 0.5))
        src = here
        if path and not _marked(path[j], moving, t, p["margin"], p["horizon"]):
            src = path[j]
        dyn = occ.copy()
        for r in range(occ.shape[0]):
            for c in range(occ.shape[1]):
                if _marked((r, c), moving, t, p["margin"], p["horizon"]):
                    dyn[r, c] = True
        dyn[src] = False
        replans += 1
        res = astar_ref(dyn, tuple(src), tuple(goal), p["w"])
        path = list(res.path) if res.found else []
        j = 1 if path and len(path) > 1 and (f32(path[0][0]), f32(path[0][1])) == q else 0
        since = 0
        while True:
            t = f32(f32(n) * dt)
            hit = _hits(occ, q, t, moving)
            reached = norm(f32(q[0] - goal[0]), f32(q[1] - goal[1])) <= f32(p["goal_tol"])
            stall = _stalled(traj, q, n, stall_window, p["stall_ratio"], p["step"])
            if hit or reached or stall or n >= max_steps:
                return dict(status=_end(hit, reached, stall), steps=n, replans=replans, traj=traj)
            ahead = path[j : j + min(math.ceil(p["ahead"]), max_ahead)]
            blocked = any(_marked(c, moving, t, p["margin"], p["horizon"]) for c in ahead)
            if since >= 1 and (since >= p["k"] or blocked or not path):
                break
            if path:
                tr = (f32(path[j][0]), f32(path[j][1]))
                v = (f32(tr[0] - q[0]), f32(tr[1] - q[1]))
                d = norm(*v)
                if d <= f32(p["step"]):
                    q = tr
                    j = min(j + 1, len(path) - 1)
                else:
                    s = f32(p["step"])
                    q = (f32(q[0] + f32(s * f32(v[0] / d))), f32(q[1] + f32(s * f32(v[1] / d))))
            n += 1
            since += 1
            traj.append(q)


def dwa_ref(occ, start, goal, p: dict, moving, cfg: dict):
    """The dynamic window follower (module docstring of ``jaxplan.baselines._dwa``).

    ``cfg``: ``max_steps``, ``n_v``, ``n_omega``, ``sim_steps``, ``stall_window``,
    ``clear_cap``. Returns ``dict(status, steps, traj)``.
    """
    occ = np.asarray(occ, bool)
    res = astar_ref(occ, tuple(start), tuple(goal), p["w"])
    if not res.found:
        return dict(status=STATUS["NO_PATH"], steps=0, traj=[(f32(start[0]), f32(start[1]))])
    path = [(f32(r), f32(c)) for r, c in res.path]
    cap = f32(cfg["clear_cap"])
    dt = f32(p["dt"])
    h, w = occ.shape

    def static_clear(pr, pc):
        best = cap
        m = math.ceil(cfg["clear_cap"])
        cr, cc = math.floor(pr + 0.5), math.floor(pc + 0.5)
        for r in range(cr - m - 1, cr + m + 2):
            for c in range(cc - m - 1, cc + m + 2):
                if not (0 <= r < h and 0 <= c < w) or occ[r, c]:
                    best = min(best, _square_distance(pr, pc, f32(r), f32(c)))
        return best

    def advance(j, q):
        while j < len(path) - 1 and norm(f32(path[j][0] - q[0]), f32(path[j][1] - q[1])) < f32(
            p["lookahead"]
        ):
            j += 1
        return j

    def unicycle(q, th, v, om):
        th = f32(th + f32(om * dt))
        step = f32(v * dt)
        return (f32(q[0] + f32(step * f32(np.cos(th)))), f32(q[1] + f32(step * f32(np.sin(th))))), th

    def lin(lo, hi, n, i, single):
        frac = f32(i / (n - 1)) if n > 1 else f32(single)
        return f32(lo + f32(frac * f32(hi - lo)))

    q = path[0]
    j = advance(0, q)
    s0 = (f32(path[j][0] - q[0]), f32(path[j][1] - q[1]))
    th = f32(np.arctan2(s0[1], s0[0])) if norm(*s0) > 0 else f32(0)
    v = om = f32(0)
    traj = [q]
    n = 0
    while True:
        t = f32(f32(n) * dt)
        hit = _hits(occ, q, t, moving)
        reached = norm(f32(q[0] - goal[0]), f32(q[1] - goal[1])) <= f32(p["goal_tol"])
        stall = _stalled(traj, q, n, cfg["stall_window"], p["stall_ratio"], f32(f32(p["v_max"]) * dt))
        if hit or reached or stall or n >= cfg["max_steps"]:
            return dict(status=_end(hit, reached, stall), steps=n, traj=traj)
        j = advance(j, q)
        sub = path[j]
        now = _positions(moving, t)
        before = _positions(moving, f32(max(f32(t - dt), f32(0))))
        vel = [
            (f32(f32(a[0] - b[0]) / dt), f32(f32(a[1] - b[1]) / dt)) if t > 0 else (f32(0), f32(0))
            for a, b in zip(now, before)
        ]
        dv, dw = f32(f32(p["acc_v"]) * dt), f32(f32(p["acc_omega"]) * dt)
        v_lo, v_hi = max(f32(v - dv), f32(0)), min(f32(v + dv), f32(p["v_max"]))
        v_hi = max(v_hi, v_lo)
        w_lo = max(f32(om - dw), f32(-p["omega_max"]))
        w_hi = max(min(f32(om + dw), f32(p["omega_max"])), w_lo)
        best, best_score = None, None
        for iv in range(cfg["n_v"]):
            for iw in range(cfg["n_omega"]):
                sv = lin(v_lo, v_hi, cfg["n_v"], iv, 0.0)
                sw = lin(w_lo, w_hi, cfg["n_omega"], iw, 0.5)
                pq, pth, low = q, th, f32(np.inf)
                for i in range(cfg["sim_steps"]):
                    pq, pth = unicycle(pq, pth, sv, sw)
                    low = min(low, static_clear(*pq))
                    tau = f32(f32(i + 1) * dt)
                    for a, vv in zip(now, vel):
                        m = (f32(a[0] + f32(tau * vv[0])), f32(a[1] + f32(tau * vv[1])))
                        low = min(low, _square_distance(pq[0], pq[1], *m))
                hr, hc = f32(np.cos(pth)), f32(np.sin(pth))
                gr, gc = f32(sub[0] - pq[0]), f32(sub[1] - pq[1])
                ang = turn_atan2(abs(f32(f32(hr * gc) - f32(hc * gr))), f32(f32(hr * gr) + f32(hc * gc)))
                head = f32(f32(1) - f32(ang / f32(math.pi)))
                clear = f32(min(low, cap) / cap)
                speed = f32(sv / f32(p["v_max"]))
                score = f32(
                    f32(f32(f32(p["heading"]) * head) + f32(f32(p["clearance"]) * clear))
                    + f32(f32(p["velocity"]) * speed)
                )
                ok = low > f32(p["safety"]) and f32(sv * sv) <= f32(
                    f32(f32(2) * min(low, cap)) * f32(p["acc_v"])
                )
                if ok and (best_score is None or score > best_score):
                    best, best_score = (sv, sw), score
        if best is None:
            v, om = max(f32(v - f32(f32(p["acc_v"]) * dt)), f32(0)), f32(0)
        else:
            v, om = best
        q, th = unicycle(q, th, v, om)
        n += 1
        traj.append(q)
