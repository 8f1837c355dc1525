"""Twin missions on world i of every suite family (and, optionally, built-in scenes), one line each.

A quick look at what a change to the twin does on unseen worlds before a full
``twinnav eval --suite all``: the same missions (shipped model, seed 0, ``default`` reality,
the scripted operator for hitl), one per world, with the outcome, travel and mission time,
retrainings and the twin's turning steps, then the count of successes.

    python benchmarks/bench_first_worlds.py --method td3dt --drive-train model \\
        --scenario test-static --scenario test-u-trap
"""

from __future__ import annotations

import argparse
import json
import time

from twinnav.experiments.missions import run_mission
from twinnav.experiments.pretrained import load_pretrained
from twinnav.human.operators import make_operator
from twinnav.sim.scenario import load_scenario
from twinnav.sim.suite import family_names, suite_world
from twinnav.twin.runtime import TwinSettings


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--method", choices=["td3dt", "hitl"], default="td3dt")
    p.add_argument("--planner", choices=["astar", "none"], default="astar")
    p.add_argument("--drive-train", choices=["model", "husky", "none"], default="model")
    p.add_argument("--recovery", choices=["spin", "none"], default="spin")
    p.add_argument("--index", type=int, default=0, help="which world of each family (default 0)")
    p.add_argument("--family", action="append", default=None, help="only these families")
    p.add_argument("--scenario", action="append", default=[], help="a built-in scene too")
    p.add_argument("--model", default=None)
    a = p.parse_args()
    pre = load_pretrained(a.model)
    worlds = [suite_world(f, a.index, seed=0) for f in (a.family or family_names())]
    worlds += [load_scenario(s) for s in a.scenario]
    st = TwinSettings(planner=a.planner, drive_train=a.drive_train, recovery=a.recovery)
    wins = 0
    for world in worlds:
        t0 = time.perf_counter()
        human = make_operator(a.method, "scripted", world, 0)
        rep = run_mission(world, a.method, pre, seed=0, settings=st, reality="default",
                          human=human)  # fmt: skip
        wins += rep.outcome == "success"
        row = {"world": world.name, "outcome": str(rep.outcome),
               "travel_s": round(rep.travel_time_s, 1), "mission_s": round(rep.mission_time_s, 1),
               "retrainings": len(rep.retrainings), "recovery_steps": rep.recovery_steps,
               "physical_collisions": rep.physical_collisions,
               "wall_s": round(time.perf_counter() - t0, 1)}  # fmt: skip
        print(json.dumps(row), flush=True)
    print(f"{wins}/{len(worlds)} successes ({a.method}+{a.planner}, drive train {a.drive_train}, "
          f"recovery {a.recovery})")  # fmt: skip


if __name__ == "__main__":
    main()
