"""The bodies of ``twinnav train``, ``eval``, ``twin`` and ``export`` (cli.py parses).

Every output path is checked before the work starts; every user error is a ``TwinnavError``
(one line from the CLI, exit 2).
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import sys
from pathlib import Path

from twinnav.agent.checkpoint import save_policy
from twinnav.agent.config import ConfigError, TD3Config
from twinnav.agent.export import export_onnx
from twinnav.agent.recipe import (
    HUSKY_SETTINGS,
    SHIPPED_SETTINGS,
    husky_td3_config,
    shipped_td3_config,
)
from twinnav.agent.runfolder import resume_config
from twinnav.agent.train import Trainer, TrainSettings
from twinnav.dashboard import Dashboard, WebHuman, pace
from twinnav.errors import UserError
from twinnav.experiments import eval_layer
from twinnav.experiments.evaluate import run_episodes, summarize
from twinnav.experiments.missions import (
    MissionHooks,
    load_pretrained,
    run_mission,
    summarize_missions,
)
from twinnav.experiments.planner_report import per_family, suite_scenarios
from twinnav.experiments.pretrained import DEFAULT_MODEL
from twinnav.experiments.recording import MissionRecorder
from twinnav.experiments.ros2_mission import Ros2Session, file_world, wants_ros2
from twinnav.experiments.status import StatusLine, with_status
from twinnav.human.operators import make_operator
from twinnav.io import write_json
from twinnav.outputs import check_output_file
from twinnav.robots.reality import load_profile
from twinnav.robots.robot_sim import ros2_setup
from twinnav.sim.scenario import Scenario, scenario_name
from twinnav.sim.worlds import load_scenario
from twinnav.twin.modes import Mode
from twinnav.twin.navigation import method_name
from twinnav.twin.retrain import RetrainSettings
from twinnav.twin.runtime import TwinSettings
from twinnav.types import Outcome

DEFAULT_EVAL_SCENARIOS = ["test-static", "test-close", "test-dense", "test-dynamic"]


def _td3_config(args, base=None):
    cfg = base or TD3Config()
    if getattr(args, "config", None):
        path = Path(args.config)
        try:
            data = json.loads(path.read_text())
        except FileNotFoundError:
            raise UserError(f"{path}: file not found") from None
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
            raise UserError(f"{path}: not a JSON file: {e}") from None
        if not isinstance(data, dict):
            raise UserError(f"{path}: expected a JSON object of TD3Config fields")
        try:
            cfg = TD3Config.from_dict({**cfg.to_dict(), **data})
        except ConfigError as e:
            raise UserError(f"{path}: {e}") from None
    if getattr(args, "device", None):
        cfg = dataclasses.replace(cfg, device=args.device)
    seed = getattr(args, "seed", None)
    if seed is not None and not getattr(args, "resume", False):
        cfg = dataclasses.replace(cfg, seed=seed)
    return cfg


# -- train --------------------------------------------------------------------------------------


def train(args) -> int:
    load_scenario(args.scenario)  # a bad scenario fails here, with its message
    out = Path(args.out)
    cfg = None
    recipe = getattr(args, "recipe", "paper")
    init = getattr(args, "init", None)
    if recipe == "shipped":
        cfg, base = shipped_td3_config(), SHIPPED_SETTINGS
    elif recipe == "husky":  # fine-tunes the shipped model unless --init names another
        cfg, base = husky_td3_config(), HUSKY_SETTINGS
        init = init or str(DEFAULT_MODEL)
    else:
        base = TrainSettings()
    if args.resume:
        cfg = resume_config(out) or cfg  # the run's own hyperparameters
    cfg = _td3_config(args, cfg)
    settings = dataclasses.replace(
        base,
        scenario=args.scenario,
        episodes=args.episodes,
        envs=args.envs if args.envs is not None else base.envs,
        seed=args.seed,
        max_minutes=args.minutes if args.minutes is not None else base.max_minutes,
        target_success=args.target_success
        if args.target_success is not None
        else base.target_success,
        eval_every=args.eval_every,
        init=str(init) if init else None,
    )
    if args.utd is not None:
        settings.utd = args.utd
    restart = getattr(args, "restart", False)
    trainer = Trainer(out, settings, cfg, resume=args.resume, restart=restart)
    try:
        result = trainer.run()
    except KeyboardInterrupt:
        return 130
    meta = {
        "recipe": getattr(args, "recipe", "paper"),
        "nav": trainer.nav.to_dict(),
        "train": result,
        "scenario": args.scenario,
        "seed": args.seed,
        "command": " ".join(["twinnav"] + sys.argv[1:]),
    }
    save_policy(out / "policy.safetensors", trainer.agent, cfg, meta)
    print(
        f"trained {result['episodes']} episodes, {result['env_steps']} env steps, "
        f"{result['updates']} updates in {result['wall_s'] / 60:.1f} min ({result['stop']}); "
        f"policy: {out / 'policy.safetensors'}"
    )
    if result.get("best_eval"):
        b = result["best_eval"]
        print(
            f"best evaluation: {b['success_rate']:.0%} success at episode {b['episode']} "
            f"({b['wall_s'] / 60:.1f} min)"
        )
    return 0


# -- eval ---------------------------------------------------------------------------------------


def _eval_scenarios(args) -> list:
    """The scenarios of ``eval``: --scenario's, then the --suite's worlds (default: the tests)."""
    suite = getattr(args, "suite", None)
    scenarios = list(args.scenario or ([] if suite else DEFAULT_EVAL_SCENARIOS))
    for sc in scenarios:
        load_scenario(sc)
    if suite:
        scenarios += suite_scenarios(suite, getattr(args, "worlds", None) or 12, args.seed)
    return scenarios


def evaluate(args) -> int:
    scenarios = _eval_scenarios(args)
    if getattr(args, "suite", None) and args.episodes is None:
        args.episodes = 1  # one mission per suite world: the worlds are the samples
    args.episodes = args.episodes or 10
    check_output_file(args.json, "--json")
    check_output_file(getattr(args, "log", None), "--log")
    if args.reality is not None:
        load_profile(args.reality)  # a bad profile fails here, before the model loads
    backend = eval_layer.backend_for(args) if eval_layer.wants_layer(args) else None
    pre = load_pretrained(args.model)
    if args.method == "td3" and args.reality is None and args.robot == "sim":
        if backend is not None:  # --workers N / --ray: one task per scenario
            episodes = eval_layer.layer_episodes(
                backend, args.model, scenarios, args.episodes, args.seed
            )
        else:
            episodes = run_episodes(pre.agent.act, scenarios, args.episodes, args.seed, pre.nav)
        report = {"method": "td3", "world": "simulation", **summarize(episodes)}
        if getattr(args, "suite", None):
            report["per_family"] = per_family(episodes, summarize)
    else:
        if backend is not None:  # --workers N / --ray: one task per mission
            reports = eval_layer.layer_missions(
                backend, args, args.model, scenarios, _planner(args)
            )
        else:
            with _robot_setup(args) as ros2_config:
                reports = _eval_missions(args, pre, scenarios, ros2_config)
        report = {
            "method": method_name(args.method, _planner(args)),
            "world": f"{args.robot}, reality {args.reality or 'default'}",
            **summarize_missions(reports),
            "missions": [r.to_dict() for r in reports],
        }
        if getattr(args, "suite", None):
            report["per_family"] = per_family(reports, summarize_missions)
    report["model"] = pre.source
    print(_table(report))
    if args.json:
        write_json(args.json, report)
    return 0


def _eval_missions(args, pre, scenarios, ros2_config) -> list:
    """``args.episodes`` missions of every scenario; each summary on stderr as it ends."""
    runlog = _open_runlog(args.log) if getattr(args, "log", None) else None
    reports = []
    try:
        for sc in scenarios:
            for k in range(args.episodes):
                seed = args.seed + k
                hooks = MissionHooks()
                if runlog is not None:
                    world = sc if isinstance(sc, Scenario) else load_scenario(sc)
                    hooks.on_cycle = MissionRecorder(world, runlog=runlog).on_cycle
                    runlog.event({"mission": world.name, "method": args.method, "seed": seed}, 0.0)
                label = f"{scenario_name(sc)}:{seed}"
                status = None if getattr(args, "quiet", False) else StatusLine(label=label)
                hooks.on_cycle = with_status(hooks.on_cycle, status)
                hooks.on_retrain = status.on_retrain if status else None
                human = make_operator(args.method, getattr(args, "operator", "scripted"), sc, seed)
                rep = run_mission(
                    sc,
                    args.method,
                    pre,
                    settings=_settings(args),
                    reality=args.reality or "default",
                    seed=seed,
                    robot=args.robot,
                    human=human,
                    hooks=hooks,
                    ros2_config=ros2_config,
                )
                print(rep.summary(), file=sys.stderr)
                reports.append(rep)
    finally:
        if runlog is not None:
            runlog.close()
    return reports


def _open_runlog(path):
    from twinnav.runlog import RunLog  # the mcap extra

    return RunLog(path)


@contextlib.contextmanager
def _robot_setup(args):
    """The ROS 2 config (DDS set up as the options say) for ``--robot ros2``, else ``None``."""
    if args.robot != "ros2":
        yield None
        return
    try:
        with ros2_setup(args) as (config, note):
            print(
                f"ROS 2: namespace {config.namespace}, domain {config.domain_id}, {note}",
                file=sys.stderr,
            )
            yield config
    except ValueError as e:  # a bad namespace, domain id or --peer without --interface
        raise UserError(f"ROS 2 options: {e}") from None


def _table(report: dict) -> str:
    lines = [f"{'scenario':14s} {'success':>8s} {'collision':>9s} {'timeout':>8s} {'travel s':>9s}"
             f" {'waiting s':>9s} {'mission s':>9s}"]  # fmt: skip
    groups = report.get("per_family") or report["per_scenario"]  # the suite: per family
    rows = list(groups.items()) + [("all", report)]

    def sec(t) -> str:
        return "-" if t is None else f"{t:9.1f}"

    for name, r in rows:
        t = r["mean_travel_time_s"]
        lines.append(
            f"{name:14s} {r['success_rate']:8.0%} {r['collision_rate']:9.0%} "
            f"{r['timeout_rate']:8.0%} {sec(t):>9s} {sec(r.get('mean_waiting_time_s')):>9s} "
            f"{sec(r.get('mean_mission_time_s', t)):>9s}"
        )
    return f"method {report['method']} ({report['world']}), {report['episodes']} episodes\n" + (
        "\n".join(lines)
    )


def _planner(args) -> str:
    return "none" if args.method == "td3" else getattr(args, "planner", "none")


def _settings(args):
    seconds = getattr(args, "retrain_seconds", None)
    retrain = RetrainSettings(max_seconds=seconds) if seconds else RetrainSettings()
    drive = getattr(args, "drive_train", "auto")
    return TwinSettings(retrain=retrain, planner=_planner(args), drive_train=drive)


# -- twin ---------------------------------------------------------------------------------------


def _is_stale(reason: str) -> bool:
    return reason.startswith(("stale ", "no scan", "no odometry"))


def say_stale_data(rt, out=None) -> None:
    """Print on the terminal when the twin halts on stale robot data and when data flows again."""
    halted = {"stale": False}

    def on_transition(t) -> None:
        stale = t.target == Mode.HALTED and _is_stale(t.reason)
        if stale:
            print(
                f"twin: {t.reason} at t={t.time:.1f} s: robot held at zero velocity, "
                "waiting for its data",
                file=out or sys.stderr,
                flush=True,
            )
        elif halted["stale"]:
            print(
                f"twin: robot data again at t={t.time:.1f} s ({t.reason})",
                file=out or sys.stderr,
            )
        halted["stale"] = stale

    rt.modes.subscribe(on_transition)


def twin(args) -> int:
    sc = load_scenario(args.scenario)
    for option in ("json", "gif", "mp4", "log"):
        check_output_file(getattr(args, option, None), f"--{option}")
    load_profile(args.reality)
    if not wants_ros2(args):
        sc = file_world(args, sc)  # a bad map or goal fails here, before the model loads
        pre = load_pretrained(args.model)
        return _twin_mission(args, sc, pre, _operator(args, sc), None)
    pre = load_pretrained(args.model)
    try:
        with ros2_setup(args) as (config, note):
            print(f"ROS 2: namespace {config.namespace}, domain {config.domain_id}, {note}",
                  file=sys.stderr)  # fmt: skip
            with Ros2Session(args, sc, config).open() as ros:
                human = ros.human or _operator(args, ros.scenario)
                return _twin_mission(args, ros.scenario, pre, human, ros)
    except ValueError as e:  # a bad namespace, domain id or --peer without --interface
        raise UserError(f"ROS 2 options: {e}") from None


def _operator(args, sc):
    """The twin's operator; ``ros2`` is made by the ROS 2 session (``Ros2Session``)."""
    if args.operator == "web" and args.method == "hitl":
        args.dashboard = True  # the web operator needs the page
        return WebHuman()
    if args.operator == "ros2":
        return None
    return make_operator(args.method, args.operator, sc, args.seed)


def _twin_mission(args, sc, pre, human, ros) -> int:
    recorder = MissionRecorder(sc, gif=args.gif, log=args.log, mp4=getattr(args, "mp4", None))
    status = None if getattr(args, "quiet", False) else StatusLine()
    hooks = MissionHooks(
        on_cycle=with_status(recorder.on_cycle, status),
        on_retrain=status.on_retrain if status else None,
        on_runtime=recorder.on_runtime(_twin_watchers(args, ros)),
    )
    link = ros.link if ros is not None else None
    try:
        rep = run_mission(
            sc,
            args.method,
            pre,
            settings=_settings(args),
            reality=args.reality,
            seed=args.seed,
            robot=args.robot,
            human=human,
            measure_forgetting=args.method != "td3",
            hooks=hooks,
            ros2_config=ros.config if ros is not None else None,
            ros2_link=link,
        )
    finally:
        if hasattr(human, "close"):
            human.close()
        recorder.close()
    print(rep.summary())
    for option in ("gif", "mp4"):
        path = getattr(args, option, None)
        if path and Path(path).exists():
            print(f"wrote {path}")
    if args.json:
        write_json(args.json, rep.to_dict())
    return Outcome(rep.outcome).exit_code  # 0 for a mission that ran; 3 error, 4 robot lost


def _twin_watchers(args, ros=None):
    """``on_runtime`` of the twin command: stale-data notices, the live ROS 2 topics, and the
    dashboard if asked for."""
    live = ros.live if ros is not None else None

    def on_runtime(rt):
        say_stale_data(rt)
        if live is not None:
            live.attach(rt)
        if args.robot != "ros2" and (live is not None or args.dashboard):
            pace(rt)  # a simulated robot would otherwise run faster than anyone can watch
        if not args.dashboard:
            return None
        dash = Dashboard(rt, host=args.host, port=args.port, token=getattr(args, "token", None),
                         require_token=not getattr(args, "no_token", False))  # fmt: skip
        dash.start()
        return dash.stop

    return on_runtime


# -- export -------------------------------------------------------------------------------------


def export(args) -> int:
    check_output_file(args.onnx, "--onnx")
    pre = load_pretrained(args.model)
    # a policy file loads as an actor-only wrapper: export its actor (a run folder: the agent)
    export_onnx(getattr(pre.agent, "policy", pre.agent).actor, args.onnx, pre.nav.obs_dim)
    print(f"wrote {args.onnx} (input 'obs' [batch, {pre.nav.obs_dim}], output 'action' [batch, 2])")
    return 0
