"""Times the remembered map and the global planner; prints medians and 99th percentiles [ms].

    PYTHONPATH=src python benchmarks/bench_planner.py [--repeats 200]

A 20 m x 15 m arena at 0.1 m (30,000 cells) with a U-trap, a long wall and 12 random boxes:
* ``map update``: one sweep folded into the occupancy grid (180 and 720 beams, 10 m range);
* ``replan``: a new occupancy mask's clearance (exact distance transform) plus an A* plan from
  inside the U to a goal behind its closed end (the way out is long), i.e. what one replan costs;
* ``a*``: the search and shortening alone; ``subgoal``: one cycle's subgoal on a standing path;
* ``shapes``: the mask merged into the mirror's boxes.
Compiled kernels are warmed up first (numba caches them on disk). Columns: wall-clock median and
99th percentile, and the median CPU time of the thread (what the step costs when it has a core).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from twinnav.planning import GlobalPlanner, GridSpec, PlannerConfig, clearance_from_mask
from twinnav.planning.astar import plan_on_grid
from twinnav.sim.geometry import clearance, surface_distances
from twinnav.sim.scenario import Box
from twinnav.twin.occupancy import OccupancyMap

W, H = 20.0, 15.0


def world(rng):
    obs = [Box(10.0, 5.0, 4.0, 0.3), Box(10.0, 10.0, 4.0, 0.3), Box(12.0, 7.5, 0.3, 5.3),
           Box(16.0, 6.0, 0.3, 12.0)]  # fmt: skip
    for x, y in rng.uniform((1.5, 1.5), (W - 1.5, H - 1.5), (12, 2)):
        if abs(x - 10.0) > 3.0 or abs(y - 7.5) > 3.5:
            obs.append(Box(float(x), float(y), 0.6, 0.6, float(rng.uniform(0, math.pi))))
    return obs


def ranges_for(obs, pose, angles, rmax=10.0):
    """Ranges by marching (the benchmark needs plausible scans, not exact ones)."""
    x, y, yaw = pose
    t = np.arange(0.0, rmax, 0.02)
    px = x + np.cos(yaw + angles)[:, None] * t
    py = y + np.sin(yaw + angles)[:, None] * t
    hit = clearance(px, py, W, H, obs) <= 0.0
    first = np.where(hit.any(1), hit.argmax(1), -1)
    return np.where(first >= 0, t[np.maximum(first, 0)], np.inf)


def timed(fn, repeats):
    """Median and 99th percentile of the wall time, and the median CPU time [ms] (on a loaded
    machine the wall time includes waiting for a core; the CPU time does not)."""
    wall, cpu = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        wall.append((time.perf_counter() - t0) * 1e3)
        cpu.append((time.thread_time() - c0) * 1e3)
    return np.median(wall), np.percentile(wall, 99), np.median(cpu)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=200)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    obs = world(rng)
    spec = GridSpec(W, H, 0.1)
    xs, ys = spec.centres()
    mask = np.zeros(spec.shape, dtype=bool)
    for ob in obs:
        mask |= surface_distances(ob, xs[None, :], ys[:, None]) <= 0.071
    rows = []
    for beams in (180, 720):
        angles = -math.pi + np.arange(beams) * (2 * math.pi / beams)
        pose = (6.0, 7.5, 0.0)
        r = ranges_for(obs, pose, angles)
        m = OccupancyMap(W, H)
        m.update(pose, angles, r, 10.0)

        def update(m=m, a=angles, r=r, pose=pose):
            return m.update(pose, a, r, 10.0)

        rows.append((f"map update, {beams} beams", *timed(update, args.repeats)))
    cfg = PlannerConfig()
    planner = GlobalPlanner(spec, cfg)
    start, goal = (10.5, 7.5), (14.0, 7.5)

    def replan():
        planner.set_map(mask)
        return planner.plan(start, goal)

    assert replan() is not None
    rows.append(("replan (clearance + A*)", *timed(replan, args.repeats)))
    clear = clearance_from_mask(mask, spec)
    rows.append(("clearance (exact EDT)", *timed(lambda: clearance_from_mask(mask, spec),
                                                 args.repeats)))  # fmt: skip

    def search():
        return plan_on_grid(clear, spec, start, goal, planner.need)

    rows.append(("a* + shortening", *timed(search, args.repeats)))
    rows.append(("subgoal", *timed(lambda: planner.subgoal(start), args.repeats)))
    m = OccupancyMap(W, H)
    m._occupied = mask  # the benchmark's mask, to time the merge on a known map
    rows.append((f"shapes ({len(m.shapes())} boxes)", *timed(m.shapes, args.repeats)))
    print(f"{'step':34s} {'p50 [ms]':>9s} {'p99 [ms]':>9s} {'cpu p50':>9s}")
    for name, p50, p99, cpu in rows:
        print(f"{name:34s} {p50:9.3f} {p99:9.3f} {cpu:9.3f}")


if __name__ == "__main__":
    main()
