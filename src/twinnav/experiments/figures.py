"""The figures of ``twinnav reproduce``: training rewards, trajectories per scene, a mode timeline.

Methods keep one colour in every figure (:data:`twinnav.sim.render.METHOD_COLOURS`: blue,
purple, near-black), none of them the red and green of near and far obstacles or the goal's
gold. A trajectory that did not reach the goal is marked where it ended: a cross for a
collision, a clock for a time-out, a "?" for a mission that needed the operator. PNGs are drawn
at 150 dpi (charts) and 48 px/m (trajectories), legible on a slide.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from twinnav.experiments.missions import DEFAULT_MODEL
from twinnav.io import atomic_write
from twinnav.sim.render import MARKERS, METHOD_COLOURS, Frame, draw, save_png
from twinnav.sim.scenario import Box, Circle, Scenario, scenario_name
from twinnav.sim.worlds import load_scenario

__all__ = ["hex_colour", "paper_figures", "trajectory_frame"]

TRAJECTORY_SCALE = 48.0  # [px/m]
DPI = 150
MARK_NAMES = {
    "collision": "X collision",
    "timeout": "clock time-out",
    "operator-needed": "? operator",
}


def hex_colour(rgb) -> str:
    return "#{:02x}{:02x}{:02x}".format(*rgb)


def paper_figures(out: Path, missions: list[dict], scenarios, model, methods, labels) -> dict:
    """Write the PNGs into ``out``; return {title: file name} for the README."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = {}
    _training(plt, out, missions, model, labels)
    figs["Training rewards"] = "training.png"
    for sc in scenarios:
        sc_name = scenario_name(sc)
        name = f"trajectories-{sc_name}.png"
        save_png(draw(trajectory_frame(sc, missions, methods, labels), TRAJECTORY_SCALE),
                 out / name)  # fmt: skip
        figs[f"Trajectories on {sc_name}"] = name
    if _timeline(plt, out, missions):
        figs["Mode timeline of one retraining"] = "timeline.png"
    return figs


def trajectory_frame(sc_name: str, missions: list[dict], methods, labels, seed: int = 0) -> Frame:
    """The scene with each method's trajectory (seed ``seed``) and its failure marked."""
    sc = sc_name if isinstance(sc_name, Scenario) else load_scenario(sc_name)
    sc_name = sc.name
    paths, marks, seen = [], [], set()
    for m in methods:
        d = next((d for d in missions if d["scenario"] == sc_name and d["method"] == m
                  and d["seed"] == seed), None)  # fmt: skip
        if not d or not d["trajectory"]:
            continue
        col = METHOD_COLOURS[m]
        pts = [tuple(p[:2]) for p in d["trajectory"]]
        paths.append((pts, col))
        outcome = str(d["outcome"])
        if outcome in MARKERS:
            x, y = pts[-1]
            while any(abs(x - q[0][0]) < 0.75 and abs(y - q[0][1]) < 0.75 for q in marks):
                x += 0.85  # two ends at one place: the second mark beside the first
            marks.append(((x, y), outcome, col))
            seen.add(outcome)
    legend = [(labels.get(m, m), METHOD_COLOURS[m]) for m in methods]
    marked = ", ".join(MARK_NAMES[k] for k in MARKERS if k in seen)
    return Frame(
        sc.width,
        sc.height,
        [o for o in sc.obstacles if isinstance(o, Circle)],
        [o for o in sc.obstacles if isinstance(o, Box)],
        [Circle(m.x, m.y, m.radius) for m in sc.dynamic],
        sc.robot,
        sc.goal,
        extra_paths=paths,
        markers=marks,
        legend=legend,
        caption=f"{sc_name}, seed {seed}" + (f" (failures: {marked})" if marked else ""),
        draw_robot=False,
    )


def _training(plt, out: Path, missions, model, labels) -> None:
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), dpi=DPI)
    curve = _pretraining_curve(model)
    if curve is not None:
        ep, ret = curve
        k = min(50, len(ret))
        axes[0].plot(ep, ret, color="#c8d3e6", lw=0.5)
        axes[0].plot(ep[k - 1 :], np.convolve(ret, np.ones(k) / k, "valid"),
                     color=hex_colour(METHOD_COLOURS["td3"]), lw=2,
                     label=f"TD3 pre-training (mean of {k})")  # fmt: skip
        axes[0].legend(loc="lower right")
    axes[0].set(title="Phase 1: pre-training (shared by all methods)", xlabel="episode",
                ylabel="return")  # fmt: skip
    for m in ("td3dt", "hitl"):
        rets = [x for d in missions if d["method"] == m for r in d["retrainings"]
                for x in r.get("episode_returns", [])]  # fmt: skip
        if rets:
            k = min(20, len(rets))
            axes[1].plot(np.convolve(rets, np.ones(k) / k, "valid"),
                         color=hex_colour(METHOD_COLOURS[m]), lw=2,
                         label=f"{labels.get(m, m)} (mean of {k})")  # fmt: skip
    axes[1].set(title="Retraining in the twin", xlabel="retraining episode", ylabel="return")
    if axes[1].get_legend_handles_labels()[0]:
        axes[1].legend(loc="best")
    for a in axes:
        a.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_write(out / "training.png") as f:
        fig.savefig(f, format="png")
    plt.close(fig)


def _timeline(plt, out: Path, missions) -> bool:
    d = next((d for d in missions if d["method"] == "hitl" and d["retrainings"]), None)
    if d is None:
        return False
    fig, ax = plt.subplots(figsize=(9, 2.4), dpi=DPI)
    levels = {"AUTONOMOUS": 0, "HALTED": 1, "RETRAINING": 2, "HUMAN": 3, "DONE": 0}
    xs, ys = [0.0], [0]
    for t in d["transitions"]:
        xs += [t["time_s"], t["time_s"]]
        ys += [ys[-1], levels.get(t["to"], 0)]
    ax.plot(xs, ys, color=hex_colour(METHOD_COLOURS["hitl"]))
    ax.set_yticks(range(4), ["AUTONOMOUS", "HALTED", "RETRAINING", "HUMAN"])
    ax.set(xlabel="mission time [s]", title=f"Modes: hitl on {d['scenario']}, seed {d['seed']}")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    with atomic_write(out / "timeline.png") as f:
        fig.savefig(f, format="png")
    plt.close(fig)
    return True


def _pretraining_curve(model):
    base = Path(model) if model else DEFAULT_MODEL
    for p in (base / "metrics.csv", base.parent / "metrics.csv"):
        if p.is_file():
            with open(p, newline="") as f:
                rows = list(csv.DictReader(f))
            if rows:
                return (
                    np.array([int(r["episode"]) for r in rows]),
                    np.array([float(r["return"]) for r in rows]),
                )
    return None
