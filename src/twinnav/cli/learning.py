"""``twinnav train``, ``eval``, ``export``, ``import-sb3``, ``bench``: checks, then experiments."""

from __future__ import annotations

import importlib

import torch

from twinnav.agent.sb3_import import import_sb3_td3
from twinnav.cli.checks import check_outputs, check_reality, check_scenarios
from twinnav.errors import UserError
from twinnav.experiments import commands

DEFAULT_EVAL_SCENARIOS = ("test-static", "test-close", "test-dense", "test-dynamic")


def check_device(name: str | None) -> None:
    """``name`` is a torch device this machine has: cpu, cuda[:N] (with a GPU) or mps."""
    if name is None:
        return
    try:
        device = torch.device(name)
    except (RuntimeError, ValueError) as e:
        raise UserError(
            f"--device {name}: not a torch device ({' '.join(str(e).split())})"
        ) from None
    if device.type == "cpu":
        return
    if device.type == "cuda":
        count = torch.cuda.device_count() if torch.cuda.is_available() else 0
        if count == 0:
            raise UserError(f"--device {name}: this machine has no CUDA device (use cpu)")
        if device.index is not None and device.index >= count:
            raise UserError(f"--device {name}: this machine has {count} CUDA device(s)")
        return
    if device.type == "mps" and torch.backends.mps.is_available():
        return
    raise UserError(f"--device {name}: not available here (cpu, cuda[:N] or mps)")


def train(args) -> int:
    """Pre-train TD3 (checks the scenario, the run folder and the device first)."""
    check_scenarios(args.scenario)
    check_outputs(args, folders=("out",))
    check_device(args.device)
    return commands.train(args)


def evaluate(args) -> int:
    """Evaluate a method (checks scenarios, reality and output files first)."""
    check_scenarios(args.scenario or DEFAULT_EVAL_SCENARIOS)
    check_reality(args.reality)
    check_outputs(args, files=("json", "log"))
    return commands.evaluate(args)


def export(args) -> int:
    """Export the actor to ONNX (checks the output file first)."""
    check_outputs(args, files=("onnx",))
    return commands.export(args)


def import_sb3(args) -> int:
    """An SB3 TD3 archive's actor as a policy file (checks the output file first)."""
    check_outputs(args, files=("out",))
    out = import_sb3_td3(args.archive, args.out)
    print(f"wrote {out} (the actor of {args.archive}; use it with --model)")
    return 0


def bench(args) -> int:
    """Run one benchmark (checks its JSON file first)."""
    check_outputs(args, files=("json",))
    return importlib.import_module(f"twinnav.experiments.bench_{args.what}").main(args)
