"""The twin's control loop: robot -> perception -> twin -> policy -> safety check -> robot.

Each control cycle (10 Hz):

1. read the newest scan and odometry from the robot (stale data halts it); the twin methods
   correct the odometry's drift against the known walls (:mod:`twinnav.twin.localization`);
2. perception turns the scan into obstacles, the tracker follows them across scans (an obstacle
   counts as moving only where the scan saw empty the place it left);
3. the virtual twin is rebuilt from the tracks, the virtual robot at the odometry pose;
4. the policy acts on the twin's own clean observation;
5. the safety check rolls the twin forward; only a safe action is forwarded to the robot.

On risk the robot gets zero velocity at once; with method ``td3dt`` (or ``hitl``, with a human)
the model retrains in the twin from the present snapshot and the mission resumes when a
validation rollout reaches the goal. With method ``td3`` there is no twin: the pre-trained policy
drives the robot directly on its raw scans (the paper's TD3 baseline).
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.robots.base import Odometry, Robot, Scan
from twinnav.twin.freespace import free_space_probe
from twinnav.twin.localization import WallLocalizer, odom_at
from twinnav.twin.mirror import VirtualTwin
from twinnav.twin.modes import Mode, ModeMachine
from twinnav.twin.perception import Perception
from twinnav.twin.policy import NumpyActor
from twinnav.twin.retrain import HumanInput, Retrainer, RetrainSettings
from twinnav.twin.safety import SafetyCheck, SafetySettings, Verdict
from twinnav.twin.tracking import Tracker

METHODS = ("td3", "td3dt", "hitl")


@dataclass
class TwinSettings:
    method: str = "td3dt"
    control_dt: float = 0.1  # [s] 10 Hz
    max_steps: int = 500  # physical control steps before a time-out
    max_retrainings: int = 5  # retrainings that had to learn; then an operator is needed
    max_risk_events: int = 30  # halts of any kind (also those the policy already solved)
    realtime: bool = False  # pace cycles by the wall clock (a real robot); sim robots advance
    localize: bool = True  # twin methods correct odometry drift against the known walls
    safety: SafetySettings = field(default_factory=SafetySettings)
    retrain: RetrainSettings = field(default_factory=RetrainSettings)


@dataclass
class MissionResult:
    outcome: str  # success | collision | timeout | operator-needed | link-lost
    steps: int  # physical control steps driven
    travel_time_s: float  # steps * dt
    mission_time_s: float  # travel plus halted (retraining) time
    retrainings: list[dict]
    min_clearance_m: float  # true clearance where known, else the twin's
    physical_collisions: int
    human_steps: int
    transitions: list
    trajectory: list[tuple[float, float, float]]  # true poses where known, else odometry
    max_pose_error_m: float = float("nan")  # [m] pose the twin drove on vs the truth, if known


def observation_from_scan(scan: Scan, odom: Odometry, goal, prev_action, cfg: NavConfig):
    """The policy's observation from a raw scan, as the TD3 baseline builds it on a real robot.

    A NaN (invalid) or inf (no return) beam reads the range limit, like an empty sector.
    """
    r = np.asarray(scan.ranges, dtype=np.float64)
    r = np.where(np.isfinite(r), np.clip(r, 0.0, cfg.lidar_range), cfg.lidar_range)
    sectors = cfg.sector_of_beam(np.asarray(scan.angles, dtype=np.float64))
    obs = np.full(cfg.obs_dim, 1.0, np.float32)
    mins = np.full(cfg.n_sectors, cfg.lidar_range)
    valid = sectors >= 0
    np.minimum.at(mins, sectors[valid], r[valid])
    obs[: cfg.n_sectors] = mins / cfg.lidar_range
    gx, gy = goal[0] - odom.x, goal[1] - odom.y
    obs[cfg.n_sectors] = math.hypot(gx, gy) / cfg.distance_scale
    phi = (math.atan2(gy, gx) - odom.yaw + math.pi) % (2 * math.pi) - math.pi
    obs[cfg.n_sectors + 1] = phi / math.pi
    obs[cfg.n_sectors + 2 :] = prev_action
    return obs


@dataclass(frozen=True)
class _Retrain:
    reason: str


class TwinRuntime:
    def __init__(
        self,
        robot: Robot,
        width: float,
        height: float,
        goal: tuple[float, float],
        agent,
        settings: TwinSettings | None = None,
        *,
        nav: NavConfig | None = None,
        buffers=None,
        human: HumanInput | None = None,
        on_cycle: Callable[[TwinRuntime, Verdict | None], None] | None = None,
        seed: int = 0,
    ):
        self.robot = robot
        self.s = settings or TwinSettings()
        if self.s.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {self.s.method!r}")
        self.nav = nav or NavConfig()
        self.agent = agent
        self.goal = (float(goal[0]), float(goal[1]))
        self.twin = VirtualTwin(width, height, self.goal, self.nav)
        self.perception = Perception(width, height)
        self.tracker = Tracker()
        self.safety = SafetyCheck(self.s.safety)
        self.modes = ModeMachine(Mode.AUTONOMOUS)
        self.human = human if self.s.method == "hitl" else None
        self.retrainer = None
        if self.s.method != "td3":
            if buffers is None:
                raise ValueError("twin retraining needs the replay and priority buffers")
            sampler, replay, priority = buffers
            self.retrainer = Retrainer(
                agent,
                sampler,
                replay,
                priority,
                self.s.retrain,
                seed,
                self.s.safety.margin,
                self.s.safety.escape_band,
            )
        self.on_cycle = on_cycle
        # the TD3 baseline drives on raw odometry; the twin localises against its known walls
        self.localizer = (
            WallLocalizer(width, height) if self.s.method != "td3" and self.s.localize else None
        )
        self._actor = NumpyActor(agent)
        self.prev_action = self.nav.twist_to_action(0.0, 0.0).astype(np.float64)
        self.clock = 0.0  # [s] mission time: travel plus halted
        self.retrainings: list[dict] = []
        self.last_verdict: Verdict | None = None
        self.last_scan: Scan | None = None
        self.last_odom: Odometry | None = None
        self.command = (0.0, 0.0)
        self.estopped: str | None = None  # reason, while an emergency stop holds the robot
        self._robot_lock = threading.RLock()  # the robot is driven by one thread at a time
        self.retrain_status: dict | None = None  # latest retraining progress (for displays)
        self.on_retrain_status: Callable[[dict], None] | None = None

    # -- emergency stop (any thread) ---------------------------------------------------------

    def emergency_stop(self, reason: str = "emergency stop") -> None:
        """Halt the physical robot at once, from any mode and any thread, until released."""
        self.estopped = reason
        with self._robot_lock:  # waits at most for the cycle in progress (a few ms)
            self.robot.stop()
        self.command = (0.0, 0.0)

    def release(self) -> None:
        """Lift an emergency stop; the next cycle checks everything afresh."""
        self.estopped = None

    # -- one cycle -------------------------------------------------------------------------------

    def _policy(self, obs: np.ndarray) -> np.ndarray:
        return self._actor(obs)

    def cycle(self) -> str | None:
        """One control cycle; returns a mission outcome when the mission ends."""
        with self._robot_lock:
            ended = self._cycle()
        if isinstance(ended, _Retrain):  # retraining never touches the robot: no lock held
            return self._retrain(ended.reason)
        return ended

    def _cycle(self):
        robot = self.robot
        if self.estopped is not None:
            robot.stop()
            self.command = (0.0, 0.0)
            if self.modes.mode != Mode.HALTED or self.modes.reason != self.estopped:
                self.modes.to(Mode.HALTED, self.clock, self.estopped)
            return None
        now = robot.now()
        scan, odom = robot.latest_scan(), robot.latest_odometry()
        stale = self.safety.stale(now, scan and scan.stamp, odom and odom.stamp)
        if stale is not None:
            robot.stop()
            self.command = (0.0, 0.0)
            self.modes.to(Mode.HALTED, self.clock, stale)
            return None
        if self.localizer is not None:
            odom = self.localizer.correct(scan, odom)
        self.last_scan, self.last_odom = scan, odom
        if math.hypot(odom.x - self.goal[0], odom.y - self.goal[1]) < self.nav.goal_radius:
            robot.stop()
            return "success"
        if self.s.method == "td3":
            if self.modes.mode == Mode.HALTED:
                self.modes.to(Mode.AUTONOMOUS, self.clock, "fresh data")
            obs = observation_from_scan(scan, odom, self.goal, self.prev_action, self.nav)
            action = np.asarray(self._policy(obs), dtype=np.float64)
            self._forward(action)
            return None
        # obstacles placed from where the robot was when the scan was taken (it arrives late)
        seen_from = odom_at(odom, float(scan.stamp))
        detections = self.perception.detect(scan, seen_from)
        # what the scan saw empty tells real movers from static objects whose seen part slides
        free = free_space_probe(
            scan,
            (seen_from.x, seen_from.y, seen_from.yaw),
            range_sigma=self.perception.config.range_sigma,
        )
        tracks = self.tracker.update(detections, scan.stamp, free)
        self.twin.mirror(tracks, odom, self.prev_action)
        verdict = self.safety.check(self.twin.core, self._policy, self.clock, self.s.control_dt)
        self.last_verdict = verdict
        if verdict.risk is None:
            if self.modes.mode == Mode.HALTED:
                self.modes.to(Mode.AUTONOMOUS, self.clock, "fresh data, checks pass")
                self.safety.reset_progress(self.clock, self.twin.goal_distance)
            self._forward(np.asarray(self._policy(self.twin.obs), dtype=np.float64))
            return None
        robot.stop()
        self.command = (0.0, 0.0)
        self.modes.to(Mode.HALTED, self.clock, verdict.risk)
        learned = sum(1 for r in self.retrainings if r["episodes"] > 0)
        if learned >= self.s.max_retrainings or len(self.retrainings) >= self.s.max_risk_events:
            return "operator-needed"
        return _Retrain(verdict.risk)

    def _forward(self, action: np.ndarray) -> None:
        v, om = self.nav.action_to_twist(action)
        self.command = (float(v), float(om))
        self.robot.send_velocity(float(v), float(om))
        self.prev_action = np.clip(action, -1, 1)

    def _retrain(self, reason: str) -> str | None:
        t_halt = self.clock
        self.modes.to(Mode.RETRAINING, self.clock, reason)

        human = self.human
        if human is not None:
            human.notify({"mode": "RETRAINING", "human_enabled": True, "driver": "human"})
            self.modes.to(Mode.HUMAN, self.clock, "operator may steer the twin")
        t0 = time.perf_counter()

        def progress(status: dict) -> None:
            self.retrain_status = status
            if self.on_retrain_status is not None:
                self.on_retrain_status(status)

        result = self.retrainer.run(
            self.twin.core, human=human, on_status=progress, abort=lambda: self.estopped
        )
        self.retrain_status = None
        seconds = time.perf_counter() - t0
        if human is not None:
            human.notify({"mode": "AUTONOMOUS", "human_enabled": False, "driver": "agent"})
            self.modes.to(Mode.RETRAINING, self.clock, "operator handed back")
        self.clock += seconds
        record = {
            "time_s": round(t_halt, 2),
            "reason": reason,
            "seconds": round(seconds, 2),
            "episodes": result.episodes,
            "updates": result.updates,
            "success": result.success,
            "human_steps": result.human_steps,
            "result": result.reason,
            "episode_returns": [round(e["return"], 2) for e in result.per_episode],
            "imitation_gap_before": result.imitation_gap_before,
            "imitation_gap_after": result.imitation_gap_after,
        }
        self.retrainings.append(record)
        if result.reason.startswith("aborted"):
            self.modes.to(Mode.HALTED, self.clock, self.estopped or result.reason)
            return None  # held until released; then the checks run afresh
        if not result.success:
            self.modes.to(Mode.HALTED, self.clock, "retraining budget exhausted")
            return "operator-needed"
        self._actor.refresh()  # the retrained weights drive from now on
        self.safety.disarm_clearance()
        self.safety.reset_progress(self.clock, self.twin.goal_distance)
        self.modes.to(Mode.AUTONOMOUS, self.clock, f"retrained ({result.reason})")
        return None

    # -- the mission ---------------------------------------------------------------------------

    def run(self) -> MissionResult:
        s = self.s
        steps = 0
        outcome = "timeout"
        trajectory = []
        min_clear = float("inf")
        pose_err = 0.0
        collisions = 0
        self.safety.reset_progress(0.0, float("inf"))
        truth = getattr(self.robot, "truth", None)
        advance = getattr(self.robot, "advance", None)
        while steps < s.max_steps:
            t_cycle = time.perf_counter()
            ended = self.cycle()
            o = self.last_odom  # the odometry driven on (the twin's: localised) vs the truth
            if truth is not None and o is not None:
                x, y = truth()["pose"][:2]
                pose_err = max(pose_err, math.hypot(o.x - x, o.y - y))
            if self.on_cycle is not None:
                self.on_cycle(self, self.last_verdict)
            if ended is not None:
                outcome = ended
                break
            if advance is not None:
                with self._robot_lock:
                    advance(s.control_dt)
            elif s.realtime:
                time.sleep(max(0.0, s.control_dt - (time.perf_counter() - t_cycle)))
            steps += 1
            self.clock += s.control_dt
            if truth is not None:
                t = truth()
                trajectory.append(tuple(float(v) for v in t["pose"]))
                min_clear = min(min_clear, float(t["clearance"]))
                if t["collided"]:
                    collisions = 1
                    outcome = "collision"
                    break
            elif self.last_odom is not None:
                o = self.last_odom
                trajectory.append((o.x, o.y, o.yaw))
                min_clear = min(min_clear, self.twin.clearance)
        self.robot.stop()
        self.modes.to(Mode.DONE, self.clock, outcome)
        return MissionResult(
            outcome,
            steps,
            steps * s.control_dt,
            self.clock,
            self.retrainings,
            min_clear,
            collisions,
            sum(r["human_steps"] for r in self.retrainings),
            list(self.modes.log),
            trajectory,
            pose_err if truth is not None else float("nan"),
        )
