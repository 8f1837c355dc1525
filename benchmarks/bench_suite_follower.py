"""An ideal subgoal follower on the suite: what the map and the planner alone can do.

    PYTHONPATH=src python benchmarks/bench_suite_follower.py [--worlds 12] [--seed 0]

A point robot with a 360-beam, 10 m lidar (exact ranges, by sphere tracing the true geometry)
folds every sweep into an :class:`OccupancyMap`, asks the :class:`GlobalPlanner` for a subgoal
and drives straight at it, 0.25 m per cycle, up to 800 cycles. Walkers are left out (this
measures getting out of static dead ends, not avoiding people). Per family it prints worlds
reached, the smallest true clearance met, replans per world and the driven length over the
length of the path planned on the true map (about 1: no detour for not knowing the map; below 1
where driving straight at subgoals cuts the planned path's corners).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from twinnav.planning import GlobalPlanner
from twinnav.sim.geometry import clearance
from twinnav.sim.suite import family_names, plan_static, suite_worlds
from twinnav.twin.occupancy import OccupancyMap

STEP, CYCLES, RANGE = 0.25, 800, 10.0


def cast(sc, x, y, yaw, angles):
    """Ranges [m] by sphere tracing the clearance field (inf beyond RANGE)."""
    dx, dy = np.cos(yaw + angles), np.sin(yaw + angles)
    t = np.zeros(angles.shape)
    for _ in range(200):
        d = clearance(x + t * dx, y + t * dy, sc.width, sc.height, sc.obstacles)
        t = np.where(d > 1e-3, t + d, t)
        if (d <= 1e-3).all() or (t >= RANGE).all():
            break
    return np.where(t >= RANGE, np.inf, t)


def drive(sc):
    omap = OccupancyMap(sc.width, sc.height)
    planner = GlobalPlanner(omap.spec)
    angles = -math.pi + np.arange(360) * (2 * math.pi / 360)
    x, y, yaw = sc.robot
    closest, replans, driven = math.inf, 0, 0.0
    for k in range(CYCLES):
        if math.dist((x, y), sc.goal) < 0.5:
            return True, closest, replans, driven
        if omap.update((x, y, yaw), angles, cast(sc, x, y, yaw, angles), RANGE):
            planner.set_map(omap.occupied())
        step = planner.step((x, y), sc.goal, now=0.1 * k)
        replans += bool(step.replanned)
        if step.subgoal is None:
            return False, closest, replans, driven
        dx, dy = step.subgoal[0] - x, step.subgoal[1] - y
        d = max(math.hypot(dx, dy), 1e-9)
        yaw = math.atan2(dy, dx)
        x, y = x + dx * min(1.0, STEP / d), y + dy * min(1.0, STEP / d)
        driven += min(d, STEP)
        closest = min(closest, float(clearance(x, y, sc.width, sc.height, sc.obstacles)))
    return False, closest, replans, driven


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", type=int, default=12)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    print(f"{'family':12s} {'reached':>8s} {'min clear [m]':>14s} {'replans':>8s} {'detour':>7s}")
    total, ok = 0, 0
    for family in family_names():
        rows = []
        for sc in suite_worlds(family, args.worlds, args.seed):
            reached, closest, replans, driven = drive(sc)
            best = plan_static(sc.width, sc.height, sc.obstacles, sc.robot[:2], sc.goal)
            length = sum(math.dist(a, b) for a, b in zip(best[:-1], best[1:], strict=True))
            rows.append((reached, closest, replans, driven / max(length, 1e-9)))
        r = np.array(rows, dtype=float)
        total, ok = total + len(r), ok + int(r[:, 0].sum())
        detour = float(np.median(r[r[:, 0] > 0, 3])) if r[:, 0].any() else math.nan
        print(f"{family:12s} {int(r[:, 0].sum()):>4d}/{len(r):<3d} {r[:, 1].min():14.2f} "
              f"{np.median(r[:, 2]):8.1f} {detour:7.2f}")  # fmt: skip
    print(f"all          {ok:>4d}/{total:<3d}   ({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
