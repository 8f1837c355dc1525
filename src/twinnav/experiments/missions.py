"""Twin missions on a physical robot: what ``twinnav twin`` and ``twinnav eval`` run.

Every mission starts from the same pre-trained model (retraining changes a copy). A mission is
three steps: the buffers it retrains from (``rehearsal.mission_buffers``), the physical robot
(``physical.open_robot``) and the twin runtime driving it; the ``MissionReport`` holds what
happened, with the forgetting measure when asked for.
"""

from __future__ import annotations

import copy
import math
from collections import Counter
from collections.abc import Callable
from dataclasses import asdict, dataclass

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.experiments.evaluate import run_episodes, summarize
from twinnav.experiments.physical import ROS2_CONNECT_TIMEOUT_S, open_robot
from twinnav.experiments.pretrained import (
    DEFAULT_MODEL,
    ActorOnly,
    Pretrained,
    can_retrain,
    load_pretrained,
)
from twinnav.experiments.rehearsal import (
    DEMO_CAPACITY,
    REHEARSAL_STEPS,
    mission_buffers,
    rehearsal_buffers,
)
from twinnav.sim.scenario import Scenario
from twinnav.sim.worlds import load_scenario
from twinnav.twin.navigation import method_name, split_method
from twinnav.twin.runtime import MissionResult, TwinRuntime, TwinSettings

__all__ = [  # the loaders and buffers live in pretrained.py and rehearsal.py; kept importable
    "DEFAULT_MODEL",
    "DEMO_CAPACITY",
    "REHEARSAL_STEPS",
    "COLLISION",
    "SUCCESS",
    "ActorOnly",
    "MissionHooks",
    "MissionReport",
    "Pretrained",
    "load_pretrained",
    "regression_success",
    "rehearsal_buffers",
    "run_mission",
    "summarize_missions",
]

# Mission outcomes the reports count (plain strings until twinnav.types.Outcome lands; a StrEnum
# compares equal to them, so switching is this one line). Any other outcome counts as a time-out.
SUCCESS, COLLISION = "success", "collision"


@dataclass
class MissionHooks:
    """What a caller watches: each control cycle, each retraining status, the runtime itself.

    ``on_runtime(rt)`` runs before the mission and may return a function called after it.
    """

    on_cycle: Callable | None = None  # (runtime, verdict) after every cycle
    on_retrain: Callable | None = None  # (status dict) during retraining
    on_runtime: Callable | None = None  # (runtime) -> stop function or None


@dataclass
class MissionReport:
    scenario: str
    method: str
    reality: str
    seed: int
    outcome: str
    travel_time_s: float
    mission_time_s: float
    steps: int
    retrainings: list
    min_clearance_m: float
    physical_collisions: int
    human_steps: int
    forgetting: list
    trajectory: list
    transitions: list
    max_pose_error_m: float = float("nan")  # [m] the pose driven on vs the truth (sim robots)
    waiting_time_s: float = 0.0  # [s] held in WAITING for movers to pass (not travel time)
    waits: int = 0  # waits begun ...
    waits_resolved: int = 0  # ... and those that ended with the way clear, without retraining
    recovery_steps: int = 0  # control steps the twin turned the robot on the spot (spin recovery)
    approach_steps: int = 0  # control steps the twin steered onto the goal (final approach)

    def summary(self) -> str:
        pose = (
            f", pose error up to {self.max_pose_error_m:.2f} m"
            if math.isfinite(self.max_pose_error_m)
            else ""
        )
        lines = [
            f"{self.scenario} / {self.method} / reality {self.reality} / seed {self.seed}: "
            f"{str(self.outcome).upper()}",
            f"  travel time {self.travel_time_s:.1f} s, waiting time {self.waiting_time_s:.1f} s, "
            f"mission time {self.mission_time_s:.1f} s "
            f"({self.steps} control steps), min clearance {self.min_clearance_m:.2f} m, "
            f"physical collisions {self.physical_collisions}" + pose,
        ]
        if self.waits:
            lines.append(f"  waited for movers {self.waits} times, {self.waits_resolved} "
                         "resolved without retraining")  # fmt: skip
        if self.recovery_steps:
            lines.append(f"  turned on the spot towards the path for {self.recovery_steps} "
                         "control steps (the twin's recovery, not the policy)")  # fmt: skip
        if self.approach_steps:
            lines.append(f"  steered onto the goal for {self.approach_steps} control steps "
                         "(the twin's final approach, not the policy)")  # fmt: skip
        for k, r in enumerate(self.retrainings):
            lines.append(
                f"  retraining {k + 1} at t={r['time_s']:.1f} s ({r['reason']}): "
                f"{r['seconds']:.1f} s, {r['episodes']} episodes, {r['updates']} updates, "
                f"{r['result']}" + (f", human steps {r['human_steps']}" if r["human_steps"] else "")
            )
        for f in self.forgetting:
            lines.append(
                f"  regression set: success {f['before']:.0%} before, {f['after']:.0%} after"
            )
        return "\n".join(lines)

    def to_dict(self) -> dict:
        d = asdict(self)
        d.pop("trajectory")
        d["outcome"] = str(self.outcome)
        d["transitions"] = [
            {"time_s": t.time, "from": str(t.source), "to": str(t.target), "reason": t.reason}
            for t in self.transitions
        ]
        return d


def regression_success(agent, nav: NavConfig, episodes: int = 10, seed: int = 900_000) -> float:
    """Success on a fixed set of training episodes: the forgetting measure."""
    return summarize(run_episodes(agent.act, ["train"], episodes, seed, nav))["success_rate"]


def run_mission(
    scenario: str | Scenario,
    method: str,
    pre: Pretrained,
    *,
    reality="default",
    seed: int = 0,
    robot: str = "sim",
    human=None,
    settings: TwinSettings | None = None,
    buffers=None,
    measure_forgetting: bool = False,
    hooks: MissionHooks | None = None,
    ros2_config=None,
    connect_timeout_s: float = ROS2_CONNECT_TIMEOUT_S,
    ros2_link=None,
) -> MissionReport:
    """One mission of ``method`` (td3, td3dt, hitl) with a fresh copy of the pre-trained model.

    ``robot`` is sim, irsim or ros2 (``ros2_config`` says where; ``None``: the defaults);
    ``buffers`` default to the model's own or a rehearsal; ``measure_forgetting`` runs the
    regression set before and after a retraining. ``ros2_link``: a connected ``Ros2Robot`` to
    drive (the caller closes it), instead of connecting from ``ros2_config``.
    """
    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    method, planner = split_method(method)  # "td3dt+astar": td3dt with the planner
    if method != "td3" and not can_retrain(pre):
        pre.agent.update(None)  # raises the clear message: retraining needs the critics
    agent = copy.deepcopy(pre.agent)
    buffers = mission_buffers(pre, agent, method, seed, buffers)
    hooks = hooks or MissionHooks()
    forgetting = measure_forgetting and method != "td3"
    before = regression_success(agent, pre.nav) if forgetting else None
    with open_robot(
        robot,
        sc,
        reality=reality,
        seed=seed,
        nav=pre.nav,
        ros2_config=ros2_config,
        connect_timeout_s=connect_timeout_s,
        ros2_link=ros2_link,
    ) as phys:
        st = settings or TwinSettings()
        changes = {"method": method, "max_steps": sc.max_steps}
        if planner != "none":
            changes["planner"] = planner
        if phys.realtime:
            changes["realtime"] = True
        st = TwinSettings(**{**st.__dict__, **changes})
        rt = TwinRuntime(
            phys.robot,
            sc.width,
            sc.height,
            phys.goal,
            agent,
            st,
            nav=pre.nav,
            buffers=buffers,
            human=human,
            on_cycle=hooks.on_cycle,
            seed=seed,
        )
        rt.on_retrain_status = hooks.on_retrain
        res = _run(rt, hooks.on_runtime)
    measured = []
    if before is not None and res.retrainings:
        measured.append({"before": before, "after": regression_success(agent, pre.nav)})
    name = method_name(method, st.planner if method != "td3" else "none")
    return _report(sc, name, reality, seed, res, measured)


def _run(rt: TwinRuntime, on_runtime) -> MissionResult:
    stop = on_runtime(rt) if on_runtime is not None else None
    try:
        return rt.run()
    finally:
        if stop is not None:
            stop()


def _report(sc: Scenario, method, reality, seed, res: MissionResult, forgetting) -> MissionReport:
    return MissionReport(
        scenario=sc.name,
        method=method,
        reality=reality if isinstance(reality, str) else "custom",
        seed=seed,
        outcome=res.outcome,
        travel_time_s=res.travel_time_s,
        mission_time_s=res.mission_time_s,
        steps=res.steps,
        retrainings=res.retrainings,
        min_clearance_m=res.min_clearance_m if math.isfinite(res.min_clearance_m) else math.nan,
        physical_collisions=res.physical_collisions,
        human_steps=res.human_steps,
        forgetting=forgetting,
        trajectory=res.trajectory,
        transitions=res.transitions,
        max_pose_error_m=res.max_pose_error_m,
        waiting_time_s=res.waiting_time_s,
        waits=res.waits,
        waits_resolved=res.waits_resolved,
        recovery_steps=res.recovery_steps,
        approach_steps=res.approach_steps,
    )


def summarize_missions(reports: list[MissionReport]) -> dict:
    """The eval JSON block for missions: rates, times, retraining figures."""
    out = _block(reports)
    names = list(dict.fromkeys(r.scenario for r in reports))
    out["per_scenario"] = {n: _block([r for r in reports if r.scenario == n]) for n in names}
    return out


def _block(rs: list[MissionReport]) -> dict:
    n = len(rs)
    counts = Counter(str(r.outcome) for r in rs)  # the outcome's string, plain or enum

    def rate(c: int) -> float:
        return c / n if n else 0.0

    succ = [r for r in rs if r.outcome == SUCCESS]
    retr = [x for r in rs for x in r.retrainings]
    return {
        "episodes": n,
        "success_rate": rate(counts[SUCCESS]),
        "collision_rate": rate(counts[COLLISION]),
        "timeout_rate": rate(n - counts[SUCCESS] - counts[COLLISION]),
        "mean_travel_time_s": _mean([r.travel_time_s for r in succ]),
        "mean_mission_time_s": _mean([r.mission_time_s for r in succ]),
        "mean_waiting_time_s": _mean([r.waiting_time_s for r in succ]),
        "waits": sum(r.waits for r in rs),
        "waits_resolved": sum(r.waits_resolved for r in rs),  # retrainings a wait avoided
        "recovery_steps": sum(r.recovery_steps for r in rs),  # the twin's turns, not the policy
        "approach_steps": sum(r.approach_steps for r in rs),  # the twin's final approaches
        "retrainings": len(retr),
        "mean_retrain_time_s": _mean([x["seconds"] for x in retr]),
        "physical_collisions": sum(r.physical_collisions for r in rs),
        "min_clearance_m": float(np.nanmin([r.min_clearance_m for r in rs])) if rs else None,
        "human_steps": sum(r.human_steps for r in rs),
        "human_steps_per_retraining": [x["human_steps"] for x in retr],
        "median_human_steps": _median([x["human_steps"] for x in retr if x["episodes"] > 0]),
        "retrainings_wall_capped": sum(bool(x.get("wall_capped")) for x in retr),
        "outcomes": dict(counts),
    }


def _mean(values: list) -> float | None:
    return float(np.mean(values)) if values else None


def _median(values: list) -> float | None:
    return float(np.median(values)) if values else None
