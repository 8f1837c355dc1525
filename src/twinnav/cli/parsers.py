"""The sub-command parsers, one function per command.

Each ``add_*`` function adds one sub-command with its options, every value typed by
:mod:`twinnav.cli.values`, and sets ``run`` to the ``module:function`` that carries it out;
that module is imported only when its command runs, so ``twinnav scenarios`` does not load torch.
"""

from __future__ import annotations

import argparse

from twinnav.cli import values as v
from twinnav.envs.config import DRIVE_TRAINS
from twinnav.robots.robot_sim import add_arguments as robot_sim_arguments
from twinnav.robots.ros2.setup import add_ros2_arguments

SCENARIO_HELP = (
    "a built-in scenario name (see `twinnav scenarios`) or a path to a scenario YAML file"
)
REALITY_HELP = "reality profile: ideal, default, harsh or a YAML file"
MODEL_HELP = "policy file or run folder (default: the shipped model)"
PLANNERS = ("astar", "none")
PRODUCT_PLANNER = "astar"  # twin, eval, demo: the best measured configuration (docs/PLANNER.md)
SUITE_HELP = "a family of the public suite of unseen worlds, or all (docs/SUITE.md)"


def _planner(s, default: str = PRODUCT_PLANNER) -> None:
    s.add_argument(
        "--planner", choices=PLANNERS, default=default,
        help="astar: twin methods drive to subgoals of a global planner on a remembered map "
        f"(default {default})",
    )  # fmt: skip


def _drive_train(s) -> None:
    s.add_argument(
        "--drive-train", choices=DRIVE_TRAINS, default="auto",
        help="the twin's model of the robot's wheels: robot the physical robot's own (a "
        "simulated robot's reality profile, else the Husky's), model as the policy was trained, "
        "husky the Husky A200's lag, ramps and latency, none instant; auto (default): robot "
        "with a planner, model without (docs/REALITY.md)",
    )  # fmt: skip


def _suite(s) -> None:
    s.add_argument("--suite", type=v.text, default=None, help=SUITE_HELP)
    s.add_argument(
        "--worlds", type=v.eval_episodes, default=None,
        help="suite worlds per family (eval: default 12; reproduce: default 2)",
    )  # fmt: skip


def _retrain_seconds(s, default: float | None) -> None:
    shown = f"{default:g} s" if default else "300 s"
    s.add_argument(
        "--retrain-seconds", type=v.seconds, default=default,
        help=f"wall-clock safety cap of one retraining (default {shown}); its budget counts "
        "updates, not seconds, so seeded runs end the same on any machine",
    )  # fmt: skip


def _quiet(s) -> None:
    s.add_argument(
        "--quiet", action="store_true",
        help="no status line (mode, clearance, goal distance, retraining) once a second",
    )  # fmt: skip


def add_demo(sub) -> None:
    s = sub.add_parser(
        "demo",
        help="the main job: a twin mission with a halt, assisted retraining and resume",
        description="With the shipped model: the pre-trained policy meets a situation it cannot "
        "handle; the twin halts the robot, retrains with an operator's help and resumes. Writes "
        "an animated GIF and a summary.",
    )
    s.add_argument("--out", default="out/demo", type=v.text, help="output folder (out/demo)")
    s.add_argument("--force", action="store_true", help="overwrite a report already in --out")
    s.add_argument("--scenario", default="test-static", type=v.text, help=SCENARIO_HELP)
    s.add_argument(
        "--operator", "--teleop", dest="operator", choices=["scripted", "keyboard"],
        default="scripted", help="who assists retraining; keyboard: you are the operator",
    )  # fmt: skip
    s.add_argument("--reality", default="default", type=v.text, help=REALITY_HELP)
    s.add_argument("--seed", type=v.seed, default=0)
    s.add_argument("--model", type=v.text, help=MODEL_HELP)
    _retrain_seconds(s, 45.0)
    _planner(s)
    _drive_train(s)
    s.set_defaults(run="twinnav.cli.missions:demo")


def add_scenarios(sub) -> None:
    s = sub.add_parser("scenarios", help="list the built-in scenarios")
    s.set_defaults(run="twinnav.cli.sim:scenarios")


def add_sim(sub) -> None:
    s = sub.add_parser(
        "sim",
        help="run a scenario with a simple policy and write a picture of it",
        description="Run a scenario in the simulator with a simple policy; write PNG/GIF.",
    )
    s.add_argument("--scenario", default="test-static", type=v.text, help=SCENARIO_HELP)
    s.add_argument(
        "--steps", type=v.sim_steps, default=300,
        help=f"control steps of 0.1 s (default 300, at most {v.MAX_SIM_STEPS})",
    )  # fmt: skip
    s.add_argument("--policy", choices=["random", "straight"], default="straight")
    s.add_argument("--seed", type=v.seed, default=0)
    s.add_argument("--png", type=v.text, help="write the last frame (with the trail) to this PNG")
    s.add_argument("--gif", type=v.text, help="write an animated GIF of the run to this file")
    s.set_defaults(run="twinnav.cli.sim:sim")


def add_train(sub) -> None:
    s = sub.add_parser(
        "train",
        help="pre-train TD3 in simulation (phase 1)",
        description="Pre-train TD3 over batched worlds; checkpoints, metrics.csv, rewards.png.",
    )
    s.add_argument("--scenario", default="train", type=v.text, help=SCENARIO_HELP)
    s.add_argument("--episodes", type=v.episodes, default=1000, help="stop after this many")
    s.add_argument(
        "--envs", type=v.envs, default=None,
        help=f"worlds stepped in parallel (default 8, at most {v.MAX_ENVS})",
    )  # fmt: skip
    s.add_argument("--seed", type=v.seed, default=0)
    s.add_argument("--out", required=True, type=v.text, help="run folder, e.g. runs/NAME")
    s.add_argument("--resume", action="store_true", help="continue from the run's last checkpoint")
    s.add_argument(
        "--restart", action="store_true", help="start over: move the old run in --out aside first"
    )
    s.add_argument("--config", type=v.text, help="JSON file of TD3Config fields to override")
    s.add_argument("--device", type=v.text, default=None, help="torch device: cpu (default), cuda")
    s.add_argument("--minutes", type=v.minutes, default=None, help="stop after this wall time")
    s.add_argument(
        "--target-success", type=v.success_rate, default=None,
        help="stop once the periodic evaluation on the scenario reaches this rate",
    )  # fmt: skip
    s.add_argument("--eval-every", type=v.eval_every, default=100, help="episodes between evals")
    s.add_argument("--utd", type=v.utd, default=None, help="gradient updates per env step")
    s.add_argument(
        "--recipe", choices=["paper", "shipped", "husky"], default="paper",
        help="paper: Table I as is; shipped: the recipe of the shipped model; husky: shipped on "
        "the Husky's drive train (lag, ramps, latency), started from the shipped model "
        "(docs/TRAINING.md)",
    )  # fmt: skip
    s.add_argument(
        "--init", default=None, metavar="MODEL",
        help="start from this model's networks (a run folder or checkpoint; fine-tuning); "
        "the buffers start empty",
    )  # fmt: skip
    s.set_defaults(run="twinnav.cli.learning:train")


def add_eval(sub) -> None:
    s = sub.add_parser(
        "eval",
        help="evaluate a method on scenarios (success, collision, timeout, travel time)",
        description="Deterministic evaluation of td3, td3dt or hitl; writes a JSON report.",
    )
    s.add_argument("--method", choices=["td3", "td3dt", "hitl"], default="td3")
    s.add_argument("--scenario", action="append", type=v.text, help=SCENARIO_HELP + " (repeat)")
    _suite(s)
    _planner(s)
    _drive_train(s)
    s.add_argument(
        "--episodes", type=v.eval_episodes, default=None,
        help="episodes per scenario (default 10; 1 per suite world)",
    )  # fmt: skip
    s.add_argument("--seed", type=v.seed, default=0)
    s.add_argument("--model", type=v.text, help=MODEL_HELP)
    s.add_argument(
        "--reality", default=None, type=v.text,
        help=REALITY_HELP + "; with it, td3 drives a simulated physical robot on raw scans",
    )  # fmt: skip
    s.add_argument("--robot", choices=["sim", "irsim", "ros2"], default="sim")
    s.add_argument(
        "--operator", "--teleop", dest="operator", choices=["scripted", "keyboard"],
        default="scripted", help="who assists retraining with --method hitl",
    )  # fmt: skip
    s.add_argument("--json", type=v.text, help="write the report to this JSON file")
    s.add_argument("--log", type=v.text, help="record the missions to this MCAP file")
    _retrain_seconds(s, None)
    _quiet(s)
    add_ros2_arguments(s, v.domain_id, v.interface)  # where the robot is, with --robot ros2
    _execution_arguments(s, "local worker processes (default: 1, in this process)")
    s.set_defaults(run="twinnav.cli.learning:evaluate")


def add_twin(sub) -> None:
    s = sub.add_parser(
        "twin",
        help="run one mission through the digital twin (phase 2, 3)",
        description="One mission: the physical robot is driven only through the twin.",
    )
    s.add_argument("--scenario", default="test-close", type=v.text, help=SCENARIO_HELP)
    s.add_argument("--method", choices=["td3", "td3dt", "hitl"], default="td3dt")
    s.add_argument("--reality", default="default", type=v.text, help=REALITY_HELP)
    s.add_argument("--seed", type=v.seed, default=0)
    s.add_argument("--model", type=v.text, help=MODEL_HELP)
    s.add_argument("--robot", choices=["sim", "irsim", "ros2"], default="sim")
    s.add_argument(
        "--operator", "--teleop", dest="operator",
        choices=["scripted", "keyboard", "web", "ros2"], default="scripted",
        help="who assists retraining with --method hitl; ros2: a geometry_msgs/Twist on "
        "<namespace>/twin/teleop (teleop_twist_keyboard or teleop_twist_joy, remapped)",
    )  # fmt: skip
    s.add_argument("--publish", action="store_true",
                   help="publish twin/markers, twin/mode, twin/path and /tf on ROS 2 for a "
                   "simulated robot too (always on with --robot ros2)")  # fmt: skip
    s.add_argument("--map", metavar="FILE.yaml|ros", type=v.text,
                   help="the known world from a ROS map: a map_server YAML + PGM (SLAM Toolbox's "
                   "save) or `ros` for the latched nav_msgs/OccupancyGrid on /map")  # fmt: skip
    s.add_argument(
        "--start",
        metavar="X,Y,YAW",
        type=v.text,
        help="with --map: the robot's start pose in the map frame (default 0,0,0)",
    )
    s.add_argument("--goal", metavar="X,Y|ros", type=v.text,
                   help="the goal in the map frame, or `ros`: the next goal_pose (rviz2's 2D "
                   "Goal Pose); with --map the default is ros")  # fmt: skip
    s.add_argument("--gif", type=v.text, help="write an animated GIF of the mission")
    s.add_argument("--mp4", type=v.text, help="write an MP4 of the mission (needs the video extra)")
    s.add_argument("--json", type=v.text, help="write the mission report as JSON")
    s.add_argument("--log", type=v.text, help="record the mission to this MCAP file")
    s.add_argument("--dashboard", action="store_true", help="serve the live web dashboard")
    s.add_argument("--host", default="127.0.0.1", type=v.text, help="dashboard address")
    s.add_argument("--port", type=v.port, default=8765, help="dashboard port (default 8765)")
    s.add_argument(
        "--token", default=None, type=v.text, help="dashboard control token (default: random)"
    )
    s.add_argument("--no-token", action="store_true", help="no dashboard token (loopback only)")
    add_ros2_arguments(s, v.domain_id, v.interface)
    _retrain_seconds(s, None)
    _planner(s)
    _drive_train(s)
    _quiet(s)
    s.set_defaults(run="twinnav.cli.missions:twin")


def add_reproduce(sub) -> None:
    s = sub.add_parser(
        "reproduce",
        help="the paper's comparison: TD3, TD3DT and the human-assisted twin on the test scenes",
        description="Evaluate TD3, TD3DT and hitl (scripted operator) on the test scenarios over "
        "seeds; write DIR/README.md (Table III with 95 % intervals, figures) and results.json.",
    )
    s.add_argument("--out", required=True, type=v.text, help="output folder")
    s.add_argument("--force", action="store_true", help="overwrite a report already in --out")
    quick = "1 seed (with --train: 3 min of training); about 2 min on 2 workers"
    s.add_argument("--quick", action="store_true", help=quick)
    s.add_argument("--seeds", type=v.seeds, default=None, help="seeds per scenario (default 3)")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--pretrained", action="store_true", help="use the shipped model (default)")
    g.add_argument("--train", action="store_true", help="pre-train a model first")
    s.add_argument("--model", type=v.text, help="policy run folder (default: the shipped model)")
    s.add_argument("--reality", default="default", type=v.text, help=REALITY_HELP)
    s.add_argument(
        "--planner", choices=PLANNERS, default="astar",
        help="astar (default): the twins with the planner beside the paper's methods; none: "
        "only the paper's",
    )  # fmt: skip
    _suite(s)
    s.add_argument(
        "--operator", "--teleop", dest="operator", choices=["scripted"], default="scripted",
        help="who assists hitl: the scripted operator, so the comparison is reproducible",
    )  # fmt: skip
    _execution_arguments(s)
    s.set_defaults(run="twinnav.cli.missions:reproduce")


def _execution_arguments(s, workers_help: str = "local worker processes (default: cores)") -> None:
    """--workers / --ray: where the tasks run (docs/CLUSTER.md)."""
    g = s.add_mutually_exclusive_group()
    g.add_argument("--workers", type=v.workers, default=None, help=workers_help)
    g.add_argument("--ray", metavar="ADDRESS", type=v.text, help="run on Ray: an address or auto")


def add_sweep(sub) -> None:
    s = sub.add_parser(
        "sweep",
        help="train a grid (seeds x TD3 config overrides) and evaluate each run",
        description="Train and evaluate every run of SWEEP.yaml (docs/CLUSTER.md); one folder "
        "per run, summary.{csv,json,md} and sweep.png; finished runs are kept, interrupted ones "
        "resume from their checkpoint.",
    )
    s.add_argument("sweep", metavar="SWEEP.yaml", type=v.text, help="the sweep file")
    s.add_argument("--out", required=True, type=v.text, help="output folder")
    s.add_argument(
        "--max-retries", type=v.retries, default=2, help="retries of a lost run (default 2)"
    )
    _execution_arguments(s)
    s.set_defaults(run="twinnav.cli.missions:sweep")


def add_robot_sim(sub) -> None:
    s = sub.add_parser(
        "robot-sim",
        help="the simulated physical Husky as its own ROS 2 process (real time, watchdog)",
        description="Run a scenario's true world with a reality gap as a ROS 2 robot: publishes "
        "scans and odometry, obeys cmd_vel, stops 0.5 s after the last command.",
    )
    robot_sim_arguments(s)
    s.set_defaults(run="twinnav.cli.missions:robot_sim")


def add_export(sub) -> None:
    s = sub.add_parser("export", help="export the actor to ONNX")
    s.add_argument("--model", type=v.text, help=MODEL_HELP)
    s.add_argument("--onnx", required=True, type=v.text, help="output .onnx file")
    s.set_defaults(run="twinnav.cli.learning:export")


def add_import_sb3(sub) -> None:
    s = sub.add_parser(
        "import-sb3",
        help="turn a stable-baselines3 TD3 model.zip into a policy file for --model",
        description="Read only the actor's weights of an SB3 TD3 archive (nothing is unpickled) "
        "and write them as a twinnav policy file that twin, eval and export accept.",
    )
    s.add_argument("archive", type=v.text, help="the SB3 model .zip (TD3 MlpPolicy, 2 ReLU layers)")
    s.add_argument("--out", required=True, type=v.text, help="output policy .safetensors file")
    s.set_defaults(run="twinnav.cli.learning:import_sb3")


def add_bench(sub) -> None:
    s = sub.add_parser("bench", help="measure speed against the peers (prints figures)")
    s.add_argument(
        "what",
        choices=["sim", "td3", "twin", "retrain", "ros2", "cluster"],
        help="sim: simulator vs IR-SIM; td3: updates/s vs stable-baselines3; twin: "
        "control-cycle latency; retrain: hitl vs td3dt; ros2: DDS latency; cluster: Ray vs "
        "the pool",
    )
    s.add_argument("--json", type=v.text, help="also write the figures to this JSON file")
    s.add_argument("--quick", action="store_true", help="fewer steps (a smoke run)")
    # bench retrain only: a subset of its captured halts, and what retraining may change
    s.add_argument("--scenarios", type=v.text, help="retrain: comma-separated scenario names")
    s.add_argument("--seeds", type=v.seeds, help="retrain: seeds per scenario (3; --quick 1)")
    s.add_argument("--repeats", type=v.seeds, help="retrain: retrainings per halt (3; --quick 1)")
    s.add_argument("--no-course", action="store_true",
                   help="retrain: never change course on a stall (the comparison)")  # fmt: skip
    _execution_arguments(s, "retrain: halts on this many local processes (default: 1, here)")
    s.set_defaults(run="twinnav.cli.learning:bench")


def add_log(sub) -> None:
    s = sub.add_parser(
        "log",
        help="inspect, repair or draw an MCAP run log; the Foxglove layout",
        description="info: size, completeness, time range and topics. repair: write what is "
        "readable as a new complete file with summary and footer (default FILE.repaired.mcap). "
        "preview: a PNG of what the log holds (matplotlib, not Foxglove). layout: the shipped "
        "Foxglove layout's path, or a copy with --out. docs/FOXGLOVE.md.",
    )
    s.add_argument("action", choices=["info", "repair", "preview", "layout"])
    s.add_argument("file", nargs="?", default=None, type=v.text, help="an MCAP run log")
    s.add_argument("-o", "--out", type=v.text, help="the output file (repair, preview, layout)")
    s.add_argument("--force", action="store_true", help="overwrite the output file")
    s.add_argument(
        "--at",
        type=v.real(0.0, 1e9, lo_open=False),
        default=None,
        help="preview: seconds into the log to draw (default: the first retraining)",
    )
    s.set_defaults(run="twinnav.cli.logs:log")


COMMANDS = (
    add_demo, add_scenarios, add_sim, add_train, add_eval, add_twin, add_reproduce, add_robot_sim,
    add_sweep, add_export, add_import_sb3, add_bench, add_log,
)  # fmt: skip


def add_commands(parser: argparse.ArgumentParser) -> None:
    """Every sub-command, in the order ``twinnav --help`` lists them."""
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for add in COMMANDS:
        add(sub)
