"""An independent NumPy reference of the APF / fusion rollout model, in float32.

Written from the model's definition (the engine docstring of ``jaxplan.apf``: the
closed-form force of ``-grad U``, the checks, the sub-goal rule, the online metrics), one
problem at a time in plain NumPy: every operation is a float32 NumPy operation, rounded on
its own (NumPy never fuses a multiply-add), and every sum over window cells runs in window
order. Both backends must give exactly these bits (tests/test_apf_reference.py), which holds
because both round every operation on its own too; the reference shares no code with them
beyond the window cell list (``engine.window_cells``) and the arctan2 constants of the layout.
"""

from __future__ import annotations

import numpy as np

from jaxplan.apf._engine import window_cells
from jaxplan.native import layout

f32 = np.float32
BIG = f32(3.0e38)
STATUS = {name: code for name, code, _ in layout.STATUS}


def square_gap(x):
    x = np.asarray(x, f32)
    return (x - np.clip(x, f32(-0.5), f32(0.5))).astype(f32)


def fold(x) -> np.float32:
    """Sum of ``x`` in order, each addition rounded (``accumulate`` is sequential)."""
    return np.add.accumulate(np.asarray(x, f32), dtype=f32)[-1]


def norm(a, b) -> np.float32:
    return f32(np.sqrt(f32(f32(a * a) + f32(b * b))))


def turn_atan2(y, x) -> np.float32:
    """The shared turning-angle arctan2 (``y >= 0``), from the layout's constants."""
    y, x = f32(y), f32(x)
    ax = f32(abs(x))
    hi, lo = max(ax, y), min(ax, y)
    a = f32(lo / (hi if hi > 0 else f32(1)))
    big = a > f32(layout.TAN_PI_8)
    u = f32(f32(a - f32(1)) / f32(a + f32(1))) if big else a
    z = f32(u * u)
    c0, c1, c2, c3 = (f32(c) for c in layout.ATAN_COEFFS)
    poly = f32(f32(f32(f32(f32(f32(c3 * z) + c2) * z) + c1) * z) + c0)
    r = f32(u + f32(f32(u * z) * poly))
    if big:
        r = f32(r + f32(layout.PI / 4))
    if y > ax:
        r = f32(f32(layout.PI / 2) - r)
    if x < 0:
        r = f32(f32(layout.PI) - r)
    return r


def _terms(g_r, g_c, d2, rho0, eps2):
    """Per-square repulsion pieces ``(c * g_r, c * g_c, inv^2)`` of eq. 17 / 21's gradient."""
    d = np.sqrt(np.maximum(d2, eps2)).astype(f32)
    r = (f32(1) / d).astype(f32)
    inv = (r - f32(f32(1) / rho0)).astype(f32)
    within = d <= rho0
    c = np.where(within & (d2 > eps2), (((inv * r).astype(f32) * r).astype(f32) * r).astype(f32), f32(0))
    c = c.astype(f32)
    return (
        (c * g_r).astype(f32),
        (c * g_c).astype(f32),
        np.where(within, (inv * inv).astype(f32), f32(0)).astype(f32),
    )


def _nearest(g_r, g_c, d2, rho0, eps2):
    """``(A_r, A_c, B)`` of the nearest squares (ties share the gradient)."""
    if len(d2) == 0:
        return f32(0), f32(0), f32(0)
    m = np.maximum(d2, eps2).astype(f32)
    m_min = m.min()
    tie = m == m_min
    live = tie & (d2 > eps2)
    s_r, s_c = fold(np.where(live, g_r, f32(0))), fold(np.where(live, g_c, f32(0)))
    d = f32(np.sqrt(m_min))
    r = f32(f32(1) / d)
    inv = f32(r - f32(f32(1) / rho0))
    if not d <= rho0:
        return f32(0), f32(0), f32(0)
    c = f32(f32(f32(f32(inv * r) * r) * r) / f32(tie.sum()))
    return f32(c * s_r), f32(c * s_c), f32(inv * inv)


def moving_position(a_r, a_c, b_r, b_c, speed, t):
    """A moving obstacle's centre at time ``t``: a triangle wave from ``a`` to ``b`` and back."""
    d_r, d_c = f32(b_r - a_r), f32(b_c - a_c)
    length = norm(d_r, d_c)
    safe = length if length > 0 else f32(1)
    s = f32(np.fmod(f32(speed * t), f32(f32(2) * safe)))
    tri = s if s <= safe else f32(f32(f32(2) * safe) - s)
    frac = f32(tri / safe) if length > 0 else f32(0)
    return f32(a_r + f32(frac * d_r)), f32(a_c + f32(frac * d_c))


def force(occ, q, goal, p, moving, t, traj_pt, final, cfg):
    """``(f_r, f_c, hit, clr_s, clr_m)`` at ``q``: the closed form of ``-grad U``.

    ``p``: dict of float32 parameters; ``moving``: rows ``(a_r, a_c, b_r, b_c, speed)``;
    ``traj_pt``: the current trajectory point or None (plain APF).
    """
    h, w = occ.shape
    q_r, q_c = f32(q[0]), f32(q[1])
    cell_r, cell_c = int(np.floor(f32(q_r + f32(0.5)))), int(np.floor(f32(q_c + f32(0.5))))
    inside = 0 <= cell_r < h and 0 <= cell_c < w
    cl_r, cl_c = min(max(cell_r, 0), h - 1), min(max(cell_c, 0), w - 1)
    wall = cfg.border == "wall"
    cells = window_cells(cfg.rho0_max)
    on = np.array(
        [occ[cl_r + dr, cl_c + dc] if 0 <= cl_r + dr < h and 0 <= cl_c + dc < w else wall for dr, dc in cells]
    )
    off = np.asarray(cells, f32)
    eps2 = f32(p["eps"] * p["eps"])
    rho0 = p["rho0"]
    g_r = square_gap(f32(q_r - f32(cl_r)) - off[:, 0])[on]
    g_c = square_gap(f32(q_c - f32(cl_c)) - off[:, 1])[on]
    d2 = ((g_r * g_r).astype(f32) + (g_c * g_c).astype(f32)).astype(f32)
    hit = (not inside) or bool(on[0])
    m_r, m_c, m_d2, clr_m = [], [], [], f32(np.inf)
    for a_r, a_c, b_r, b_c, speed in moving:
        pr, pc = moving_position(a_r, a_c, b_r, b_c, speed, t)
        x_r, x_c = f32(q_r - pr), f32(q_c - pc)
        gr, gc = square_gap(x_r), square_gap(x_c)
        m_r.append(gr)
        m_c.append(gc)
        m_d2.append(f32(f32(gr * gr) + f32(gc * gc)))
        clr_m = min(clr_m, f32(np.sqrt(m_d2[-1])))
        hit = hit or (abs(x_r) <= 0.5 and abs(x_c) <= 0.5)
    m_r, m_c, m_d2 = (np.array(v, f32) for v in (m_r, m_c, m_d2))
    if cfg.repulsion == "sum":
        parts = [_terms(g_r, g_c, d2, rho0, eps2), _terms(m_r, m_c, m_d2, rho0, eps2)]
        a_r, a_c, b = (fold(np.concatenate([parts[0][k], parts[1][k], [f32(0)]])) for k in range(3))
    else:
        s_r, s_c, s_b = _nearest(g_r, g_c, d2, rho0, eps2)
        a_r, a_c, b = s_r, s_c, s_b
        if len(moving):
            n_r, n_c, n_b = _nearest(m_r, m_c, m_d2, rho0, eps2)
            a_r, a_c, b = f32(a_r + n_r), f32(a_c + n_c), f32(b + n_b)
    clr_s = min(f32(np.sqrt(d2.min())) if len(d2) else f32(np.sqrt(BIG)), f32(cfg.rho0_max))

    def dist_and_grad(tr, tc):
        v_r, v_c = f32(q_r - tr), f32(q_c - tc)
        n2 = f32(f32(v_r * v_r) + f32(v_c * v_c))
        d = f32(np.sqrt(max(n2, eps2)))
        live = n2 > eps2
        return d, (f32(v_r / d) if live else f32(0)), (f32(v_c / d) if live else f32(0))

    d_goal, gd_r, gd_c = dist_and_grad(goal[0], goal[1])
    if cfg.improved:
        if traj_pt is not None and cfg.rep_goal == "subgoal":
            d_rep, gq_r, gq_c = dist_and_grad(traj_pt[0], traj_pt[1])
        else:
            d_rep, gq_r, gq_c = d_goal, gd_r, gd_c
        s = f32(np.sqrt(d_rep))
        half_b = f32(f32(f32(0.5) * b) * f32(f32(0.5) / s))
        f_r = f32(p["k_rep"] * f32(f32(s * a_r) - f32(half_b * gq_r)))
        f_c = f32(p["k_rep"] * f32(f32(s * a_c) - f32(half_b * gq_c)))
    else:
        f_r, f_c = f32(p["k_rep"] * a_r), f32(p["k_rep"] * a_c)
    goal_gain = p["k_att"]
    if traj_pt is not None:
        v_r, v_c = f32(traj_pt[0] - q_r), f32(traj_pt[1] - q_c)
        if cfg.traj_gain == "goal_scaled":
            gain = f32(p["k_att_tra"] * d_goal)
            extra = f32(f32(f32(0.5) * p["k_att_tra"]) * f32(f32(v_r * v_r) + f32(v_c * v_c)))
            f_r = f32(f32(f_r + f32(gain * v_r)) - f32(extra * gd_r))
            f_c = f32(f32(f_c + f32(gain * v_c)) - f32(extra * gd_c))
        else:
            f_r = f32(f_r + f32(p["k_att_tra"] * v_r))
            f_c = f32(f_c + f32(p["k_att_tra"] * v_c))
        if cfg.goal_attraction == "final":
            goal_gain = p["k_att"] if final else f32(0)
    f_r = f32(f_r + f32(goal_gain * f32(goal[0] - q_r)))
    f_c = f32(f_c + f32(goal_gain * f32(goal[1] - q_c)))
    return f_r, f_c, hit, clr_s, clr_m


def menger(a_r, a_c, b_r, b_c, c_r, c_c) -> np.float32:
    """Three-point curvature ``4 * area / (|ab| |bc| |ca|)``, 0 for a degenerate triple."""
    ab_r, ab_c = f32(b_r - a_r), f32(b_c - a_c)
    bc_r, bc_c = f32(c_r - b_r), f32(c_c - b_c)
    ca_r, ca_c = f32(a_r - c_r), f32(a_c - c_c)
    cross = f32(abs(f32(f32(ab_r * bc_c) - f32(ab_c * bc_r))))
    den = f32(f32(norm(ab_r, ab_c) * norm(bc_r, bc_c)) * norm(ca_r, ca_c))
    return f32(f32(f32(2) * cross) / den) if den > 1e-12 else f32(0)


def _valid(occ, start, goal, p, moving, cfg) -> bool:
    h, w = occ.shape
    positive = ("rho0", "step_apf", "robot_speed", "eps")  # > 0; every other parameter >= 0
    for name, v in p.items():
        if not np.isfinite(v) or v < 0 or (name in positive and v == 0):
            return False
    if p["rho0"] > f32(cfg.rho0_max):
        return False
    for pt in (start, goal):
        c = np.floor(np.asarray(pt, f32) + f32(0.5))
        if not (np.all(np.isfinite(pt)) and 0 <= c[0] < h and 0 <= c[1] < w) or occ[int(c[0]), int(c[1])]:
            return False
    return all(np.all(np.isfinite(m)) and m[4] >= 0 for m in moving)


def rollout(occ, start, goal, params, moving_ends, moving_speed, cfg, traj=None, n_traj=0):
    """One rollout: a dict of the :class:`jaxplan.apf.Rollout` fields (NumPy)."""
    occ = np.asarray(occ, bool)
    p = {k: f32(v) for k, v in params._asdict().items()}
    q = np.asarray(start, f32).copy()
    goal = np.asarray(goal, f32)
    moving = [
        tuple(f32(x) for x in (e[0][0], e[0][1], e[1][0], e[1][1], s))
        for e, s in zip(np.asarray(moving_ends, f32), np.asarray(moving_speed, f32))
    ]
    use_traj = traj is not None
    traj = None if traj is None else np.asarray(traj, f32)
    cap, win = int(cfg.max_steps), int(cfg.stall_window)
    k = 1 if cfg.record == "full" else int(cfg.record_every)
    rows = {"full": cap + 1, "every_k": -(-cap // k) + 1, "none": 1}[cfg.record]
    rec = np.zeros((rows, 2), f32)
    st = dict(t=f32(0), clr_s=f32(np.inf), clr_m=f32(np.inf), length=f32(0), turn=f32(0), max_curv=f32(0))
    prev = q.copy()
    head = np.zeros(2, f32)
    has_head, steps, sub, n_turns = False, 0, 0, 0
    ring = np.zeros((win, 2), f32)
    status = STATUS["OUT_OF_STEPS"]
    if not _valid(occ, start, goal, p, moving, cfg):
        status = STATUS["INVALID_INPUT"]
    else:
        stall = f32(f32(p["stall_ratio"] * f32(win)) * p["step_apf"])
        last = max(n_traj - 1, 0)
        while True:
            traj_pt, final = None, False
            if use_traj:
                pt = traj[min(sub, len(traj) - 1)]
                while sub < last and norm(f32(pt[0] - q[0]), f32(pt[1] - q[1])) < p["rho0_tra"]:
                    sub += 1
                    pt = traj[min(sub, len(traj) - 1)]
                traj_pt, final = pt, sub >= n_traj - 1
            f_r, f_c, hit, clr_s, clr_m = force(occ, q, goal, p, moving, st["t"], traj_pt, final, cfg)
            reached = norm(f32(q[0] - goal[0]), f32(q[1] - goal[1])) <= p["goal_tol"]
            back = ring[steps % win]
            stalled = steps >= win and norm(f32(q[0] - back[0]), f32(q[1] - back[1])) < stall
            ring[steps % win] = q
            end = hit or reached or stalled or steps >= cap
            if cfg.record != "none" and (steps % k == 0 or end):
                rec[steps // k + (0 if steps % k == 0 else 1)] = q
            st["clr_s"], st["clr_m"] = min(st["clr_s"], clr_s), min(st["clr_m"], clr_m)
            if end:
                status = STATUS[
                    "COLLISION" if hit else "OK" if reached else "STALLED" if stalled else "OUT_OF_STEPS"
                ]
                break
            fn = norm(f_r, f_c)
            pos = fn > 1e-12
            safe = fn if pos else f32(1)
            q1 = np.array(
                [
                    f32(q[0] + f32(p["step_apf"] * (f32(f_r / safe) if pos else f32(0)))),
                    f32(q[1] + f32(p["step_apf"] * (f32(f_c / safe) if pos else f32(0)))),
                ],
                f32,
            )
            v = (q1 - q).astype(f32)
            seg = norm(v[0], v[1])
            moved = seg > 1e-6
            dth = f32(0)
            if moved and has_head:
                cross = f32(abs(f32(f32(head[0] * v[1]) - f32(head[1] * v[0]))))
                dth = turn_atan2(cross, f32(f32(head[0] * v[0]) + f32(head[1] * v[1])))
            curv = menger(prev[0], prev[1], q[0], q[1], q1[0], q1[1]) if steps >= 1 else f32(0)
            prev = q
            q = q1
            st["t"] = f32(st["t"] + f32(p["step_apf"] / p["robot_speed"]))
            st["length"] = f32(st["length"] + seg)
            st["turn"] = f32(st["turn"] + dth)
            st["max_curv"] = max(st["max_curv"], curv)
            if moved:
                head = v
            steps += 1
            n_turns += int(dth > f32(cfg.turn_tol))
            has_head = has_head or moved
    if cfg.record == "none":
        traj_out, n_points = q[None].copy(), 1
    else:
        n_points = steps // k + 1 + int(steps % k != 0)
        traj_out = rec[np.minimum(np.arange(rows), n_points - 1)]
    return dict(
        traj=traj_out,
        n_points=n_points,
        steps=steps,
        status=status,
        final=q,
        length=st["length"],
        turn_angle=st["turn"],
        n_turns=n_turns,
        max_curvature=st["max_curv"],
        min_clear_static=st["clr_s"],
        min_clear_moving=st["clr_m"],
        subgoal=sub,
    )
