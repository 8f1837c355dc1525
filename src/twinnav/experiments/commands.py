"""The bodies of ``twinnav train``, ``eval``, ``twin`` and ``export`` (cli.py parses)."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from twinnav.errors import UserError


def _td3_config(args, base=None):
    from twinnav.agent.config import ConfigError, TD3Config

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
    from twinnav.agent.checkpoint import load_checkpoint, save_policy
    from twinnav.agent.train import Trainer, TrainSettings
    from twinnav.sim.scenario import load_scenario

    load_scenario(args.scenario)  # a bad scenario fails here, with its message
    out = Path(args.out)
    cfg = None
    if getattr(args, "recipe", "paper") == "shipped":
        from twinnav.agent.recipe import SHIPPED_SETTINGS, shipped_td3_config

        cfg = shipped_td3_config()
        base = SHIPPED_SETTINGS
    else:
        base = TrainSettings()
    if args.resume and (out / "latest").exists():
        cfg = load_checkpoint(out).agent.config  # the run's own hyperparameters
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
    )
    if args.utd is not None:
        settings.utd = args.utd
    trainer = Trainer(out, settings, cfg, resume=args.resume)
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


def evaluate(args) -> int:
    from twinnav.experiments.evaluate import run_episodes, summarize
    from twinnav.experiments.missions import load_pretrained, run_mission, summarize_missions
    from twinnav.sim.scenario import load_scenario

    scenarios = args.scenario or ["test-static", "test-close", "test-dense", "test-dynamic"]
    for sc in scenarios:
        load_scenario(sc)
    pre = load_pretrained(args.model)
    if args.method == "td3" and args.reality is None and args.robot == "sim":
        res = summarize(run_episodes(pre.agent.act, scenarios, args.episodes, args.seed, pre.nav))
        report = {"method": "td3", "world": "simulation", **res}
    else:
        reports = []
        runlog = None
        if getattr(args, "log", None):
            from twinnav.runlog import RunLog

            runlog = RunLog(args.log)
        for sc in scenarios:
            for k in range(args.episodes):
                recorder = None
                if runlog is not None:
                    from twinnav.experiments.recording import MissionRecorder

                    recorder = MissionRecorder(load_scenario(sc), runlog=runlog)
                    runlog.event({"mission": sc, "method": args.method, "seed": args.seed + k}, 0.0)
                human = _human(
                    args.method, getattr(args, "operator", "scripted"), sc, args.seed + k
                )
                rep = run_mission(
                    sc,
                    args.method,
                    pre,
                    settings=_settings(args),
                    reality=args.reality or "default",
                    seed=args.seed + k,
                    robot=args.robot,
                    human=human,
                    on_cycle=recorder.on_cycle if recorder is not None else None,
                )
                print(rep.summary(), file=sys.stderr)
                reports.append(rep)
        if runlog is not None:
            runlog.close()
        report = {
            "method": args.method,
            "world": f"{args.robot}, reality {args.reality or 'default'}",
            **summarize_missions(reports),
            "missions": [r.to_dict() for r in reports],
        }
    report["model"] = pre.source
    print(_table(report))
    if args.json:
        from twinnav.io import write_json

        write_json(args.json, report)
    return 0


def _table(report: dict) -> str:
    lines = [f"{'scenario':14s} {'success':>8s} {'collision':>9s} {'timeout':>8s} {'travel s':>9s}"]
    rows = list(report["per_scenario"].items()) + [("all", report)]
    for name, r in rows:
        t = r["mean_travel_time_s"]
        lines.append(
            f"{name:14s} {r['success_rate']:8.0%} {r['collision_rate']:9.0%} "
            f"{r['timeout_rate']:8.0%} {'-' if t is None else f'{t:9.1f}':>9s}"
        )
    return f"method {report['method']} ({report['world']}), {report['episodes']} episodes\n" + (
        "\n".join(lines)
    )


def _settings(args):
    from twinnav.twin.retrain import RetrainSettings
    from twinnav.twin.runtime import TwinSettings

    seconds = getattr(args, "retrain_seconds", None)
    return TwinSettings(retrain=RetrainSettings(max_seconds=seconds)) if seconds else None


def _human(method: str, teleop: str, scenario, seed: int):
    if method != "hitl":
        return None
    from twinnav.human.operators import KeyboardHuman, ScriptedHuman
    from twinnav.sim.scenario import load_scenario

    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    if teleop == "keyboard":
        return KeyboardHuman()
    return ScriptedHuman(sc.width, sc.height, seed=seed)


# -- twin ---------------------------------------------------------------------------------------


def twin(args) -> int:
    from twinnav.experiments.missions import load_pretrained, run_mission
    from twinnav.experiments.recording import MissionRecorder
    from twinnav.sim.scenario import load_scenario

    sc = load_scenario(args.scenario)
    pre = load_pretrained(args.model)
    if args.teleop == "web" and args.method == "hitl":
        from twinnav.dashboard import WebHuman

        human = WebHuman()
        args.dashboard = True  # the web operator needs the page
    else:
        human = _human(args.method, args.teleop, sc, args.seed)
    recorder = MissionRecorder(sc, gif=args.gif, log=args.log)
    on_runtime = None
    if args.dashboard:
        from twinnav.dashboard import Dashboard, pace

        def on_runtime(rt):
            if args.robot != "ros2":
                pace(rt)  # a simulated robot would otherwise run faster than anyone can watch
            dash = Dashboard(rt, host=args.host, port=args.port)
            dash.start()
            return dash.stop

    kwargs = dict(
        settings=_settings(args),
        reality=args.reality,
        seed=args.seed,
        robot=args.robot,
        human=human,
        on_cycle=recorder.on_cycle,
        measure_forgetting=args.method != "td3",
        on_runtime=on_runtime,
    )
    try:
        if args.robot == "ros2":
            from twinnav.robots.robot_sim import ros2_setup

            with ros2_setup(args) as (config, note):
                print(f"ROS 2: namespace {config.namespace}, domain {config.domain_id}, {note}")
                rep = run_mission(sc, args.method, pre, ros2_config=config, **kwargs)
        else:
            rep = run_mission(sc, args.method, pre, **kwargs)
    finally:
        if hasattr(human, "close"):
            human.close()
        recorder.close()
    print(rep.summary())
    if args.gif:
        print(f"wrote {args.gif}")
    if args.json:
        from twinnav.io import write_json

        write_json(args.json, rep.to_dict())
    return 0


# -- export -------------------------------------------------------------------------------------


def export(args) -> int:
    from twinnav.agent.export import export_onnx
    from twinnav.experiments.missions import load_pretrained

    pre = load_pretrained(args.model)
    # a policy file loads as an actor-only wrapper: export its actor (a run folder: the agent)
    export_onnx(getattr(pre.agent, "policy", pre.agent).actor, args.onnx, pre.nav.obs_dim)
    print(f"wrote {args.onnx} (input 'obs' [batch, {pre.nav.obs_dim}], output 'action' [batch, 2])")
    return 0
