"""Matplotlib drawing helpers: maps, search sets, paths, trajectories, sweep results.

Every helper draws on a given ``Axes`` in the map's own frame: the x axis is the column,
the y axis the row (row 0 on top, as the array is stored), cell centres at integers. Tick
labels can show the paper's 1-based Cartesian coordinates (``paper_ticks=True``).

Importing this module leaves matplotlib's backend alone: a notebook keeps its inline backend
(figures show), and a script or CLI without a display gets matplotlib's automatic headless
fallback (Agg); code that needs a particular backend selects it in its own ``main``.
"""

from __future__ import annotations

import numpy as np

from jaxplan import grid
from jaxplan._optional import require

plt = require("matplotlib.pyplot", "jaxplan.plot and the figures")
ListedColormap = require("matplotlib.colors", "jaxplan.plot and the figures").ListedColormap

COLORS = {
    "obstacle": "#222222",
    "virtual": "#8ecae6",  # virtual obstacles added by preprocessing (paper: light blue)
    "closed": "#90be6d",  # expanded nodes (paper: green circles)
    "opened": "#f9c74f",  # generated, never expanded
    "path": "#1d4ed8",
    "traj": "#d62828",
    "moving": "#e63946",
    "start": "#2a9d8f",
    "goal": "#e76f51",
}
"""Colours (shared by all figures so they read the same way)."""


def _np(a):
    return None if a is None else np.asarray(a)


def draw_map(ax, occ, *, virtual=None, paper_ticks: bool = True, grid_lines: bool = True):
    """Obstacles in dark grey, optional virtual obstacles (``virtual & ~occ``) in light blue."""
    occ = _np(occ).astype(bool)
    h, w = occ.shape
    img = np.zeros((h, w), dtype=np.uint8)
    if virtual is not None:
        img[_np(virtual).astype(bool) & ~occ] = 1
    img[occ] = 2
    cmap = ListedColormap(["white", COLORS["virtual"], COLORS["obstacle"]])
    # one byte per cell, and resampled to the figure's pixels before it is coloured: colouring
    # the whole map first ("rgba", matplotlib's choice when it shrinks an image 3x or more)
    # held it as float RGBA, 640 MB more at the peak for a 3000 x 3000 map; nearest sampling
    # picks the same cells either way
    ax.imshow(
        img,
        cmap=cmap,
        vmin=0,
        vmax=2,
        extent=(-0.5, w - 0.5, h - 0.5, -0.5),
        interpolation="nearest",
        interpolation_stage="data",
    )
    if grid_lines and max(h, w) <= 64:
        ax.set_xticks(np.arange(-0.5, w, 1), minor=True)
        ax.set_yticks(np.arange(-0.5, h, 1), minor=True)
        ax.grid(which="minor", color="#cccccc", linewidth=0.4)
        ax.tick_params(which="minor", length=0)
    if paper_ticks and max(h, w) <= 64:
        step = 1 if max(h, w) <= 20 else 5
        cols = np.arange(0, w, step if w <= 12 or step > 1 else 2)  # labels that do not touch
        rows = np.arange(h - 1, -1, -step)
        ax.set_xticks(cols, [str(grid.rc_to_paper(0, c, h)[0]) for c in cols], fontsize=6)
        ax.set_yticks(rows, [str(grid.rc_to_paper(r, 0, h)[1]) for r in rows], fontsize=6)
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    return ax


def draw_costs(ax, costs, occ=None, *, cmap: str = "YlOrBr", colorbar: bool = True):
    """The finite cell costs of a cost map as a colour layer over :func:`draw_map` (free cells of
    the least cost transparent, obstacles and lethal cells left to the map), with a colour bar."""
    c = _np(costs).astype(np.float32)
    h, w = c.shape
    hide = ~np.isfinite(c) if occ is None else (~np.isfinite(c) | _np(occ).astype(bool))
    finite = c[~hide]
    lo = float(finite.min()) if finite.size else 0.0
    hi = float(finite.max()) if finite.size else 1.0
    shown = np.ma.masked_where(hide | (c <= lo), c)
    im = ax.imshow(
        shown,
        cmap=cmap,
        vmin=lo,
        vmax=max(hi, lo + 1e-6),
        alpha=0.8,
        extent=(-0.5, w - 0.5, h - 0.5, -0.5),
        interpolation="nearest",
        interpolation_stage="data",
    )
    if colorbar:
        ax.figure.colorbar(im, ax=ax, fraction=0.046, pad=0.04, label="cell cost")
    return im


def draw_search(ax, closed=None, opened=None, *, size: float = 14):
    """Expanded nodes (green) and generated-but-not-expanded nodes (yellow) as dots."""
    if opened is not None:
        op = _np(opened).astype(bool)
        if closed is not None:
            op = op & ~_np(closed).astype(bool)
        r, c = np.nonzero(op)
        ax.scatter(c, r, s=size, color=COLORS["opened"], edgecolors="none", label="generated", zorder=3)
    if closed is not None:
        r, c = np.nonzero(_np(closed).astype(bool))
        ax.scatter(c, r, s=size, color=COLORS["closed"], edgecolors="none", label="expanded", zorder=3)
    return ax


def draw_path(ax, path, n=None, *, color=None, label="path", lw=1.8, marker=None, **kw):
    """A ``(P, 2)`` (row, col) path, the first ``n`` points (padding ignored)."""
    p = _np(path)
    n = len(p) if n is None else int(n)
    p = p[:n]
    if n == 0:
        return ax
    ax.plot(
        p[:, 1], p[:, 0], color=color or COLORS["path"], lw=lw, label=label, marker=marker, zorder=4, **kw
    )
    return ax


def draw_endpoints(ax, start, goal, *, size: float = 60):
    """Mark the start (a dot) and the goal (a star) of a ``(row, col)`` problem on ``ax``."""
    s, g = _np(start), _np(goal)
    ax.scatter([s[1]], [s[0]], s=size, marker="o", color=COLORS["start"], zorder=6, label="start")
    ax.scatter([g[1]], [g[0]], s=size * 1.4, marker="*", color=COLORS["goal"], zorder=6, label="goal")
    return ax


def draw_moving(ax, positions, *, alpha=1.0, label="moving obstacle", radius=0.45):
    """Moving obstacles at one time stamp: ``(M, 2)`` (row, col) centres as red discs."""
    pos = _np(positions)
    for i, (r, c) in enumerate(pos):
        ax.add_patch(
            plt.Circle(
                (c, r), radius, color=COLORS["moving"], alpha=alpha, zorder=5, label=label if i == 0 else None
            )
        )
    return ax


def new_figure(n: int = 1, *, size: float = 3.6, ncols: int | None = None):
    """A row (or grid) of ``n`` square axes."""
    ncols = n if ncols is None else ncols
    nrows = int(np.ceil(n / ncols))
    fig, axes = plt.subplots(
        nrows, ncols, figsize=(size * ncols, size * nrows + 0.3), squeeze=False, layout="constrained"
    )
    axes = axes.ravel()
    for ax in axes[n:]:
        ax.axis("off")
    return fig, axes[:n]


def save(fig, out_dir, name: str, *, pdf: bool = True) -> list[str]:
    """Save ``name.png`` (and ``name.pdf``) under ``out_dir``; returns the paths written."""
    import os

    os.makedirs(out_dir, exist_ok=True)
    paths = [os.path.join(out_dir, f"{name}.png")]
    fig.savefig(paths[0], dpi=150, bbox_inches="tight")
    if pdf:
        paths.append(os.path.join(out_dir, f"{name}.pdf"))
        fig.savefig(paths[1], bbox_inches="tight", metadata={"CreationDate": None})  # the same bytes each run
    plt.close(fig)
    return paths


def sweep_heatmap(
    ax,
    values,
    xs,
    ys,
    *,
    xlabel: str,
    ylabel: str,
    title: str = "",
    fmt: str = "{:.2f}",
    cmap="viridis",
    vmin=None,
    vmax=None,
):
    """A 2-D parameter-sweep summary (``values[len(ys), len(xs)]``) with annotated cells."""
    v = _np(values)
    im = ax.imshow(v, origin="lower", cmap=cmap, aspect="auto", vmin=vmin, vmax=vmax)
    lo = np.nanmin(v) if vmin is None else vmin
    hi = np.nanmax(v) if vmax is None else vmax
    ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs], fontsize=7)
    ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys], fontsize=7)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    if title:
        ax.set_title(title, fontsize=9)
    if v.size <= 100:
        for i in range(v.shape[0]):
            for j in range(v.shape[1]):
                light = (v[i, j] - lo) > 0.6 * (hi - lo)
                ax.text(
                    j,
                    i,
                    fmt.format(v[i, j]),
                    ha="center",
                    va="center",
                    fontsize=7,
                    color="black" if light else "white",
                )
    plt.colorbar(im, ax=ax, fraction=0.046, pad=0.04)
    return ax


__all__ = [
    "COLORS",
    "draw_endpoints",
    "draw_costs",
    "draw_map",
    "draw_moving",
    "draw_path",
    "draw_search",
    "new_figure",
    "save",
    "sweep_heatmap",
]


def _wrap_to(text_artist, renderer, max_width: float) -> None:
    """Break ``text_artist``'s text at spaces into lines no wider than ``max_width`` pixels
    (a word wider than that stays whole on its line)."""
    lines = []
    for paragraph in text_artist.get_text().split("\n"):
        line = ""
        for word in paragraph.split(" "):
            trial = f"{line} {word}" if line else word
            text_artist.set_text(trial)
            if line and text_artist.get_window_extent(renderer).width > max_width:
                lines.append(line.rstrip())
                line = word
            else:
                line = trial
        lines.append(line.rstrip())
    text_artist.set_text("\n".join(lines))


def check_frames(frames: int) -> int:
    """The number of frames of an animation, checked.

    Args:
        frames: the number asked for (fewer are drawn when the rollout has fewer positions).

    Returns:
        ``frames`` as an ``int``.

    Raises:
        ValueError: not an integer >= 1.

    >>> check_frames(0)
    Traceback (most recent call last):
    ...
    ValueError: frames must be an integer >= 1, got 0
    """
    if isinstance(frames, bool) or not isinstance(frames, (int, np.integer)) or frames < 1:
        raise ValueError(f"frames must be an integer >= 1, got {frames!r}")
    return int(frames)


def _packed(canvas) -> np.ndarray:
    """A copy of an Agg canvas's pixels, ``(H, W)`` uint32, one RGBA pixel each (R in the low byte)."""
    return np.asarray(canvas.buffer_rgba()).view("<u4")[..., 0].copy()


def _one_palette(still: np.ndarray, frames: list[np.ndarray]) -> tuple[list[np.ndarray], list[int]]:
    """Index the frames of an animation (:func:`_packed` pixels) on one palette of at most
    256 colours (GIF's), each pixel on its nearest entry; ``still`` is the background they
    were drawn on, so only the pixels that differ from it are looked up per frame. The
    palette is Pillow's median cut of a few frames, with the figure's own colours (white, the
    grid, :data:`COLORS`) put in exactly (Pillow's own mapping onto a palette is approximate:
    white came out 252, 252, 252)."""
    from PIL import Image

    def rgb(keys):  # (...,) packed -> (..., 3) int64
        return np.stack([keys & 255, (keys >> 8) & 255, (keys >> 16) & 255], axis=-1).astype(np.int64)

    sample = np.concatenate(frames[:: max(1, len(frames) // 8)] + frames[-1:])
    cut = Image.fromarray(rgb(sample).astype(np.uint8)).quantize(
        256, method=Image.Quantize.MEDIANCUT, dither=Image.Dither.NONE
    )
    entries = np.asarray(cut.getpalette()[:768], np.int64).reshape(-1, 3)
    for c in ["#ffffff", "#cccccc", *COLORS.values()]:
        exact = np.array([int(c[k : k + 2], 16) for k in (1, 3, 5)])
        entries[np.argmin(((entries - exact) ** 2).sum(axis=1))] = exact

    def nearest(keys):  # (n,) packed -> (n,) uint8 palette indices, each colour looked up once
        colours, where = np.unique(keys, return_inverse=True)
        best = np.argmin(((rgb(colours)[:, None, :] - entries[None]) ** 2).sum(axis=2), axis=1)
        return best.astype(np.uint8)[where.ravel()]

    base = nearest(still.ravel()).reshape(still.shape)
    out = []
    for f in frames:
        k = base.copy()
        changed = f != still
        k[changed] = nearest(f[changed])
        out.append(k)
    return out, entries.astype(np.uint8).ravel().tolist()


def animate_rollout(
    path,
    occ,
    traj,
    n_points,
    *,
    start=None,
    goal=None,
    traj_points=None,
    n_traj=None,
    moving_ends=None,
    moving_speed=None,
    dt: float = 0.05,
    record_every: int = 1,
    frames: int = 120,
    fps: int = 20,
    title: str = "",
    virtual=None,
    rho0_tra: float = 1.0,
    paper_ticks: bool = True,
) -> list[str]:
    """Write an animation of a rollout: the robot's track, the moving obstacles and the
    current sub-goal.

    ``traj``/``n_points``: the recorded positions (``Rollout.traj`` with ``record="full"`` or
    ``"every_k"``; ``record_every`` is that k, so frame times are right); ``traj_points``:
    the fusion's trajectory points (dashed). The current sub-goal is replayed with the
    engine's rule (advance while the point is within ``rho0_tra`` of the robot), exact for a
    full record and at the recorded positions only for ``every_k``. ``moving_*`` and ``dt``
    (= ``step_apf / robot_speed``): the moving obstacles' motion; ``paper_ticks``: the
    paper's 1-based tick labels (else ``(row, col)`` cells); ``title`` (with the time stamp
    after it) is broken into lines that fit the figure. Writes ``path`` as a GIF (Pillow)
    and, when ``ffmpeg`` is on the PATH, an MP4 beside it; returns the files written.

    The map, the grid, the ticks and the legend are drawn and laid out once; each frame
    redraws only the moving parts on a copy of that background (blitting), so a frame costs
    a few milliseconds however many cells and ticks the map has.
    """
    import os
    import shutil
    import subprocess

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from PIL import Image

    from jaxplan.apf import moving_positions

    check_frames(frames)
    tr = _np(traj)[: int(n_points)]
    subgoal = np.zeros(len(tr), int)
    if traj_points is not None:
        tp_all = _np(traj_points)[: int(n_traj if n_traj is not None else len(traj_points))]
        j = 0
        for i, q in enumerate(tr):
            while j < len(tp_all) - 1 and np.linalg.norm(tp_all[j] - q) < rho0_tra:
                j += 1
            subgoal[i] = j
    sel = np.unique(np.linspace(0, len(tr) - 1, min(int(frames), len(tr))).round().astype(int))
    fig, (ax,) = new_figure(1, size=4.2)
    fig.set_dpi(100)
    canvas = FigureCanvasAgg(fig)  # blitting needs Agg's buffer, whatever pyplot's backend is
    draw_map(ax, occ, virtual=virtual, paper_ticks=paper_ticks)
    tp = None
    if traj_points is not None:
        tp = _np(traj_points)[: int(n_traj if n_traj is not None else len(traj_points))]
        ax.plot(tp[:, 1], tp[:, 0], "--", color="#7b2cbf", lw=1.0, label="trajectory points", zorder=3)
    if start is not None and goal is not None:
        draw_endpoints(ax, start, goal)
    (line,) = ax.plot([], [], color=COLORS["traj"], lw=1.6, label="robot", zorder=5)
    (robot,) = ax.plot([], [], "o", color=COLORS["traj"], ms=5, zorder=6)
    (sub,) = ax.plot([], [], "x", color="#7b2cbf", ms=8, mew=2, label="current sub-goal", zorder=6)
    discs = []
    if moving_ends is not None and len(_np(moving_ends)):
        for _ in range(len(_np(moving_ends))):
            c = plt.Circle((0, 0), 0.45, color=COLORS["moving"], zorder=5)
            ax.add_patch(c)
            discs.append(c)
    ax.legend(fontsize=6, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=3, frameon=False)

    def stamp(i):
        return f"t = {i * record_every * dt:.2f}"

    # The title, broken into lines that fit where the layout puts it, with a last line held
    # for the time stamp; the layout is computed once and frozen (a relayout per frame was
    # most of the time), and only the stamp is drawn per frame, not the whole title.
    text = ax.set_title(title, fontsize=8)
    _wrap_to(text, canvas.get_renderer(), 0.9 * fig.bbox.width)  # centred over the axes, which the
    # tick labels push right of the figure's centre by less than 5 % of its width
    text.set_text(f"{text.get_text()}\n{stamp(sel[-1])}" if title else stamp(sel[-1]))
    moving = [line, robot, sub, *discs]
    for a in moving:
        a.set_animated(True)
    fig.get_layout_engine().execute(fig)  # the layout, without drawing, then kept
    fig.set_layout_engine("none")
    held = text.get_window_extent(canvas.get_renderer())  # its last line: the stamp's place
    x, y = (held.x0 + held.x1) / 2 / fig.bbox.width, held.y0 / fig.bbox.height
    clock = fig.text(x, y, "", fontsize=8, ha="center", va="bottom", animated=True)
    text.set_text(text.get_text().rsplit("\n", 1)[0] + "\n" if title else "")
    canvas.draw()  # the background: everything but the moving parts and the stamp
    background = canvas.copy_from_bbox(fig.bbox)
    moving.append(clock)
    size = canvas.get_width_height()
    still = _packed(canvas)  # the background's pixels
    images = []
    for i in sel:
        line.set_data(tr[: i + 1, 1], tr[: i + 1, 0])
        robot.set_data([tr[i, 1]], [tr[i, 0]])
        if tp is not None:
            sub.set_data([tp[subgoal[i], 1]], [tp[subgoal[i], 0]])
        if discs:
            pos = np.asarray(moving_positions(moving_ends, moving_speed, i * record_every * dt))
            for c, p in zip(discs, pos):
                c.center = (p[1], p[0])
        clock.set_text(stamp(i))
        canvas.restore_region(background)
        for a in moving:
            fig.draw_artist(a)
        images.append(_packed(canvas))
    plt.close(fig)
    indexed, palette = _one_palette(still, images)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    written = [os.fspath(path)]
    gif = [Image.fromarray(k, "P") for k in indexed]
    for im in gif:
        im.putpalette(palette)
    gif[0].save(path, save_all=True, append_images=gif[1:], duration=int(1000 / fps), loop=0)
    if shutil.which("ffmpeg"):
        mp4 = os.path.splitext(os.fspath(path))[0] + ".mp4"
        cmd = ["ffmpeg", "-y", "-loglevel", "error", "-f", "rawvideo", "-pix_fmt", "rgba"]
        cmd += ["-s", f"{size[0]}x{size[1]}", "-r", str(fps), "-i", "-"]
        cmd += ["-vf", "pad=ceil(iw/2)*2:ceil(ih/2)*2:color=white", "-pix_fmt", "yuv420p", mp4]
        subprocess.run(cmd, input=b"".join(im.tobytes() for im in images), check=True)
        written.append(mp4)
    return written
