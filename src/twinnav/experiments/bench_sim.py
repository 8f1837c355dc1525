"""``twinnav bench sim``: twinnav's simulator against IR-SIM on the same world, in one run.

World: 20 m x 15 m, walls, 8 static obstacles (4 circles, 4 boxes), optionally 2 moving circles;
lidar 360 degrees with 20 or 180 beams, range 10 m; random commands (v in [0, 1] m/s, omega in
[-1, 1] rad/s); no rendering. Each figure is measured in its own fresh Python process (so peak
memory is that of one simulator alone) and is the median of three repeats.

* single: one world through the Gymnasium env's ``step`` (observation and reward included)
* batched: env-steps/s of :class:`~twinnav.envs.vector.LidarNavVectorEnv` at N = 1, 16, 256
* IR-SIM: ``env.step`` plus reading the scan, as a policy would
"""

from __future__ import annotations

import importlib.util
import json
import os
import platform
import subprocess
import sys
import time

from twinnav.errors import UserError
from twinnav.io import write_json
from twinnav.outputs import check_output_file

BATCH_SIZES = (1, 16, 256)


def _twinnav_single(beams: int, dynamic: bool, steps: int) -> dict:
    import numpy as np

    from twinnav.envs.config import NavConfig
    from twinnav.envs.lidar_nav import LidarNavEnv
    from twinnav.robots.irsim_world import bench_scenario

    env = LidarNavEnv(bench_scenario(dynamic), NavConfig(lidar_beams=beams))
    rng = np.random.default_rng(0)
    cmds = env.config.twist_to_action(rng.uniform(0, 1, steps), rng.uniform(-1, 1, steps))
    env.reset(seed=0)
    for a in cmds[:200]:  # warm-up: compile and caches
        env.step(a)
    rates = []
    for _ in range(3):
        env.reset(seed=0)
        t = time.perf_counter()
        for a in cmds:
            _, _, term, trunc, _ = env.step(a)
            if term or trunc:
                env.reset()
        rates.append(steps / (time.perf_counter() - t))
    return {"steps_per_s": float(np.median(rates))}


def _twinnav_batched(beams: int, dynamic: bool, n: int, steps: int) -> dict:
    import numpy as np

    from twinnav.envs.config import NavConfig
    from twinnav.envs.vector import LidarNavVectorEnv
    from twinnav.robots.irsim_world import bench_scenario

    vec = LidarNavVectorEnv(n, bench_scenario(dynamic), NavConfig(lidar_beams=beams))
    rng = np.random.default_rng(0)
    vec.reset(seed=0)
    calls = max(20, steps // n)
    cmds = vec.config.twist_to_action(rng.uniform(0, 1, (calls, n)), rng.uniform(-1, 1, (calls, n)))
    for a in cmds[:10]:
        vec.step(a)
    rates = []
    for _ in range(3):
        t = time.perf_counter()
        for a in cmds:
            vec.step(a)
        rates.append(calls * n / (time.perf_counter() - t))
    return {"env_steps_per_s": float(np.median(rates))}


def _irsim(beams: int, dynamic: bool, steps: int) -> dict:
    from twinnav.robots.irsim_world import bench_irsim

    return bench_irsim(beams=beams, dynamic=dynamic, steps=steps, seed=0)


def _child(kind: str, **kw) -> dict:
    """Run one measurement in a fresh interpreter; add its peak resident memory [MB]."""
    # VmHWM, not ru_maxrss: Linux carries ru_maxrss across exec, so a child would report the
    # parent's peak (the benchmark process with torch loaded) instead of its own.
    code = (
        "import json, sys\n"
        "from twinnav.experiments import bench_sim as b\n"
        f"r = b._{kind}(**json.loads(sys.argv[1]))\n"
        "hwm = [l for l in open('/proc/self/status') if l.startswith('VmHWM')][0]\n"
        "r['peak_rss_mb'] = int(hwm.split()[1]) / 1024\n"
        "print('BENCH' + json.dumps(r))\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code, json.dumps(kw)], capture_output=True, text=True, timeout=1800
    )
    for line in proc.stdout.splitlines():
        if line.startswith("BENCH"):
            return json.loads(line[5:])
    raise RuntimeError(f"benchmark child {kind} failed:\n{proc.stderr[-2000:]}")


def run(quick: bool = False, log=print) -> dict:
    steps = 1000 if quick else 5000
    irsim_steps = 300 if quick else 2000
    results = {"machine": f"{platform.machine()}, {_cpu_name()}, {_cores()} cores", "cases": []}
    for dynamic in (False, True):
        for beams in (20, 180):
            case = {"beams": beams, "dynamic_obstacles": 2 if dynamic else 0}
            ir = _child("irsim", beams=beams, dynamic=dynamic, steps=irsim_steps)
            single = _child("twinnav_single", beams=beams, dynamic=dynamic, steps=steps)
            case["irsim_steps_per_s"] = ir["steps_per_s"]
            case["irsim_peak_rss_mb"] = ir["peak_rss_mb"]
            case["single_steps_per_s"] = single["steps_per_s"]
            case["single_peak_rss_mb"] = single["peak_rss_mb"]
            case["batched_env_steps_per_s"] = {}
            case["batched_peak_rss_mb"] = {}
            for n in BATCH_SIZES:
                b = _child("twinnav_batched", beams=beams, dynamic=dynamic, n=n, steps=steps * 4)
                case["batched_env_steps_per_s"][str(n)] = b["env_steps_per_s"]
                case["batched_peak_rss_mb"][str(n)] = b["peak_rss_mb"]
            best = max(case["batched_env_steps_per_s"].values())
            case["single_ratio"] = case["single_steps_per_s"] / case["irsim_steps_per_s"]
            case["batched_ratio"] = best / case["irsim_steps_per_s"]
            results["cases"].append(case)
            log(
                f"beams {beams:3d}, moving {case['dynamic_obstacles']}: IR-SIM "
                f"{ir['steps_per_s']:8.0f} steps/s | twinnav single {single['steps_per_s']:8.0f} "
                f"({case['single_ratio']:.0f}x) | batched "
                + ", ".join(f"N={n}: {v:.0f}" for n, v in case["batched_env_steps_per_s"].items())
                + f" ({case['batched_ratio']:.0f}x)"
            )
    head = next(c for c in results["cases"] if c["beams"] == 180 and not c["dynamic_obstacles"])
    for key in (
        "irsim_steps_per_s",
        "single_steps_per_s",
        "batched_env_steps_per_s",
        "single_ratio",
        "batched_ratio",
    ):
        results[key] = head[key]
    return results


def _cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def _cores() -> int:
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def main(args) -> int:
    check_output_file(args.json, "--json")  # before the measurement, not after it

    if importlib.util.find_spec("irsim") is None:  # importing it would print backend noise
        raise UserError(
            "the simulator benchmark needs IR-SIM: pip install 'twinnav[bench]'"
        ) from None
    results = run(quick=args.quick)
    print(
        f"180 beams, static: single {results['single_ratio']:.0f}x IR-SIM (target 20x), "
        f"batched {results['batched_ratio']:.0f}x (target 100x)"
    )
    if args.json:
        write_json(args.json, results)
    return 0
