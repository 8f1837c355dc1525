"""Twin missions on a simulated physical robot: what ``twinnav twin`` and ``twinnav eval`` run.

Every mission starts from the same pre-trained model (retraining changes a copy). Retraining
needs the pre-training buffers; the shipped model carries no buffers (1e6 transitions would be
hundreds of MB), so when none are given a *rehearsal* set is collected first: episodes of the
training scenario driven by the pre-trained policy with exploration noise, into both buffers.
"""

from __future__ import annotations

import copy
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from twinnav.agent.buffers import MixedSampler, PrioritizedBuffer, ReplayBuffer
from twinnav.envs.config import NavConfig
from twinnav.envs.vector import LidarNavVectorEnv
from twinnav.sim.scenario import Scenario, load_scenario
from twinnav.twin.runtime import MissionResult, TwinRuntime, TwinSettings

DEFAULT_MODEL = Path(__file__).resolve().parent.parent / "models" / "td3-husky"
REHEARSAL_STEPS = 20_000  # transitions of the training scenario collected for retraining
DEMO_CAPACITY = 5_000  # protected demonstration slots in the priority buffer


@dataclass
class Pretrained:
    agent: object
    nav: NavConfig
    meta: dict
    source: str
    buffers: tuple | None = None  # (sampler, replay, priority) when the model came with them


def load_pretrained(model: str | Path | None = None) -> Pretrained:
    """The shipped model (default), a training run folder or checkpoint, or a policy file.

    A policy file (``policy.safetensors``) holds the actor alone: enough for ``td3``; retraining
    (``td3dt``, ``hitl``) needs the critics too, so give it a run folder or checkpoint.
    """
    from twinnav.agent.checkpoint import load_checkpoint, load_policy

    path = Path(model) if model else DEFAULT_MODEL
    if path.is_file():
        pol = load_policy(path)
        nav = NavConfig.from_dict(pol.meta.get("nav", {}))
        return Pretrained(_ActorOnly(pol), nav, pol.meta, str(path))
    ck = load_checkpoint(path)
    nav = NavConfig.from_dict(ck.meta.get("nav", {}))
    buffers = None
    if ck.arrays:
        cfg = ck.config
        replay = ReplayBuffer(cfg.replay_size, nav.obs_dim, 2)
        priority = PrioritizedBuffer(cfg.priority_size, nav.obs_dim, 2, alpha=cfg.priority_alpha)
        replay.load_state_dict({k[7:]: v for k, v in ck.arrays.items() if k.startswith("replay/")})
        priority.load_state_dict(
            {k[9:]: v for k, v in ck.arrays.items() if k.startswith("priority/")}
        )
        buffers = (MixedSampler(replay, priority, cfg.priority_fraction), replay, priority)
    return Pretrained(ck.agent, nav, ck.meta, str(path), buffers)


class _ActorOnly:
    """A shipped actor behind the agent's ``act``; it cannot learn (no critics)."""

    def __init__(self, policy):
        self.policy = policy
        self.config = policy.config

    def act(self, obs, noise_sigma: float = 0.0, rng=None):
        out = self.policy.act(obs)
        if noise_sigma > 0:
            out = np.clip(
                out + (rng or np.random.default_rng()).normal(0, noise_sigma, out.shape), -1, 1
            ).astype(np.float32)
        return out

    def update(self, batch):
        from twinnav.errors import UserError

        raise UserError(
            f"{self.policy.path}: a policy file has no critics and cannot retrain; "
            "give a training run folder or checkpoint with --model"
        )


def rehearsal_buffers(
    agent,
    nav: NavConfig,
    steps: int = REHEARSAL_STEPS,
    seed: int = 0,
    scenario: str = "train",
    envs: int = 32,
):
    """Fresh (sampler, replay, priority) filled with the policy's own noisy training episodes."""
    cfg = agent.config
    cap = max(steps * 4, 50_000)
    replay = ReplayBuffer(cap, nav.obs_dim, 2)
    priority = PrioritizedBuffer(
        cap + DEMO_CAPACITY, nav.obs_dim, 2, alpha=cfg.priority_alpha, demo_capacity=DEMO_CAPACITY
    )
    vec = LidarNavVectorEnv(envs, scenario, nav)
    obs, _ = vec.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(max(1, steps // envs)):
        a = agent.act(obs, noise_sigma=0.3, rng=rng)
        nxt, r, term, trunc, info = vec.step(a)
        real = nxt.copy()
        done = term | trunc
        if done.any():
            real[done] = info["final_obs"][done]
        tr = (obs, a, r.astype(np.float32), real, term.astype(np.float32))
        replay.add(*tr)
        priority.add(*tr)
        obs = nxt
    return MixedSampler(replay, priority, cfg.priority_fraction), replay, priority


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

    def summary(self) -> str:
        lines = [
            f"{self.scenario} / {self.method} / reality {self.reality} / seed {self.seed}: "
            f"{self.outcome.upper()}",
            f"  travel time {self.travel_time_s:.1f} s, mission time {self.mission_time_s:.1f} s "
            f"({self.steps} control steps), min clearance {self.min_clearance_m:.2f} m, "
            f"physical collisions {self.physical_collisions}"
            + (
                f", pose error up to {self.max_pose_error_m:.2f} m"
                if math.isfinite(self.max_pose_error_m)
                else ""
            ),
        ]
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
        d["transitions"] = [
            {"time_s": t.time, "from": str(t.source), "to": str(t.target), "reason": t.reason}
            for t in self.transitions
        ]
        return d


def regression_success(agent, nav: NavConfig, episodes: int = 10, seed: int = 900_000) -> float:
    """Success on a fixed set of training episodes: the forgetting measure."""
    from twinnav.experiments.evaluate import run_episodes, summarize

    return summarize(run_episodes(agent.act, ["train"], episodes, seed, nav))["success_rate"]


def run_mission(
    scenario: str | Scenario,
    method: str,
    pre: Pretrained,
    *,
    reality: str = "default",
    seed: int = 0,
    robot: str = "sim",
    human=None,
    settings: TwinSettings | None = None,
    buffers=None,
    measure_forgetting: bool = False,
    on_cycle=None,
    on_retrain=None,
    on_runtime=None,
    ros2_config=None,
    ros2_link=None,
) -> MissionReport:
    """One mission of ``method`` (td3, td3dt, hitl) with a fresh copy of the pre-trained model.

    ``ros2_link``: a connected ``Ros2Robot`` to drive (``robot="ros2"``; the caller closes it),
    else one is made from ``ros2_config``.
    """
    from twinnav.robots.simulated import SimulatedRobot

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if method != "td3" and isinstance(pre.agent, _ActorOnly):
        pre.agent.update(None)  # raises the clear message: retraining needs the critics
    agent = copy.deepcopy(pre.agent)
    st = settings or TwinSettings()
    st = TwinSettings(**{**st.__dict__, "method": method, "max_steps": sc.max_steps})
    if method != "td3" and buffers is None:
        if pre.buffers:  # a copy: retraining writes to them, and every mission starts the same
            buffers = copy.deepcopy(pre.buffers)
        else:
            buffers = rehearsal_buffers(agent, pre.nav, seed=seed)
    if robot == "sim":
        phys = SimulatedRobot(sc, reality, seed=seed, config=pre.nav)
    elif robot == "irsim":
        from twinnav.robots.irsim_robot import IrsimRobot

        phys = IrsimRobot(sc, reality, seed=seed, config=pre.nav)
    elif robot == "ros2":
        from twinnav.robots.frames import ArenaFrame
        from twinnav.robots.ros2.link import Ros2Robot

        link = ros2_link or Ros2Robot(ros2_config)
        if ros2_link is None and not link.wait_connected(10.0):
            link.close()
            from twinnav.errors import UserError

            raise UserError(
                f"no robot on ROS 2 (namespace {ros2_config.namespace}, domain "
                f"{ros2_config.domain_id}) within 10 s"
            )
        phys = ArenaFrame(link, sc.robot)  # the robot's odom starts at the scenario's start
        st = TwinSettings(**{**st.__dict__, "realtime": True})
    else:
        raise ValueError(f"unknown robot backend {robot!r}")
    before = regression_success(agent, pre.nav) if measure_forgetting and method != "td3" else None
    goal = getattr(phys, "goal", sc.goal) if robot != "ros2" else sc.goal  # episode's goal
    rt = TwinRuntime(
        phys,
        sc.width,
        sc.height,
        goal,
        agent,
        st,
        nav=pre.nav,
        buffers=buffers,
        human=human,
        on_cycle=on_cycle,
        seed=seed,
    )
    rt.on_retrain_status = on_retrain
    stop = on_runtime(rt) if on_runtime is not None else None
    try:
        res: MissionResult = rt.run()
    finally:
        if stop is not None:
            stop()
        if robot == "ros2" and ros2_link is None:
            phys.robot.close()
    forgetting = []
    if before is not None and res.retrainings:
        forgetting.append({"before": before, "after": regression_success(agent, pre.nav)})
    min_clear = res.min_clearance_m if math.isfinite(res.min_clearance_m) else float("nan")
    return MissionReport(
        sc.name,
        method,
        reality if isinstance(reality, str) else "custom",
        seed,
        res.outcome,
        res.travel_time_s,
        res.mission_time_s,
        res.steps,
        res.retrainings,
        min_clear,
        res.physical_collisions,
        res.human_steps,
        forgetting,
        res.trajectory,
        res.transitions,
        res.max_pose_error_m,
    )


def summarize_missions(reports: list[MissionReport]) -> dict:
    """The eval JSON block for missions: rates, times, retraining figures."""

    def block(rs):
        n = len(rs)
        succ = [r for r in rs if r.outcome == "success"]
        retr = [x for r in rs for x in r.retrainings]
        return {
            "episodes": n,
            "success_rate": len(succ) / n if n else 0.0,
            "collision_rate": sum(r.outcome == "collision" for r in rs) / n if n else 0.0,
            "timeout_rate": sum(r.outcome not in ("success", "collision") for r in rs) / n
            if n
            else 0.0,
            "mean_travel_time_s": float(np.mean([r.travel_time_s for r in succ])) if succ else None,
            "mean_mission_time_s": float(np.mean([r.mission_time_s for r in succ]))
            if succ
            else None,
            "retrainings": len(retr),
            "mean_retrain_time_s": float(np.mean([x["seconds"] for x in retr])) if retr else None,
            "physical_collisions": sum(r.physical_collisions for r in rs),
            "min_clearance_m": float(np.nanmin([r.min_clearance_m for r in rs])) if rs else None,
            "human_steps": sum(r.human_steps for r in rs),
            "human_steps_per_retraining": [x["human_steps"] for x in retr],
            "outcomes": {o: sum(r.outcome == o for r in rs) for o in {r.outcome for r in rs}},
        }

    out = block(reports)
    names = list(dict.fromkeys(r.scenario for r in reports))
    out["per_scenario"] = {n: block([r for r in reports if r.scenario == n]) for n in names}
    return out
