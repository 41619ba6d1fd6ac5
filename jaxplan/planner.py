"""One query on a map of the user's own, with any of the three planners (``jaxplan plan``).

:func:`plan_one` validates the query, runs weighted A* (``"astar"``), APF alone (``"apf"``)
or the fusion (``"hybrid"``) and returns a :class:`PlanReport`: the status, the cost of the
A* path (fusion and A*), the path or the executed trajectory, and the metrics of
:func:`jaxplan.metrics.run_metrics`. A robot radius inflates the map for every planner (the
map border always repels the APF robot like a wall, see :class:`jaxplan.apf.APFConfig`).
:func:`read_moving` reads moving obstacles from a JSON file; :func:`draw_report` draws the
result. Coordinates are ``(row, col)``; ROS maps convert from metres with
:func:`jaxplan.grid.world_to_rc` before calling.
"""

from __future__ import annotations

import functools
import json
import math
import os
from typing import NamedTuple

import jax
import numpy as np
from numpy.typing import ArrayLike

from jaxplan import apf, baselines, grid, hybrid, metrics
from jaxplan.maps import read_document
from jaxplan.memory import check_budget, named_oom, plan_bytes
from jaxplan.search import astar, default_max_path, path_cost
from jaxplan.status import Status, status_name

BASELINES = ("replan", "dwa")
"""The baselines of :mod:`jaxplan.baselines` that :func:`plan_one` runs: A* with replanning
and the dynamic window follower."""
PLANNERS = ("astar", "apf", "hybrid", *BASELINES)
"""The planners :func:`plan_one` runs."""


class PlanReport(NamedTuple):
    """What :func:`plan_one` found (NumPy values)."""

    planner: str
    status: int  # jaxplan.Status
    cost: float  # A* path cost (astar, hybrid), the rollout length (apf); inf if none
    points: np.ndarray  # (n, 2): the grid path (astar) or the executed trajectory (apf, hybrid)
    plan_points: np.ndarray  # (m, 2): the fusion's trajectory points (hybrid), the last A* path
    #   (replan) or the reference path (dwa); else empty
    metrics: dict  # name -> float / int (run_metrics for apf / hybrid, search counts for astar,
    #   baselines.baseline_metrics for replan / dwa)
    occ: np.ndarray  # (H, W) bool: the map the planner used (inflated by the robot radius)
    max_steps: int = 0  # the rollout cap the run had (apf, hybrid; 0 for astar)
    costs: np.ndarray | None = None  # (H, W) float32: the cell costs searched on (cost maps), else None


def read_moving(path) -> tuple[np.ndarray, np.ndarray]:
    """Moving obstacles from JSON: ``{"ends": [[[r0, c0], [r1, c1]], ...], "speed": [v, ...]}``
    (``(row, col)`` cells, speeds in cells per time unit). ``ValueError`` naming the file."""
    name, doc = read_document(path, json.load, json.JSONDecodeError, "JSON")
    if not isinstance(doc, dict) or set(doc) != {"ends", "speed"}:
        raise ValueError(f'{name}: expected an object with exactly the keys "ends" and "speed"')
    try:
        ends = np.asarray(doc["ends"], np.float64)
        speed = np.asarray(doc["speed"], np.float64)
    except (TypeError, ValueError) as e:
        raise ValueError(f"{name}: ends and speed must be numbers ({e})") from None
    if ends.ndim != 3 or ends.shape[1:] != (2, 2) or speed.shape != ends.shape[:1]:
        raise ValueError(
            f"{name}: ends must be M x 2 x 2 and speed M long, got {ends.shape} and {speed.shape}"
        )
    if not (np.all(np.isfinite(ends)) and np.all(np.isfinite(speed)) and np.all(speed >= 0)):
        raise ValueError(f"{name}: ends and speeds must be finite, speeds >= 0")
    return ends.astype(np.float32), speed.astype(np.float32)


def step_cap(length: float, step: float) -> int:
    """The rollout cap for a path of ``length`` cells walked in steps of ``step`` cells.

    Three times the steps the path itself needs, plus 1,000, rounded up to a power of two
    (maps of one shape then share a handful of compiled programs), at least 2,048.

    Args:
        length: the length to travel (the fusion's trajectory points; the straight line
            from start to goal for APF alone).
        step: the APF step length (``APFParams.step_apf``).

    Returns:
        The number of steps.

    >>> step_cap(100.0, 0.05), step_cap(1400.0, 0.05)
    (8192, 131072)
    """
    need = 3.0 * float(length) / float(step) + 1000.0
    return max(2048, 1 << max(0, math.ceil(math.log2(need))))


def baseline_params(
    planner: str, params: hybrid.HybridParams | baselines.ReplanParams | baselines.DWAParams | None, w: float
) -> baselines.ReplanParams | baselines.DWAParams:
    """The parameters a baseline runs with in :func:`plan_one`.

    Args:
        planner: ``"replan"`` or ``"dwa"``.
        params: the baseline's own parameters, or the fusion's (:class:`jaxplan.hybrid.HybridParams`:
            the baseline then moves at the fusion's speed and stops within its goal tolerance:
            ``step`` / ``robot_speed`` / ``goal_tol`` / ``stall_ratio`` of replanning A*,
            ``v_max = robot_speed`` of the dynamic window), or ``None`` for the defaults.
        w: the A* weight (replaces the parameters' ``w``).

    Returns:
        The :class:`jaxplan.baselines.ReplanParams` or :class:`jaxplan.baselines.DWAParams`.

    >>> float(baseline_params("replan", hybrid.default_params(step_apf=0.1), 0.5).step)
    0.10000000149011612
    """
    own = baselines.ReplanParams if planner == "replan" else baselines.DWAParams
    defaults = baselines.replan_defaults if planner == "replan" else baselines.dwa_defaults
    if isinstance(params, own):
        return params._replace(w=np.float32(w))
    if isinstance(params, hybrid.HybridParams):
        a = params.apf
        if planner == "replan":
            speed = dict(
                step=a.step_apf, robot_speed=a.robot_speed, goal_tol=a.goal_tol, stall_ratio=a.stall_ratio
            )
        else:
            speed = dict(v_max=a.robot_speed)
        return defaults(w=w, **{k: float(v) for k, v in speed.items()})
    if params is not None:
        raise ValueError(f"params for the {planner} planner must be {own.__name__} or HybridParams")
    return defaults(w=w)


def _plan_baseline(
    occ, start, goal, planner, w, heuristic, diagonal, robot_radius, moving_ends, moving_speed, max_steps,
    cap_path, params, within_budget, cost=None,
) -> PlanReport:  # fmt: skip
    """:func:`plan_one` for the baselines (``jaxplan.baselines``)."""
    p = baseline_params(planner, params, w)
    s, g = np.asarray(start), np.asarray(goal)
    if planner == "replan":
        step = float(p.step)
        cfg = baselines.ReplanConfig(robot_radius=float(robot_radius), heuristic=heuristic, diagonal=diagonal)
        check = baselines.check_replan_problem
    else:
        step = float(p.v_max) * float(p.dt)
        cfg = baselines.DWAConfig(robot_radius=float(robot_radius), heuristic=heuristic, diagonal=diagonal)
        check = baselines.check_dwa_problem
    cfg = cfg._replace(max_path=cap_path)
    check(occ, s, g, p, moving_ends, moving_speed, cfg, cost)
    # the path is not known yet: room for twice the octile distance (or max_steps)
    d = np.abs(np.asarray(g, np.float64) - np.asarray(s, np.float64))
    steps = max_steps or step_cap(2.0 * (d.max() + (math.sqrt(2.0) - 1.0) * d.min()), step)
    within_budget(cap_path, steps)
    cfg = cfg._replace(max_steps=int(steps))
    me, ms = apf.no_moving(moving_ends, moving_speed)
    res, m = _compiled(planner, cfg)(occ, s, g, p, me, ms, cost)
    m = {k: _py(v) for k, v in m.items()}
    if cost is not None:
        m["integrated_cost"] = _integrated(cost, res.rollout.traj, res.rollout.n_points)
    used = np.asarray(_compiled("inflate", float(robot_radius))(occ))
    pts = np.asarray(res.rollout.traj)[: int(res.rollout.n_points)]
    ref = np.asarray(res.path)[: int(res.path_len)].astype(np.float64)
    return PlanReport(
        planner, int(res.status), float(res.search_cost), pts, ref, m, used, int(steps), costs=cost
    )


_STORE: list = [None]  # (folder, root) of the compiled stages on disk (set_executable_cache), or None


class UnsafeCacheWarning(UserWarning):
    """A compilation cache that jaxplan leaves unused: a folder or file that another user
    owns or that others can write (see :func:`set_executable_cache`), or a jaxlib whose
    loads would log false errors. The run compiles as if it had no cache."""


def set_executable_cache(folder: str | None, root: str | None = None) -> None:
    """Keep :func:`plan_one`'s compiled stages in ``folder`` (None: in this process only).

    JAX's persistent compilation cache skips compiling but still traces and lowers every
    stage (about 1 s each on a 2-core CPU). With this store, a later process that plans on a
    map of the same shape with the same configuration loads the compiled stage itself. An
    entry is keyed by the stage, its configuration, its argument shapes, the jax / jaxlib
    versions, the device, the host CPU (its model and feature flags), ``XLA_FLAGS``, the
    native kernels' availability and the sizes and modification times of jaxplan's own
    files, so a changed library, environment or CPU compiles afresh; an unreadable entry is
    compiled again and replaced. ``jaxplan plan`` uses ``<cache>/<cpu tag>/executables``
    (:func:`jaxplan.cli.cache_dir`).

    An entry is native code read with :mod:`pickle`, so the store is used only while it is
    yours alone: the folders it creates are private (mode 0700), and nothing is loaded from a
    folder (``folder`` and each folder above it up to ``root``) or a file that another user
    owns or that group or others can write. Such a folder gets one
    :class:`UnsafeCacheWarning` and the stages are compiled as if there were no store. Where
    every load would log false warnings (jaxlib before 0.10.2 on a CPU with AVX-512, jaxlib
    0.9.1 and 0.9.2 on any CPU) the store stays off (one warning).

    Args:
        folder: the folder (created when first written), or None to keep nothing on disk.
        root: the top of the cache (default ``folder``): the folders between it and
            ``folder`` are checked too.
    """
    _STORE[0] = None if folder is None else (os.fspath(folder), os.fspath(folder if root is None else root))


def _warn_unsafe(folder: str, reason: str) -> None:
    """One warning per folder: nothing is loaded from it (see :func:`set_executable_cache`)."""
    from jaxplan._cache import unsafe_message, warn_once

    warn_once(folder, unsafe_message(folder, reason), UnsafeCacheWarning)


def _store_folder() -> str | None:
    """The store's folder if it may be used now (warned once where it may not), else None."""
    if _STORE[0] is None:
        return None
    from jaxplan._cache import jaxlib_version, noisy_here, unsafe_reason, warn_once

    folder, root = _STORE[0]
    if noisy_here():
        warn_once(
            folder,
            f"jaxplan: the executable cache {folder} is off: on this CPU, jaxlib {jaxlib_version()} logs "
            "false warnings for every program it loads ('cpu_aot_loader.cc ... SIGILL' or "
            "'pjrt_executable.cc ... Assume version compatibility'); upgrade jax and jaxlib to "
            "0.10.2 or later to use it.",
            UnsafeCacheWarning,
        )
        return None
    if os.path.lexists(folder):
        reason = unsafe_reason(folder, root)
        if reason is not None:
            _warn_unsafe(folder, reason)
            return None
    return folder


@functools.cache
def _environment_key() -> str:
    """What besides the stage decides its compiled program (computed once per process)."""
    import hashlib

    import jaxlib

    from jaxplan import backend

    digest = hashlib.sha256()
    root = os.path.dirname(os.path.abspath(__file__))
    for here, dirs, files in sorted(os.walk(root)):
        dirs.sort()
        for name in sorted(files):
            path = os.path.join(here, name)
            if name.endswith((".py", ".so", ".dylib", ".pyd")):  # a changed file changes its stat
                st = os.stat(path)
                digest.update(f"{os.path.relpath(path, root)}:{st.st_size}:{st.st_mtime_ns}".encode())
    from jaxplan._cache import host_tag

    dev = jax.devices()[0]
    parts = (
        host_tag(),
        jax.__version__,
        jaxlib.__version__,
        dev.platform,
        dev.device_kind,
        os.environ.get("XLA_FLAGS", ""),
        repr(backend.library()),
        bool(jax.config.jax_enable_x64),
        digest.hexdigest(),
    )
    return repr(parts)


class _Stage:
    """One planner stage, jitted, compiled once per argument shapes; with
    :func:`set_executable_cache`, its compiled programs are also kept on disk.

    ``fn`` returns ``(result, metrics dict)`` when ``named`` (the dict comes back in ``fn``'s
    key order: a jitted function returns dicts sorted by key), else any pytree."""

    def __init__(self, key: str, fn, named: bool):
        self.key, self.named = key, named
        self.programs: dict = {}  # signature -> (compiled program, metric names in fn's order)
        if named:
            self.current: list[str] = []

            def flat(*args):
                res, m = fn(*args)
                self.current[:] = list(m)
                return res, tuple(m.values())

            self.jitted = jax.jit(flat)
        else:
            self.jitted = jax.jit(fn)

    def _file(self, sig) -> str | None:
        folder = _store_folder()
        if folder is None:
            return None
        import hashlib

        name = hashlib.sha256(repr((self.key, sig, _environment_key())).encode()).hexdigest()
        return os.path.join(folder, name[:40] + ".bin")

    def _load(self, path: str | None):
        if path is None or not os.path.exists(path):
            return None
        import pickle

        from jax.experimental import serialize_executable

        from jaxplan._cache import open_private

        try:
            fh = open_private(path)  # checked before a byte is unpickled
        except ValueError as e:
            _warn_unsafe(os.path.dirname(path), str(e))
            return None
        except OSError:
            return None
        try:
            with fh:
                payload, in_tree, out_tree, names = pickle.load(fh)
            return serialize_executable.deserialize_and_load(payload, in_tree, out_tree), names
        except Exception:  # noqa: BLE001 (a stale or partial entry: compiled again, replaced)
            return None

    def _save(self, path: str | None, program, names) -> None:
        if path is None:
            return
        import pickle
        import tempfile

        from jax.experimental import serialize_executable

        from jaxplan._cache import make_private, unsafe_reason

        folder = os.path.dirname(path)
        try:
            blob = pickle.dumps((*serialize_executable.serialize(program), names))
            make_private(folder)
            reason = unsafe_reason(folder, _STORE[0][1] if _STORE[0] else None)
            if reason is not None:  # an existing folder above it that others can write
                _warn_unsafe(folder, reason)
                return
            fd, tmp = tempfile.mkstemp(dir=folder, suffix=".tmp")  # mode 0600
            with os.fdopen(fd, "wb") as fh:
                fh.write(blob)
            os.replace(tmp, path)  # whole or absent: a reader never sees part of an entry
        except Exception:  # noqa: BLE001 (a read-only or full disk: the run goes on uncached)
            return

    def _compile(self, args, path: str | None):
        """Compile for ``args``; with a store, past JAX's persistent compilation cache (an
        executable read from that cache does not serialize whole) and into the store."""
        lowered = self.jitted.lower(*args)
        names = list(self.current) if self.named else None
        if path is None:
            return lowered.compile(), names
        from jax.experimental.compilation_cache import compilation_cache

        enabled = jax.config.jax_enable_compilation_cache
        compilation_cache.reset_cache()  # it decides once whether it is used: ask again
        jax.config.update("jax_enable_compilation_cache", False)
        try:
            program = lowered.compile()
        finally:
            jax.config.update("jax_enable_compilation_cache", enabled)
            compilation_cache.reset_cache()
        self._save(path, program, names)
        return program, names

    def _program(self, args):
        leaves, tree = jax.tree.flatten(args)
        sig = (str(tree), tuple((np.shape(x), str(getattr(x, "dtype", type(x).__name__))) for x in leaves))
        stored = False
        if sig not in self.programs:
            path = self._file(sig)
            loaded = self._load(path)
            stored = loaded is not None
            self.programs[sig] = self._compile(args, path) if loaded is None else loaded
        return sig, stored

    def __call__(self, *args):
        sig, stored = self._program(args)
        out = self.programs[sig][0](*args)
        if stored:  # a stored program's first run: any failure compiles it again
            try:
                jax.block_until_ready(out)
            except jax.errors.JaxRuntimeError:
                self.programs[sig] = self._compile(args, self._file(sig))
                out = self.programs[sig][0](*args)
        if not self.named:
            return out
        res, values = out
        return res, dict(zip(self.programs[sig][1], values, strict=True))


@functools.cache
def _compiled(kind: str, config) -> _Stage:
    """One compiled program per planner stage, static configuration and argument shapes."""
    key = repr((kind, config))
    if kind == "inflate":
        return _Stage(key, lambda o: grid.inflate(o, config), named=False)
    if kind == "astar":
        heuristic, diagonal, cap = config
        return _Stage(
            key,
            lambda o, s, g, w: astar(o, s, g, w=w, heuristic=heuristic, diagonal=diagonal, max_path=cap),
            named=False,
        )
    if kind == "astar_cost":
        heuristic, diagonal, cap, rule = config
        return _Stage(
            key,
            lambda o, s, g, w, c: astar(
                o, s, g, w=w, cost=c, heuristic=heuristic, diagonal=diagonal, max_path=cap, cost_rule=rule
            ),
            named=False,
        )
    if kind == "prepare":  # on a cost map, or binary (c is None)
        return _Stage(
            key, lambda o, s, g, p, c: hybrid.prepare(o, s, g, p, config=config, cost=c), named=False
        )
    if kind == "trajectory_cost":
        return _Stage(key, metrics.trajectory_cost, named=False)
    if kind == "follow":

        def follow(o, s, g, pl, p, me, ms):  # the inflated map too: one program less to load
            used = grid.inflate(o, config.robot_radius)
            ro = hybrid.follow(o, s, g, pl, p, me, ms, config=config)
            res = hybrid.combine(pl, ro)
            return (res, used), metrics.run_metrics(used, res, backend=config.backend)

        return _Stage(key, follow, named=True)
    if kind in BASELINES:
        rollout = baselines.replan_rollout if kind == "replan" else baselines.dwa_rollout

        def run_baseline(o, s, g, p, me, ms, c):
            res = rollout(o, s, g, p, me, ms, config=config, cost=c)
            return res, baselines.baseline_metrics(res)

        return _Stage(key, run_baseline, named=True)
    if kind == "apf":

        def run(used, s, g, p, me, ms):
            ro = apf.rollout(used, s, g, p, me, ms, config=config)
            return ro, metrics.run_metrics(used, ro)

        return _Stage(key, run, named=True)
    raise AssertionError(kind)


def plan_one(
    occ: ArrayLike,
    start: ArrayLike | tuple[float, float],
    goal: ArrayLike | tuple[float, float],
    *,
    planner: str = "astar",
    w: float = 0.5,
    heuristic: str = "euclidean",
    diagonal: str = "no_corner_cutting",
    robot_radius: float = 0.0,
    moving_ends: ArrayLike | None = None,
    moving_speed: ArrayLike | None = None,
    max_steps: int | None = None,
    max_path: int | None = None,
    memory: int | None = None,
    params: hybrid.HybridParams | None = None,
    cost: ArrayLike | None = None,
    cost_rule: str = "mean",
) -> PlanReport:
    """Plan one query (see the module docstring).

    Every stage runs as one compiled program per map shape and setting (the persistent
    compilation cache of ``jaxplan plan`` keeps them between runs). The buffers come from the
    problem: the path buffer holds ``max_path`` cells (default
    :func:`jaxplan.search.default_max_path`; when the path does not fit and ``max_path`` was
    not given, the search runs once more with a buffer of ``H * W`` cells), the rollout cap
    is ``max_steps`` (default :func:`step_cap` of the trajectory points' length, or of the
    straight line for ``"apf"``).

    Args:
        occ: the map, ``(H, W)`` bool (``True`` = obstacle) or 0/1 integers.
        start: the start cell (astar, hybrid) or point (apf), ``(row, col)``.
        goal: the goal, the same way.
        planner: ``"astar"``, ``"apf"``, ``"hybrid"``, ``"replan"`` or ``"dwa"``
            (:mod:`jaxplan.baselines`: start and goal cells, ``params`` their own or the
            fusion's, :func:`baseline_params`).
        w: the weight of eq. (8) (astar, hybrid).
        heuristic: the A* heuristic.
        diagonal: the diagonal rule.
        robot_radius: obstacles grow by this radius (cells) for every planner.
        moving_ends: ``(M, 2, 2)`` moving obstacles' segments (apf, hybrid), or ``None``.
        moving_speed: ``(M,)`` their speeds, or ``None``.
        max_steps: the rollout cap, or ``None`` for :func:`step_cap`.
        max_path: the path buffer, or ``None`` (see above).
        memory: the memory budget in bytes, or ``None`` for what the system has available
            (:func:`jaxplan.memory.available_bytes`).
        params: the gains and the search / smoothing values (apf, hybrid; default Table 3,
            e.g. :func:`jaxplan.presets.load`); ``w`` replaces its ``w``.
        cost: a cost map, ``(H, W)`` float32 cell costs (``+inf`` lethal; e.g.
            :func:`jaxplan.maps.cell_costs` of a layer read by :func:`jaxplan.maps.read_costmap`),
            or ``None``. The lethal cells are obstacles for every planner (grown by the robot
            radius). ``"astar"``: the search runs on the costs, the report's ``cost`` and
            ``metrics["integrated_cost"]`` are the path's summed move costs and
            ``metrics["length"]`` its length. ``"hybrid"``: the fusion on the costs
            (:func:`jaxplan.hybrid.hybrid_plan`'s ``cost``); ``"apf"``: the APF, which reads only
            the lethal cells. For both, ``metrics["integrated_cost"]`` is the executed
            trajectory's integrated cost (:func:`jaxplan.path.polyline_cost`), beside the
            plan's ``traj_cost`` (hybrid). The baselines replan (``"replan"``) or follow
            (``"dwa"``) A* paths on the costs (rule ``"mean"``), with the same
            ``metrics["integrated_cost"]``.
        cost_rule: the cost model's rule, ``"mean"`` or ``"entered"`` (:mod:`jaxplan.grid`).

    Returns:
        The :class:`PlanReport`.

    Raises:
        ValueError: bad input, naming it.
        jaxplan.memory.MemoryBudgetError: the run's estimate (:func:`jaxplan.memory.plan_bytes`)
            is above ``memory``, checked before any work, or an allocation failed.

    >>> occ = np.zeros((14, 14), bool); occ[4:10, 7] = True  # doctest: +SLOW
    >>> r = plan_one(occ, (7, 3), (7, 11), planner="hybrid")
    >>> status_name(r.status), r.metrics["steps"] > 0
    ('OK', True)
    """
    if planner not in PLANNERS:
        raise ValueError(f"planner must be one of {PLANNERS}, got {planner!r}")
    if not (math.isfinite(robot_radius) and robot_radius >= 0):
        raise ValueError(f"robot_radius must be >= 0, got {robot_radius!r}")
    if max_steps is not None and int(max_steps) < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps!r}")
    occ = grid.as_occupancy(occ)
    h, w_ = occ.shape
    if cost is not None:
        grid.check_choice(cost_rule, grid.COST_RULES, "cost_rule")
        if planner in BASELINES and cost_rule != "mean":
            raise ValueError(f"the {planner} baseline searches costs with the 'mean' rule, not {cost_rule!r}")
        cost = grid.as_costs(cost, occ.shape)
        occ = occ | np.isinf(cost)  # lethal cells are obstacles, grown by the robot radius
    cap_path = default_max_path(occ.shape) if max_path is None else int(max_path)
    what = f"{planner} plan on a {h} x {w_} map"
    hint = "plan on a smaller or coarser map, or raise the budget (--memory / memory=)"

    def within_budget(path_cells: int, steps: int) -> None:
        check_budget(what, plan_bytes(occ.shape, planner, max_path=path_cells, max_steps=steps), memory, hint)

    within_budget(cap_path, max_steps or 0)
    with named_oom(what, hint):
        if planner in BASELINES:
            return _plan_baseline(
                occ, start, goal, planner, w, heuristic, diagonal, robot_radius, moving_ends, moving_speed,
                max_steps, cap_path, params, within_budget, cost,
            )  # fmt: skip
        if planner != "hybrid":
            used = np.asarray(_compiled("inflate", float(robot_radius))(occ))
            grid.inflate_checked(occ, robot_radius, "robot_radius", inflated=used)
        if planner == "astar":
            if params is not None:
                raise ValueError("params (gains) apply to the apf and hybrid planners")
            return _plan_astar(
                used,
                start,
                goal,
                w,
                heuristic,
                diagonal,
                moving_ends,
                cap_path,
                max_path is None,
                cost,
                cost_rule,
            )
        params = (hybrid.default_params() if params is None else params)._replace(w=np.float32(w))
        cfg = hybrid.HybridConfig(
            apf=apf.APFConfig(max_steps=2048, record="full"),
            robot_radius=float(robot_radius),
            heuristic=heuristic,
            diagonal=diagonal,
            max_path=cap_path,
        )
        step = float(params.apf.step_apf)
        if planner == "apf":
            s, g = np.asarray(start, np.float32), np.asarray(goal, np.float32)
            apf.check_inputs(used, s, g, params.apf, moving_ends, moving_speed, cfg.apf)
            me, ms = apf.no_moving(moving_ends, moving_speed)
            steps = max_steps or step_cap(float(np.hypot(*(g - s))), step)
            within_budget(cap_path, steps)
            acfg = cfg.apf._replace(max_steps=int(steps))
            ro, m = _compiled("apf", acfg)(used, s, g, params.apf, me, ms)
            m = {k: _py(v) for k, v in m.items()}
            if cost is not None:
                m["integrated_cost"] = _integrated(cost, ro.traj, ro.n_points)
            pts = np.asarray(ro.traj)[: int(ro.n_points)]
            return PlanReport(
                planner, int(ro.status), m["length"], pts, np.zeros((0, 2)), m, used, int(steps), costs=cost
            )
        s, g = np.asarray(start), np.asarray(goal)
        if cost is not None:
            cfg = cfg._replace(cost_rule=cost_rule)
        hybrid.check_problem(occ, s, g, params, moving_ends, moving_speed, cfg, cost)
        me, ms = apf.no_moving(moving_ends, moving_speed)
        pl = _compiled("prepare", cfg)(occ, s, g, params, cost)
        if int(pl.search_status) == Status.PATH_OVERFLOW and max_path is None and cap_path < h * w_:
            cap_path = h * w_  # the path did not fit the default buffer: once more, with room for any
            within_budget(cap_path, 0)
            cfg = cfg._replace(max_path=cap_path)
            pl = _compiled("prepare", cfg)(occ, s, g, params, cost)
        steps = max_steps or step_cap(float(pl.traj_length), step)
        within_budget(cap_path, steps)
        cfg = cfg._replace(apf=cfg.apf._replace(max_steps=int(steps)))
        (res, used), m = _compiled("follow", cfg)(occ, s, g, pl, params.apf, me, ms)
        used = np.asarray(used)
        m = {k: _py(v) for k, v in m.items()}
        if cost is not None:  # the lethal cells are in occ: the rollout needs no costs
            m["traj_cost"] = _integrated(cost, res.traj_points, res.n_traj)
            m["integrated_cost"] = _integrated(cost, res.rollout.traj, res.rollout.n_points)
        pts = np.asarray(res.rollout.traj)[: int(res.rollout.n_points)]
        plan_pts = np.asarray(res.traj_points)[: int(res.n_traj)]
        return PlanReport(
            planner, int(res.status), float(res.search_cost), pts, plan_pts, m, used, int(steps), costs=cost
        )


def _integrated(cost, points, n) -> float:
    """The integrated cost of the first ``n`` points (:func:`jaxplan.metrics.trajectory_cost`)."""
    return float(_compiled("trajectory_cost", None)(cost, points, np.int32(n)))


def _plan_astar(
    used, start, goal, w, heuristic, diagonal, moving_ends, cap, grow, cost=None, cost_rule="mean"
) -> PlanReport:
    """A* on the inflated map ``used`` with a path buffer of ``cap`` cells (``grow``: once
    more with ``H * W`` if the path does not fit), on the cell costs ``cost`` if given."""
    if moving_ends is not None:
        raise ValueError("moving obstacles need the apf or hybrid planner")
    s = grid.check_cell(used, np.asarray(start), "start")
    g = grid.check_cell(used, np.asarray(goal), "goal")

    def run(path_cells):
        if cost is None:
            return _compiled("astar", (heuristic, diagonal, path_cells))(used, s, g, np.float32(w))
        key = (heuristic, diagonal, path_cells, cost_rule)
        return _compiled("astar_cost", key)(used, s, g, np.float32(w), cost)

    res = run(cap)
    if int(res.status) == Status.PATH_OVERFLOW and grow and cap < used.size:
        res = run(used.size)
    n = int(res.path_len)
    ok = int(res.status) == Status.OK
    m = {
        "path_len": n,
        "expanded": int(res.expanded),
        "generated": int(res.generated),
        "length": float(path_cost(res.path, res.path_len)) if ok else float("inf"),
    }
    if cost is not None:
        m["integrated_cost"] = float(res.cost) if ok else float("inf")
    pts = np.asarray(res.path)[:n] if ok else np.zeros((0, 2), np.int32)
    total = m.get("integrated_cost", m["length"])
    return PlanReport("astar", int(res.status), total, pts, np.zeros((0, 2)), m, used, costs=cost)


def _py(v):
    a = np.asarray(v)
    return a.item() if a.dtype.kind in "iub" else float(a)


def draw_report(
    report: PlanReport, path, *, start=None, goal=None, moving_ends=None, moving_speed=None
) -> list[str]:
    """A figure of the report: the map, the path or trajectory, the fusion's trajectory
    points, the moving obstacles' segments; PNG (and PDF when ``path`` ends in .pdf)."""
    from jaxplan import plot
    from jaxplan._optional import require

    matplotlib_figure = require("matplotlib.figure", "figures")

    fig = matplotlib_figure.Figure(figsize=(5, 5))
    ax = fig.add_subplot()
    plot.draw_map(ax, report.occ, paper_ticks=False)
    if report.costs is not None:  # the cost layer under the path
        plot.draw_costs(ax, report.costs, report.occ)
    if len(report.plan_points):
        label = "A* path" if report.planner in BASELINES else "trajectory points"
        plot.draw_path(ax, report.plan_points, color="#7b2cbf", label=label, lw=1.0, ls="--")
    color = plot.COLORS["path"] if report.planner == "astar" else plot.COLORS["traj"]
    plot.draw_path(ax, report.points, color=color, label="path" if report.planner == "astar" else "robot")
    if start is not None and goal is not None:
        plot.draw_endpoints(ax, start, goal)
    if moving_ends is not None:
        for seg in np.asarray(moving_ends):
            ax.plot(seg[:, 1], seg[:, 0], color=plot.COLORS["moving"], lw=3, alpha=0.5)
    ax.set_title(f"{report.planner}: {status_name(report.status)}", fontsize=9)
    ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.05), ncol=3, frameon=False)
    os.makedirs(os.path.dirname(os.path.abspath(os.fspath(path))), exist_ok=True)
    fig.savefig(path, dpi=150, bbox_inches="tight")
    return [os.fspath(path)]


__all__ = [
    "BASELINES",
    "PLANNERS",
    "baseline_params",
    "PlanReport",
    "UnsafeCacheWarning",
    "draw_report",
    "plan_one",
    "read_moving",
    "set_executable_cache",
    "step_cap",
]
