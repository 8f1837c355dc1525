"""A picture of what a run log holds, drawn with matplotlib (``twinnav log preview``).

Not Foxglove: a stand-in for a quick look (and the docs' figure) that draws the same messages the
shipped Foxglove layout shows, from the file alone. Left, the 3D panel's view from above at one
moment: walls and goal (``/twin/world``), remembered map, obstacle markers, the scan placed by
``/tf``, the path driven (``/odom``), look-ahead and plan. Right, the layout's other panels over
the whole run: ``/twin/mode`` as state bands, ``/twin/clearance`` and ``/cmd_vel``, retraining
progress (``/twin/retraining``) and the human's commands (``/twin/teleop``).

Needs the ``plot`` extra (matplotlib).
"""

from __future__ import annotations

import math
import os
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from twinnav.io import atomic_write
from twinnav.runlog.reader import read_log

MODE_COLOURS = {
    "AUTONOMOUS": "#1e6e28",
    "HALTED": "#c8281e",
    "RETRAINING": "#c87800",
    "HUMAN": "#7828b4",
    "DONE": "#141414",
}


def _yaw(q: Any) -> float:
    return math.atan2(2 * (q.w * q.z + q.x * q.y), 1 - 2 * (q.y * q.y + q.z * q.z))


def collect(path: str | os.PathLike[str]) -> dict[str, list[tuple[float, Any]]]:
    """Every message of the log by topic, as (log time [s], decoded message), in file order."""
    topics: dict[str, list[tuple[float, Any]]] = defaultdict(list)
    for topic, log_time, msg in read_log(path):
        topics[topic].append((log_time * 1e-9, msg))
    return topics


def _last_before(series: list[tuple[float, Any]], t: float) -> Any | None:
    found = None
    for when, msg in series:
        if when > t:
            break
        found = msg
    return found


def _moment(topics: dict, at: float | None, start: float) -> float:
    """The log time shown on the left: ``at`` [s after the start], else the first RETRAINING
    or HUMAN mode, else the last message."""
    if at is not None:
        return start + float(at)
    for when, msg in topics.get("/twin/mode", []):
        if msg.data in ("RETRAINING", "HUMAN"):
            return when
    return max(series[-1][0] for series in topics.values())


def _draw_markers(ax, array: Any) -> None:
    from matplotlib.patches import Circle as CirclePatch
    from matplotlib.patches import Rectangle

    for m in array.markers:
        if m.action != 0:
            continue
        c = (m.color.r, m.color.g, m.color.b, max(0.35, m.color.a))
        x, y = m.pose.position.x, m.pose.position.y
        if m.type == 3:  # CYLINDER
            ax.add_patch(CirclePatch((x, y), m.scale.x / 2, color=c, zorder=2))
        elif m.type == 1:  # CUBE, turned by its yaw about its centre
            yaw = _yaw(m.pose.orientation)
            corner = np.array([x, y]) - _rot(yaw) @ np.array([m.scale.x / 2, m.scale.y / 2])
            ax.add_patch(
                Rectangle(corner, m.scale.x, m.scale.y, angle=math.degrees(yaw), color=c, zorder=2)
            )
        elif m.type == 9 and m.text:
            ax.text(x, y + 0.4, m.text, ha="center", fontsize=8, color="#1f3a93", zorder=5)


def _legend(ax, **options) -> None:
    """A legend, if anything in ``ax`` has a label (a topic the log lacks draws nothing)."""
    if ax.get_legend_handles_labels()[0]:
        ax.legend(**options)


def _rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _draw_map(ax, grid: Any) -> None:
    info = grid.info
    cells = np.asarray(grid.data, dtype=float).reshape(info.height, info.width)
    shown = np.where(cells < 0, np.nan, cells)
    x0, y0 = info.origin.position.x, info.origin.position.y
    extent = (x0, x0 + info.width * info.resolution, y0, y0 + info.height * info.resolution)
    ax.imshow(
        shown, origin="lower", extent=extent, cmap="Greys", vmin=0, vmax=100, alpha=0.5, zorder=1
    )


def _scan_points(scan: Any, tf: Any) -> np.ndarray:
    ranges = np.asarray(scan.ranges, dtype=float)
    angles = scan.angle_min + scan.angle_increment * np.arange(ranges.size)
    ok = np.isfinite(ranges)
    local = np.stack([ranges[ok] * np.cos(angles[ok]), ranges[ok] * np.sin(angles[ok])])
    if tf is None:
        return local.T
    t = tf.transforms[0].transform
    world = _rot(_yaw(t.rotation)) @ local
    return (world + np.array([[t.translation.x], [t.translation.y]])).T


def _top_view(ax, topics: dict, moment: float) -> None:
    world = _last_before(topics.get("/twin/world", []), moment)
    grid = _last_before(topics.get("/twin/map", []), moment)
    if grid is not None:
        _draw_map(ax, grid)
    if world is not None:
        _draw_markers(ax, world)
    obstacles = _last_before(topics.get("/twin/obstacles", []), moment)
    if obstacles is not None:
        _draw_markers(ax, obstacles)
    trail = [
        (m.pose.pose.position.x, m.pose.pose.position.y)
        for when, m in topics.get("/odom", [])
        if when <= moment
    ]
    if trail:
        xy = np.array(trail)
        ax.plot(xy[:, 0], xy[:, 1], color="#3c8cff", lw=1.5, label="/odom (driven)", zorder=3)
        odom = _last_before(topics["/odom"], moment)
        yaw = _yaw(odom.pose.pose.orientation)
        ax.arrow(
            xy[-1, 0],
            xy[-1, 1],
            0.5 * math.cos(yaw),
            0.5 * math.sin(yaw),
            width=0.06,
            color="#3c8cff",
            zorder=4,
        )
    scan = _last_before(topics.get("/scan", []), moment)
    if scan is not None:
        pts = _scan_points(scan, _last_before(topics.get("/tf", []), moment))
        ax.scatter(pts[:, 0], pts[:, 1], s=4, color="#e0b000", label="/scan", zorder=4)
    virtual = [
        (m.pose.position.x, m.pose.position.y)
        for when, m in topics.get("/twin/virtual_pose", [])
        if when <= moment
    ]
    if virtual:
        xy = np.array(virtual)
        ax.plot(
            xy[:, 0], xy[:, 1], ".", ms=5, color="#7828b4", label="/twin/virtual_pose", zorder=6
        )
    for topic, colour in (("/twin/lookahead", "#ff8c00"), ("/twin/path", "#b040ff")):
        path = _last_before(topics.get(topic, []), moment)
        if path is not None and path.poses:
            xy = np.array([(p.pose.position.x, p.pose.position.y) for p in path.poses])
            ax.plot(xy[:, 0], xy[:, 1], color=colour, lw=2, label=topic, zorder=4)
    ax.set_aspect("equal")
    ax.autoscale_view()
    _legend(ax, loc="upper left", fontsize=7)
    ax.set_xlabel("x [m] (odom)")
    ax.set_ylabel("y [m]")


def _mode_bands(ax, topics: dict, start: float, end: float) -> None:
    modes = topics.get("/twin/mode", [])
    for k, (when, msg) in enumerate(modes):
        until = modes[k + 1][0] if k + 1 < len(modes) else end
        colour = MODE_COLOURS.get(msg.data, "#888888")
        ax.axvspan(when - start, max(until - start, when - start + 0.05), color=colour, lw=0)
    for name, colour in MODE_COLOURS.items():
        ax.plot([], [], color=colour, lw=6, label=name)
    ax.legend(loc="upper center", ncol=5, fontsize=7, bbox_to_anchor=(0.5, 1.5))
    ax.set_yticks([])
    ax.set_ylabel("/twin/mode", fontsize=8)


def render_preview(
    path: str | os.PathLike[str], png: str | os.PathLike[str], at: float | None = None
) -> Path:
    """Draw the log at ``path`` into ``png`` (``at``: seconds after the first message for the
    top view; default the first retraining). Returns the PNG's path. ``ValueError`` if the log
    has no messages."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    topics = collect(path)
    if not topics:
        raise ValueError(f"{path}: no messages to draw")
    start = min(series[0][0] for series in topics.values())
    end = max(series[-1][0] for series in topics.values())
    moment = _moment(topics, at, start)
    fig = plt.figure(figsize=(13, 7), dpi=100)
    grid = fig.add_gridspec(4, 2, width_ratios=(1.25, 1), height_ratios=(0.5, 1, 1, 0.1))
    top = fig.add_subplot(grid[:3, 0])
    _top_view(top, topics, moment)
    mode = _last_before(topics.get("/twin/mode", []), moment)
    top.set_title(f"t = {moment - start:.1f} s, mode {mode.data if mode else '?'}", fontsize=10)
    bands = fig.add_subplot(grid[0, 1])
    _mode_bands(bands, topics, start, end)
    plot = fig.add_subplot(grid[1, 1], sharex=bands)
    for topic, get, label in (
        ("/twin/clearance", lambda m: m.data, "clearance [m]"),
        ("/cmd_vel", lambda m: m.twist.linear.x, "v [m/s]"),
        ("/cmd_vel", lambda m: m.twist.angular.z, "omega [rad/s]"),
    ):
        series = topics.get(topic, [])
        if series:
            plot.plot([w - start for w, _ in series], [get(m) for _, m in series], label=label)
    plot.axvline(moment - start, color="k", lw=0.8, ls=":")
    _legend(plot, fontsize=7, loc="upper right")
    progress = fig.add_subplot(grid[2, 1], sharex=bands)
    status = topics.get("/twin/retraining", [])
    if status:
        progress.step(
            [w - start for w, _ in status],
            [m.episodes for _, m in status],
            where="post",
            label="/twin/retraining episodes",
        )
    teleop = topics.get("/twin/teleop", [])
    if teleop:
        human = progress.twinx()
        human.plot(
            [w - start for w, _ in teleop],
            [m.linear.x for _, m in teleop],
            ".",
            ms=3,
            color="#7828b4",
            label="/twin/teleop v [m/s] (right)",
        )
        _legend(human, fontsize=7, loc="lower right")
    _legend(progress, fontsize=7, loc="upper left")
    progress.set_xlabel("time since the log's first message [s]")
    note = fig.add_subplot(grid[3, :])
    note.axis("off")
    note.text(
        0.5,
        0.5,
        f"Rendered by `twinnav log preview` (matplotlib) from {Path(path).name}: "
        "what the MCAP holds, panel by panel as in the shipped Foxglove layout. "
        "Not a Foxglove screenshot.",
        ha="center",
        va="center",
        fontsize=9,
        style="italic",
    )
    fig.tight_layout()
    out = Path(png)
    with atomic_write(out, "wb") as f:
        fig.savefig(f, format="png")
    plt.close(fig)
    return out
