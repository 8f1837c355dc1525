"""``twinnav twin``, ``demo``, ``reproduce`` and ``robot-sim``: checks, then the mission code."""

from __future__ import annotations

import argparse

from twinnav.cli import values
from twinnav.cli.checks import check_outputs, check_port_free, check_reality, check_scenarios
from twinnav.errors import UserError
from twinnav.experiments import commands
from twinnav.experiments import demo as demo_command
from twinnav.experiments import reproduce as reproduce_command
from twinnav.experiments import sweep as sweep_command
from twinnav.robots import robot_sim as robot_sim_command


def twin(args) -> int:
    """One twin mission (checks scenario, reality, outputs and the dashboard port first)."""
    check_scenarios(args.scenario)
    check_reality(args.reality)
    check_outputs(args, files=("gif", "mp4", "json", "log"))
    if args.dashboard or (args.operator == "web" and args.method == "hitl"):
        check_port_free(args.host, args.port)
    return commands.twin(args)


def demo(args) -> int:
    """The demo mission (checks scenario, reality and the output folder first)."""
    check_scenarios(args.scenario)
    check_reality(args.reality)
    check_outputs(args, folders=("out",))
    return demo_command.main(args)


def reproduce(args) -> int:
    """The paper's comparison (checks the reality profile and the output folder first)."""
    check_reality(args.reality)
    check_outputs(args, folders=("out",))
    return reproduce_command.main(args)


_ROBOT_SIM_VALUES = {
    "seed": values.seed, "domain_id": values.domain_id, "interface": values.interface,
    "rate": values.rate_hz, "duration": values.seconds, "status_every": values.seconds,
}  # fmt: skip


def sweep(args) -> int:
    """Train and evaluate a grid of runs (checks the output folder first)."""
    check_outputs(args, folders=("out",))
    return sweep_command.main(args)


def robot_sim(args) -> int:
    """The simulated robot as a ROS 2 process (its options checked as every other command's)."""
    for dest, parse in _ROBOT_SIM_VALUES.items():
        value = getattr(args, dest, None)
        if value is not None:
            try:
                parse(str(value))
            except argparse.ArgumentTypeError as e:
                raise UserError(f"--{dest.replace('_', '-')}: {e}") from None
    check_scenarios(args.scenario)
    check_reality(args.reality)
    return robot_sim_command.run_from_args(args)
