"""``twinnav bench twin``: control-cycle latency of the twin on ``test-dense``.

One cycle = perception + tracking + mirroring + policy + the 1.5 s look-ahead safety check (the
robot's own simulation step is excluded: a real robot runs by itself). Measured over the cycles of
missions on ``test-dense`` with the ``default`` reality profile; retraining cycles excluded.
"""

from __future__ import annotations

import time

import numpy as np

from twinnav.experiments.pretrained import load_pretrained
from twinnav.io import write_json
from twinnav.outputs import check_output_file
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.scenario import load_scenario
from twinnav.twin.runtime import TwinRuntime, TwinSettings

CYCLES = 600


def run(cycles: int = CYCLES, model: str | None = None, log=print) -> dict:
    pre = load_pretrained(model)
    sc = load_scenario("test-dense")
    times = []
    seed = 0
    while len(times) < cycles:
        robot = SimulatedRobot(sc, "default", seed=seed, config=pre.nav)
        st = TwinSettings(method="td3dt", max_steps=sc.max_steps, max_retrainings=0)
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
            t0 = time.perf_counter()
            ended = rt.cycle()
            dt = time.perf_counter() - t0
            if ended is not None:
                break
            times.append(dt)
            robot.advance(st.control_dt)
            if len(times) >= cycles:
                break
        seed += 1
    ms = np.array(times[20:]) * 1e3  # the first cycles warm caches up
    out = {
        "scenario": "test-dense",
        "reality": "default",
        "cycles": int(len(ms)),
        "cycle_p50_ms": float(np.percentile(ms, 50)),
        "cycle_p99_ms": float(np.percentile(ms, 99)),
        "cycle_max_ms": float(ms.max()),
        "missions": seed,
    }
    log(
        f"control cycle on test-dense: p50 {out['cycle_p50_ms']:.2f} ms, p99 "
        f"{out['cycle_p99_ms']:.2f} ms over {out['cycles']} cycles (targets 5 / 20 ms)"
    )
    return out


def main(args) -> int:
    check_output_file(args.json, "--json")  # before the measurement, not after it
    out = run(cycles=200 if args.quick else CYCLES)
    if args.json:
        write_json(args.json, out)
    return 0
