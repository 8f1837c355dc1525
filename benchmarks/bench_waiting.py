"""Waiting for walkers: retrainings with and without WAITING on a crossing and a head-on scene.

TD3DT missions with the shipped model under the ``default`` reality, seeds 0..N-1, each with
WAITING on and off; prints one JSON line per mission and the totals (retrainings that had to
learn, waits that resolved themselves, collisions). Usage::

    PYTHONPATH=src python benchmarks/bench_waiting.py [--seeds 3]
"""

from __future__ import annotations

import argparse
import json

import torch

from twinnav.experiments.missions import load_pretrained, run_mission
from twinnav.sim.scenario import MovingCircle, Scenario
from twinnav.twin.runtime import TwinSettings
from twinnav.twin.waiting import WaitSettings

ROBOT, GOAL = (1.5, 4.0, 0.0), (10.5, 4.0)
WALKERS = {  # the scenes of tests/twin/test_waiting.py
    "crossing": MovingCircle(0.3, 0.5, 5.5, 7.5, ((5.5, 7.5), (5.5, 0.5)), False),
    "head-on": MovingCircle(0.3, 0.5, 10.0, 5.7, ((10.0, 5.7), (1.0, 5.7)), False),
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    torch.set_num_threads(1)
    pre = load_pretrained()
    totals: dict = {}
    for name, walker in WALKERS.items():
        sc = Scenario(name, 12.0, 8.0, ROBOT, GOAL, (), (walker,), max_steps=300)
        for wait in (True, False):
            t = totals.setdefault(f"{name} wait={'on' if wait else 'off'}", dict.fromkeys(
                ("missions", "success", "learned", "waits_resolved", "collisions"), 0))  # fmt: skip
            for seed in range(args.seeds):
                st = TwinSettings(wait=WaitSettings(enabled=wait))
                rep = run_mission(sc, "td3dt", pre, reality="default", seed=seed, settings=st)
                learned = sum(r["episodes"] > 0 for r in rep.retrainings)
                print(json.dumps({"scene": name, "wait": wait, "seed": seed,
                                  "outcome": str(rep.outcome), "retrainings": len(rep.retrainings),
                                  "learned": learned, "waits": rep.waits,
                                  "resolved": rep.waits_resolved,
                                  "waiting_s": round(rep.waiting_time_s, 1),
                                  "travel_s": round(rep.travel_time_s, 1),
                                  "mission_s": round(rep.mission_time_s, 1),
                                  "collisions": rep.physical_collisions}), flush=True)  # fmt: skip
                t["missions"] += 1
                t["success"] += rep.outcome == "success"
                t["learned"] += learned
                t["waits_resolved"] += rep.waits_resolved
                t["collisions"] += rep.physical_collisions
    for k, t in totals.items():
        print(f"{k}: {t}")


if __name__ == "__main__":
    main()
