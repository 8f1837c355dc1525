"""The ``twinnav`` command line: thin over the library, one sub-command per job.

Every user error (a bad scenario, config or checkpoint) ends with one line on stderr naming what
and where, and exit code 2; never a traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from twinnav.errors import EXIT_USER_ERROR, TwinnavError, UserError

__all__ = ["EXIT_USER_ERROR", "UserError", "main", "run_guarded"]


def _scenario_help() -> str:
    return "a built-in scenario name (see `twinnav scenarios`) or a path to a scenario YAML file"


def cmd_scenarios(args) -> int:
    from twinnav.sim.scenario import builtin_names, load_scenario

    for name in builtin_names():
        sc = load_scenario(name)
        desc = " ".join(sc.description.split())
        print(f"{name:14s} {desc}")
    return 0


def cmd_sim(args) -> int:
    from twinnav.experiments.simrun import run_sim

    summary = run_sim(
        args.scenario,
        steps=args.steps,
        policy=args.policy,
        seed=args.seed,
        png=args.png,
        gif=args.gif,
    )
    print(summary)
    return 0


def cmd_bench(args) -> int:
    import importlib

    mod = importlib.import_module(f"twinnav.experiments.bench_{args.what}")
    return mod.main(args)


def cmd_train(args) -> int:
    from twinnav.experiments.commands import train

    return train(args)


def cmd_eval(args) -> int:
    from twinnav.experiments.commands import evaluate

    return evaluate(args)


def cmd_twin(args) -> int:
    from twinnav.experiments.commands import twin

    return twin(args)


def cmd_demo(args) -> int:
    from twinnav.experiments.demo import main as demo_main

    return demo_main(args)


def cmd_reproduce(args) -> int:
    from twinnav.experiments.reproduce import main as reproduce_main

    return reproduce_main(args)


def cmd_robot_sim(args) -> int:
    from twinnav.robots.robot_sim import run_from_args

    return run_from_args(args)


def cmd_export(args) -> int:
    from twinnav.experiments.commands import export

    return export(args)


def cmd_log(args) -> int:
    """``twinnav log info|repair|preview FILE`` and ``twinnav log layout`` (docs/FOXGLOVE.md)."""
    from twinnav.runlog import info

    if args.action == "layout":
        if args.out is None:
            print(info.LAYOUT)
        else:
            print(f"wrote {info.copy_layout(args.out, force=args.force)}")
        return 0
    if args.file is None:
        raise UserError(f"log {args.action}: name the MCAP file")
    if args.action == "info":
        print(info.format_description(info.describe(args.file)))
    elif args.action == "repair":
        target, copied = info.repair_file(args.file, args.out, force=args.force)
        print(f"wrote {target}: {copied} messages, with summary and footer")
    else:
        from twinnav.runlog.preview import render_preview  # the plot extra

        described = info.describe(args.file)
        if not described["messages"]:
            raise UserError(f"{args.file}: no messages to draw")
        out = Path(args.out or Path(args.file).with_suffix(".png"))
        if out.exists() and not args.force:
            raise UserError(f"{out}: exists (--force to overwrite)")
        print(f"wrote {render_preview(args.file, out, at=args.at)}")
    return 0


def add_log_parser(sub) -> None:
    """The ``log`` command's parser (docs/FOXGLOVE.md)."""
    s = sub.add_parser(
        "log",
        help="inspect, repair or draw an MCAP run log; the Foxglove layout",
        description="info: size, completeness, time range and topics. repair: write what is "
        "readable as a new complete file with summary and footer (default FILE.repaired.mcap). "
        "preview: a PNG of what the log holds (matplotlib, not Foxglove). layout: the shipped "
        "Foxglove layout's path, or a copy with --out.",
    )
    s.add_argument("action", choices=["info", "repair", "preview", "layout"])
    s.add_argument("file", nargs="?", default=None, help="an MCAP run log")
    s.add_argument("-o", "--out", default=None, help="the output file (repair, preview, layout)")
    s.add_argument("--force", action="store_true", help="overwrite the output file")
    s.add_argument(
        "--at",
        type=float,
        default=None,
        help="preview: seconds into the log to draw (default: the first retraining)",
    )
    s.set_defaults(func=cmd_log)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="twinnav",
        description=(
            "Robot navigation learned by TD3 and deployed through a self-improving digital twin "
            "with human-assisted retraining."
        ),
    )
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    s = sub.add_parser(
        "demo",
        help="the main job: a twin mission with a halt, assisted retraining and resume",
        description="With the shipped model: the pre-trained policy meets a situation it cannot "
        "handle; the twin halts the robot, retrains with an operator's help and resumes. Writes "
        "an animated GIF and a summary.",
    )
    s.add_argument("--out", default="out/demo", help="output folder (default out/demo)")
    s.add_argument("--scenario", default="test-static", help=_scenario_help())
    s.add_argument(
        "--teleop",
        choices=["scripted", "keyboard"],
        default="scripted",
        help="keyboard: you are the operator",
    )
    s.add_argument("--reality", default="default", help="ideal, default, harsh or a YAML file")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--model", help="policy file or run folder (default: the shipped model)")
    s.add_argument(
        "--retrain-seconds",
        type=float,
        default=45.0,
        help="wall-time budget of one retraining (default 45 s)",
    )
    s.set_defaults(func=cmd_demo)

    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(func=cmd_scenarios)

    s = sub.add_parser(
        "sim",
        help="run a scenario with a simple policy and write a picture of it",
        description="Run a scenario in the simulator with a simple policy; write PNG/GIF.",
    )
    s.add_argument("--scenario", default="test-static", help=_scenario_help())
    s.add_argument("--steps", type=int, default=300, help="control steps of 0.1 s (default 300)")
    s.add_argument("--policy", choices=["random", "straight"], default="straight")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--png", help="write the last frame (with the trail) to this PNG file")
    s.add_argument("--gif", help="write an animated GIF of the run to this file")
    s.set_defaults(func=cmd_sim)

    s = sub.add_parser(
        "train",
        help="pre-train TD3 in simulation (phase 1)",
        description="Pre-train TD3 over batched worlds; checkpoints, metrics.csv, rewards.png.",
    )
    s.add_argument("--scenario", default="train", help=_scenario_help())
    s.add_argument("--episodes", type=int, default=1000, help="stop after this many episodes")
    s.add_argument("--envs", type=int, default=None, help="worlds stepped in parallel (default 8)")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--out", required=True, help="run folder, e.g. runs/NAME")
    s.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    s.add_argument("--config", help="JSON file of TD3Config fields overriding the defaults")
    s.add_argument("--device", default=None, help="torch device: cpu (default) or cuda")
    s.add_argument("--minutes", type=float, default=None, help="stop after this wall time")
    s.add_argument(
        "--target-success",
        type=float,
        default=None,
        help="stop once the periodic evaluation on the scenario reaches this rate",
    )
    s.add_argument("--eval-every", type=int, default=100, help="episodes between evaluations")
    s.add_argument("--utd", type=float, default=None, help="gradient updates per env step")
    s.add_argument(
        "--recipe",
        choices=["paper", "shipped"],
        default="paper",
        help="paper: Table I as is; shipped: the recipe of the shipped model (docs/TRAINING.md)",
    )
    s.set_defaults(func=cmd_train)

    s = sub.add_parser(
        "eval",
        help="evaluate a method on scenarios (success, collision, timeout, travel time)",
        description="Deterministic evaluation of td3, td3dt or hitl; writes a JSON report.",
    )
    s.add_argument("--method", choices=["td3", "td3dt", "hitl"], default="td3")
    s.add_argument("--scenario", action="append", help=_scenario_help() + " (repeatable)")
    s.add_argument("--episodes", type=int, default=10, help="episodes per scenario")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument(
        "--model",
        help="a policy .safetensors file or a training run folder (default: the shipped model)",
    )
    s.add_argument(
        "--reality",
        default=None,
        help="reality profile (ideal, default, harsh or a YAML file); with it, td3 "
        "drives a simulated physical robot on raw scans",
    )
    s.add_argument("--robot", choices=["sim", "irsim", "ros2"], default="sim")
    s.add_argument("--operator", choices=["scripted", "keyboard"], default="scripted")
    s.add_argument("--json", help="write the report to this JSON file")
    s.add_argument("--log", help="record the missions to this MCAP file")
    s.add_argument(
        "--retrain-seconds",
        type=float,
        default=None,
        help="wall-time budget of one retraining (default 60 s)",
    )
    s.set_defaults(func=cmd_eval)

    s = sub.add_parser(
        "twin",
        help="run one mission through the digital twin (phase 2, 3)",
        description="One mission: the physical robot is driven only through the twin.",
    )
    s.add_argument("--scenario", default="test-close", help=_scenario_help())
    s.add_argument("--method", choices=["td3", "td3dt", "hitl"], default="td3dt")
    s.add_argument("--reality", default="default", help="ideal, default, harsh or a YAML file")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--model", help="policy file or run folder (default: the shipped model)")
    s.add_argument("--robot", choices=["sim", "irsim", "ros2"], default="sim")
    s.add_argument(
        "--teleop",
        choices=["scripted", "keyboard", "web"],
        default="scripted",
        help="who assists retraining with --method hitl",
    )
    s.add_argument("--gif", help="write an animated GIF of the mission")
    s.add_argument("--json", help="write the mission report as JSON")
    s.add_argument("--log", help="record the mission to this MCAP file")
    s.add_argument("--dashboard", action="store_true", help="serve the live web dashboard")
    s.add_argument("--host", default="127.0.0.1", help="dashboard address (default loopback)")
    s.add_argument("--port", type=int, default=8765, help="dashboard port (default 8765)")
    s.add_argument("--token", default=None, help="dashboard control token (default: a random one)")
    s.add_argument("--no-token", action="store_true", help="no dashboard token (loopback only)")
    s.add_argument("--domain-id", type=int, default=None, help="ROS 2 domain id (--robot ros2)")
    s.add_argument("--namespace", default=None, help="ROS 2 namespace, e.g. /a200_0000")
    s.add_argument("--twist-stamped", action="store_true", help="send TwistStamped commands")
    s.add_argument(
        "--loopback",
        action="store_true",
        help="DDS on the loopback interface only (a robot-sim on this machine)",
    )
    s.add_argument("--interface", default=None, help="DDS network interface to the robot")
    s.add_argument(
        "--retrain-seconds",
        type=float,
        default=None,
        help="wall-time budget of one retraining (default 60 s)",
    )
    s.set_defaults(func=cmd_twin)

    s = sub.add_parser(
        "reproduce",
        help="the paper's comparison: TD3, TD3DT and the human-assisted twin on the test scenes",
        description="Evaluate TD3, TD3DT and hitl (scripted operator) on the test scenarios over "
        "seeds; write DIR/README.md (Table III with 95 %% intervals, figures) and results.json.",
    )
    s.add_argument("--out", required=True, help="output folder")
    s.add_argument("--quick", action="store_true", help="1 seed, short retraining (~10 min)")
    s.add_argument("--seeds", type=int, default=None, help="seeds per scenario (default 3)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--pretrained", action="store_true", help="use the shipped model (default)")
    g.add_argument("--train", action="store_true", help="pre-train a model first")
    s.add_argument("--model", help="policy run folder (default: the shipped model)")
    s.add_argument("--reality", default="default", help="reality profile (default: default)")
    s.set_defaults(func=cmd_reproduce)

    s = sub.add_parser(
        "robot-sim",
        help="the simulated physical Husky as its own ROS 2 process (real time, watchdog)",
        description="Run a scenario's true world with a reality gap as a ROS 2 robot: publishes "
        "scans and odometry, obeys cmd_vel, stops 0.5 s after the last command.",
    )
    from twinnav.robots.robot_sim import add_arguments as robot_sim_arguments

    robot_sim_arguments(s)
    s.set_defaults(func=cmd_robot_sim)

    s = sub.add_parser("export", help="export the actor to ONNX")
    s.add_argument("--model", help="policy file or run folder (default: the shipped model)")
    s.add_argument("--onnx", required=True, help="output .onnx file")
    s.set_defaults(func=cmd_export)

    s = sub.add_parser("bench", help="measure speed against the peers (prints figures)")
    s.add_argument(
        "what",
        choices=["sim", "td3", "twin", "retrain", "ros2"],
        help="sim: simulator vs IR-SIM; td3: updates/s vs stable-baselines3; twin: "
        "control-cycle latency; retrain: hitl vs td3dt; ros2: DDS latency",
    )
    s.add_argument("--json", help="also write the figures to this JSON file")
    s.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    s.set_defaults(func=cmd_bench)
    add_log_parser(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    # One OpenMP thread per process unless the user says otherwise: the simulator, the control
    # loop and the network updates share a small machine's cores, and spinning OpenMP workers
    # slowed training 50-fold when another process held a core (docs/PERFORMANCE.md).
    import os

    os.environ.setdefault("OMP_NUM_THREADS", "1")
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 0
    return run_guarded(args.func, args)


def _stop_on_signals() -> None:
    """SIGTERM and SIGHUP raise KeyboardInterrupt in the main thread, as Ctrl-C does, so every
    ``finally`` runs (the run log's summary and footer among them)."""
    import signal
    import threading

    def stop(signum, _frame):
        raise KeyboardInterrupt(signal.Signals(signum).name)

    if threading.current_thread() is threading.main_thread():
        for name in ("SIGTERM", "SIGHUP"):
            if hasattr(signal, name):
                signal.signal(getattr(signal, name), stop)


def run_guarded(func: Callable, args) -> int:
    """Run a command; user errors become one line on stderr and exit code 2."""
    try:
        _stop_on_signals()
        return int(func(args) or 0)
    except TwinnavError as e:
        print(f"twinnav: error: {e}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print("twinnav: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
