"""``twinnav bench twin``: control-cycle latency of the twin on ``test-dense``.

One cycle = perception + tracking + mirroring + policy + the 1.5 s look-ahead safety check (the
robot's own simulation step is excluded: a real robot runs by itself). Measured over the cycles of
missions on ``test-dense`` with the ``default`` reality profile; retraining cycles excluded.
Measured without a planner and with the A* planner on the remembered map, in the same run.
"""

from __future__ import annotations

import time

import numpy as np

from twinnav.experiments.pretrained import load_pretrained
from twinnav.io import write_json
from twinnav.outputs import check_output_file
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.worlds import load_scenario
from twinnav.twin.runtime import TwinRuntime, TwinSettings

CYCLES = 600


def _cycles(pre, sc, cycles: int, planner: str) -> tuple[np.ndarray, np.ndarray, int]:
    """Wall and thread-CPU times [ms] of ``cycles`` control cycles, and the missions they took."""
    wall, cpu = [], []
    seed = 0
    while len(wall) < cycles:
        robot = SimulatedRobot(sc, "default", seed=seed, config=pre.nav)
        st = TwinSettings(
            method="td3dt", max_steps=sc.max_steps, max_retrainings=0, planner=planner
        )
        rt = TwinRuntime(
            robot,
            sc.width,
            sc.height,
            sc.goal,
            pre.agent,
            st,
            nav=pre.nav,
            buffers=(None, None, None),
        )
        for _ in range(sc.max_steps):
            t0, c0 = time.perf_counter(), time.thread_time()
            ended = rt.cycle()
            dt, dc = time.perf_counter() - t0, time.thread_time() - c0
            if ended is not None:
                break
            wall.append(dt)
            cpu.append(dc)
            robot.advance(st.control_dt)
            if len(wall) >= cycles:
                break
        seed += 1
    # the first cycles warm caches up
    return np.array(wall[20:]) * 1e3, np.array(cpu[20:]) * 1e3, seed


def run(cycles: int = CYCLES, model: str | None = None, log=print) -> dict:
    """Cycle latency without a planner (the top-level figures) and with ``planner="astar"``
    (the remembered map, A* and the subgoal every cycle) in the same run, one after the other."""
    pre = load_pretrained(model)
    sc = load_scenario("test-dense")
    out = {"scenario": "test-dense", "reality": "default"}
    for planner in ("none", "astar"):
        ms, cpu, missions = _cycles(pre, sc, cycles, planner)
        fig = {
            "cycles": int(len(ms)),
            "cycle_p50_ms": float(np.percentile(ms, 50)),
            "cycle_p99_ms": float(np.percentile(ms, 99)),
            "cycle_max_ms": float(ms.max()),
            "cycle_cpu_p50_ms": float(np.percentile(cpu, 50)),
            "cycle_cpu_p99_ms": float(np.percentile(cpu, 99)),
            "missions": missions,
        }
        if planner == "none":
            out.update(fig)
        else:
            out["planner_astar"] = fig
        log(
            f"control cycle on test-dense, planner {planner}: p50 {fig['cycle_p50_ms']:.2f} ms, "
            f"p99 {fig['cycle_p99_ms']:.2f} ms (CPU p50 {fig['cycle_cpu_p50_ms']:.2f}, p99 "
            f"{fig['cycle_cpu_p99_ms']:.2f} ms) over {fig['cycles']} cycles (targets 5 / 20 ms)"
        )
    return out


def main(args) -> int:
    check_output_file(args.json, "--json")  # before the measurement, not after it
    out = run(cycles=200 if args.quick else CYCLES)
    if args.json:
        write_json(args.json, out)
    return 0
