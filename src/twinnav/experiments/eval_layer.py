"""``twinnav eval --workers N`` / ``--ray ADDRESS``: the evaluation's work as execution-layer tasks.

td3 in simulation runs one episode batch per scenario (``episodes_task``: the batch of that
scenario's episodes, episode k on seed+k, as in-process); a mission method (td3dt, hitl, or td3
under a reality profile) runs one task per mission (``mission_task``: scenario, seed+k). The
driver puts the results back in the in-process order, so the report is the same as without the
layer on the same seeds. Without either option (or ``--workers 1``) eval runs in-process as before.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field

from twinnav.errors import UserError
from twinnav.experiments.evaluate import EpisodeResult, run_episodes
from twinnav.experiments.execution import (
    Task,
    make_backend,
    raise_failures,
    retry_report,
    run_tasks,
    worker_cache,
)
from twinnav.experiments.missions import MissionReport, load_pretrained, run_mission
from twinnav.human.operators import make_operator
from twinnav.sim.scenario import scenario_name
from twinnav.twin.retrain import RetrainSettings
from twinnav.twin.runtime import TwinSettings

EPISODES_FN = "twinnav.experiments.eval_layer:episodes_task"
MISSION_FN = "twinnav.experiments.eval_layer:mission_task"


def wants_layer(args) -> bool:
    """True when ``--ray`` is given or ``--workers`` asks for more than one process."""
    workers = getattr(args, "workers", None)
    return bool(getattr(args, "ray", None)) or (workers is not None and workers > 1)


def backend_for(args):
    """The backend of ``--workers`` / ``--ray``; refuses what only runs in-process."""
    for option, bad in (
        ("--log", getattr(args, "log", None)),
        ("--robot ros2", getattr(args, "robot", "sim") == "ros2"),
        ("--operator keyboard", getattr(args, "operator", "scripted") != "scripted"),
    ):
        if bad:
            raise UserError(f"eval: {option} runs in this process only; drop --workers/--ray")
    return make_backend(getattr(args, "workers", None), getattr(args, "ray", None))


def _name(sc) -> str:
    return scenario_name(sc)


def _pretrained(model):
    return worker_cache(("pretrained", model), lambda: load_pretrained(model))


# -- tasks (run on a worker) --------------------------------------------------------------------


def episodes_task(inputs: dict, workdir) -> dict:
    """``episodes`` td3 episodes of one scenario from ``seed``: each episode's outcome and steps."""
    pre = _pretrained(inputs["model"])
    eps = run_episodes(pre.agent.act, [inputs["scenario"]], inputs["episodes"], inputs["seed"],
                       pre.nav)  # fmt: skip
    return {"episodes": [[e.scenario, e.seed, e.outcome, e.steps, e.travel_time_s] for e in eps]}


def mission_task(inputs: dict, workdir) -> dict:
    """One eval mission (scripted operator): its report as eval's JSON has it, and its summary."""
    pre = _pretrained(inputs["model"])
    sc, method, seed = inputs["scenario"], inputs["method"], inputs["seed"]
    seconds = inputs["retrain_seconds"]
    retrain = RetrainSettings(max_seconds=seconds) if seconds else RetrainSettings()
    rep = run_mission(
        sc,
        method,
        pre,
        settings=TwinSettings(
            retrain=retrain,
            planner=inputs["planner"],
            drive_train=inputs.get("drive_train", "auto"),
        ),  # fmt: skip
        reality=inputs["reality"],
        seed=seed,
        robot=inputs["robot"],
        human=make_operator(method, "scripted", sc, seed),
    )
    return {"report": rep.to_dict(), "summary": rep.summary()}


# -- the driver ---------------------------------------------------------------------------------


def layer_episodes(backend, model, scenarios, episodes: int, seed: int) -> list[EpisodeResult]:
    """td3 episodes of every scenario, one task per scenario; in-process order."""
    tasks = [
        Task(
            f"{i}:{_name(sc)}",
            EPISODES_FN,
            {"model": model, "scenario": sc, "episodes": episodes, "seed": seed},
        )  # fmt: skip
        for i, sc in enumerate(scenarios)
    ]
    outs = _run(tasks, backend)
    return [EpisodeResult(*row) for o in outs for row in o.result["episodes"]]


@dataclass
class ReturnedMission(MissionReport):
    """A mission report that came back from a task: ``to_dict`` is the task's own record."""

    record: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return dict(self.record)


def layer_missions(backend, args, model, scenarios, planner: str) -> list[MissionReport]:
    """``args.episodes`` missions of every scenario (seed+k), one task each; in-process order."""
    tasks = [
        Task(
            f"{i}:{_name(sc)}:{args.seed + k}",
            MISSION_FN,
            {
                "model": model,
                "scenario": sc,
                "method": args.method,
                "seed": args.seed + k,
                "reality": args.reality or "default",
                "robot": args.robot,
                "planner": planner,
                "drive_train": getattr(args, "drive_train", "auto"),
                "retrain_seconds": getattr(args, "retrain_seconds", None),
            },
        )  # fmt: skip
        for i, sc in enumerate(scenarios)
        for k in range(args.episodes)
    ]

    def done(o) -> None:
        if o.status == "ok":
            print(o.result["summary"], file=sys.stderr)

    reports = []
    for o in _run(tasks, backend, done):
        d = o.result["report"]
        rep = ReturnedMission(**{**d, "trajectory": [], "transitions": []}, record=d)
        reports.append(rep)
    return reports


def _run(tasks, backend, on_done=None):
    outs = run_tasks(tasks, backend, on_done=on_done, log=lambda m: print(m, file=sys.stderr))
    raise_failures(outs)
    for line in retry_report(outs):
        print(f"retried: {line}", file=sys.stderr)
    return outs
