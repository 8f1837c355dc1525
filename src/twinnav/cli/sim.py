"""``twinnav scenarios`` and ``twinnav sim``: the simulator on its own."""

from __future__ import annotations

from twinnav.cli.checks import check_outputs, check_scenarios
from twinnav.experiments.simrun import run_sim
from twinnav.sim.scenario import builtin_names
from twinnav.sim.worlds import load_scenario


def scenarios(args) -> int:
    """List the built-in scenarios with their descriptions."""
    for name in builtin_names():
        desc = " ".join(load_scenario(name).description.split())
        print(f"{name:14s} {desc}")
    return 0


def sim(args) -> int:
    """Run a scenario with a simple policy; write the PNG / GIF asked for."""
    check_scenarios(args.scenario)
    check_outputs(args, files=("png", "gif"))
    summary = run_sim(
        args.scenario, steps=args.steps, policy=args.policy, seed=args.seed, png=args.png,
        gif=args.gif,
    )  # fmt: skip
    print(summary)
    return 0
