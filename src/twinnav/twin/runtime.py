"""The twin's control loop: robot -> perception -> twin -> policy -> safety check -> robot.

:class:`TwinRuntime` runs one mission at 10 Hz. Data the twin cannot use (non-finite, stale, an
odometry jump) and every risk the safety check sees halt the robot at once; with method ``td3dt``
or ``hitl`` the model then retrains in the twin, with ``td3`` the policy drives on the raw scans
(the paper's baseline). The loop never throws: an unexpected error stops the robot first and ends
the mission :attr:`~twinnav.types.Outcome.ERROR`. docs/ARCHITECTURE.md walks through a cycle.
"""

from __future__ import annotations

import math
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from twinnav.envs.config import DRIVE_TRAINS, NavConfig
from twinnav.robots.base import GroundTruth, KnownDriveTrain, Odometry, Robot, Scan, Stepped
from twinnav.twin.approach import Approach, ApproachSettings
from twinnav.twin.follow import Follower, FollowSettings
from twinnav.twin.freespace import free_space_probe
from twinnav.twin.humanway import HumanWay
from twinnav.twin.localization import WallLocalizer, odom_at
from twinnav.twin.mirror import VirtualTwin
from twinnav.twin.modes import ModeMachine
from twinnav.twin.navigation import PLANNERS, Navigator
from twinnav.twin.perception import Perception
from twinnav.twin.policy import NumpyActor
from twinnav.twin.recovery import RECOVERIES, Recovery, RecoverySettings
from twinnav.twin.retrain import HumanInput, Retrainer, RetrainSettings
from twinnav.twin.safety import SafetyCheck, SafetySettings, Verdict
from twinnav.twin.tracking import Tracker
from twinnav.twin.waiting import STILL, Waiter, WaitSettings
from twinnav.twin.watchdog import DataWatch, Problem, WatchSettings
from twinnav.types import Link, Mode, Outcome, RetrainEnd, Risk

METHODS = ("td3", "td3dt", "hitl")


BRAKE_S = 1.5  # [s] an e-stop for movers is judged again while the robot brakes, this long at most
MAP_SWEEPS = 2  # with a planner the robot starts once the map holds this many sweeps


@dataclass
class TwinSettings:
    method: str = "td3dt"
    control_dt: float = 0.1  # [s] 10 Hz
    max_steps: int = 500  # physical control steps before a time-out
    max_retrainings: int = 5  # retrainings that had to learn; then an operator is needed
    max_risk_events: int = 30  # halts of any kind (also those the policy already solved)
    realtime: bool = False  # pace cycles by the wall clock (a real robot); sim robots advance
    localize: bool = True  # twin methods correct odometry drift against the known walls
    planner: str = "none"  # "astar": twin methods drive to subgoals on a remembered map
    # the twin's model of the robot's wheels (NavConfig.with_drive_train): "robot" the physical
    # robot's own (a simulated robot's profile; else the Husky's), "model" as the policy was
    # trained, "husky" the Husky A200's lag, ramps and latency, "none" instant; "auto" (the
    # default, measured best): the robot's with a planner, the model's without (the paper's twin)
    drive_train: str = "auto"
    # with a planner: "spin" turns on the spot towards the path where the policy's own action
    # is a static risk and the subgoal lies behind (twinnav.twin.recovery); "none" halts at once
    recovery: str = "spin"
    turn: RecoverySettings = field(default_factory=RecoverySettings)
    # with a planner: the twin steers the last metre onto the goal where the policy orbits it
    # (twinnav.twin.approach); False: the policy alone
    approach: bool = True
    final: ApproachSettings = field(default_factory=ApproachSettings)
    # with a planner: the twin follows the planned path itself where the policy's own action is
    # a predicted collision of a static risk, or the robot makes no progress (a stall), while
    # the risk lasts (twinnav.twin.follow); False: it halts
    follow: bool = True
    following: FollowSettings = field(default_factory=FollowSettings)
    safety: SafetySettings = field(default_factory=SafetySettings)
    retrain: RetrainSettings = field(default_factory=RetrainSettings)
    watch: WatchSettings = field(default_factory=WatchSettings)  # stale, lost, jumps
    wait: WaitSettings = field(default_factory=WaitSettings)  # hold for passing movers


@dataclass
class MissionResult:
    outcome: Outcome
    steps: int  # physical control steps driven
    travel_time_s: float  # driving steps * dt (waiting steps not included)
    mission_time_s: float  # travel plus waiting plus halted (retraining) time
    retrainings: list[dict]
    min_clearance_m: float  # true clearance where known, else the twin's
    physical_collisions: int
    human_steps: int
    transitions: list
    trajectory: list[tuple[float, float, float]]  # true poses where known, else odometry
    max_pose_error_m: float = float("nan")  # [m] pose the twin drove on vs the truth, if known
    events: list[dict] = field(default_factory=list)  # what was said: time_s, kind, message
    error: str | None = None  # the traceback, when the outcome is ERROR
    waiting_time_s: float = 0.0  # [s] held in WAITING for movers to pass
    waits: int = 0  # waits begun ...
    waits_resolved: int = 0  # ... and those that ended with the way clear (no retraining)
    # control steps the twin turned the robot on the spot or followed the path (not the policy)
    recovery_steps: int = 0
    approach_steps: int = 0  # control steps the twin steered onto the goal (not the policy)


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


def print_notice(message: str) -> None:
    """The runtime's default way to say something: one line on stderr."""
    print(f"twin: {message}", file=sys.stderr, flush=True)


@dataclass(frozen=True)
class _Retrain:
    reason: str
    kind: Risk | None = None


@dataclass
class _MissionLog:
    """What :meth:`TwinRuntime.run` gathers cycle by cycle (the steps driven: the runtime's
    ``steps``)."""

    trajectory: list = field(default_factory=list)
    min_clear: float = float("inf")
    pose_err: float = 0.0
    collisions: int = 0
    error: str | None = None
    waiting_steps: int = 0  # control steps held in WAITING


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
        say: Callable[[str], None] | None = print_notice,
    ):
        self.robot = robot
        self.settings = settings or TwinSettings()
        st = self.settings
        if st.method not in METHODS:
            raise ValueError(f"method must be one of {METHODS}, got {st.method!r}")
        if st.planner not in PLANNERS:
            raise ValueError(f"planner must be one of {PLANNERS}, got {st.planner!r}")
        if st.drive_train not in DRIVE_TRAINS:
            raise ValueError(f"drive_train must be one of {DRIVE_TRAINS}, got {st.drive_train!r}")
        self.nav = nav or NavConfig()
        self.agent = agent
        self.goal = (float(goal[0]), float(goal[1]))
        self.width, self.height = float(width), float(height)
        # the mirrored robot (look-ahead, retraining, validation) drives on this drive train
        wheels = robot.drive_train() if isinstance(robot, KnownDriveTrain) else None
        drive = st.drive_train
        if drive == "auto":
            drive = "robot" if st.planner == "astar" and st.method != "td3" else "model"
        twin_nav = self.nav.with_drive_train(drive, wheels)
        self.twin = VirtualTwin(width, height, self.goal, twin_nav)
        self.navigator = (  # the remembered map and the planner (twin methods only)
            Navigator(
                width, height, self.goal, self.nav.collision_distance, st.safety.retrain_clearance
            )  # fmt: skip
            if st.planner == "astar" and st.method != "td3"
            else None
        )
        self.perception = Perception(width, height)
        self.tracker = Tracker()
        if st.recovery not in RECOVERIES:
            raise ValueError(f"recovery must be one of {RECOVERIES}, got {st.recovery!r}")
        self.recovery = (  # the spin recovery (with a planner only: it turns towards the path)
            Recovery(st.turn, st.safety)
            if self.navigator is not None and st.recovery == "spin"
            else None
        )
        self.approach = (  # the final approach (with a planner only, as the spin recovery)
            Approach(self.goal, st.final, st.safety)
            if self.navigator is not None and st.approach
            else None
        )
        self.follower = (  # the path follower (with a planner only, as the spin recovery)
            Follower(st.following, st.safety) if self.navigator is not None and st.follow else None
        )
        self._following = False  # the follower drove the last cycle
        self.way = HumanWay()  # a human's way a retraining was validated along, to drive first
        self.safety = SafetyCheck(st.safety)
        # holds (stand, back off, sidestep) are judged on the robot's own wheels
        self.waiter = Waiter(st.wait, st.safety, self.nav.with_drive_train("robot", wheels))
        self.modes = ModeMachine(Mode.AUTONOMOUS)
        self.human = human if st.method == "hitl" else None
        self.retrainer = self._retrainer(agent, buffers, seed) if st.method != "td3" else None
        self.on_cycle = on_cycle
        self.say = say  # one line for the terminal (None: silent); events are kept anyway
        self.events: list[dict] = []
        self.steps = 0  # physical control steps driven so far (``max_steps`` ends the mission)
        speed = max(self.nav.v_max, -self.nav.v_min)
        self.watch = DataWatch(width, height, st.watch, self.safety.stale, speed, self._event)
        # the TD3 baseline drives on raw odometry; the twin localises against its known walls
        self.localizer = WallLocalizer(width, height) if self._localizes else None
        self._actor = NumpyActor(agent)
        self.prev_action = self.nav.twist_to_action(0.0, 0.0).astype(np.float64)
        self.clock = 0.0  # [s] mission time: travel plus halted
        self.retrainings: list[dict] = []
        self.last_verdict: Verdict | None = None
        self.last_scan: Scan | None = None
        self.last_odom: Odometry | None = None
        self.command = (0.0, 0.0)
        self._braked = 0  # cycles e-stopped for movers no hold could avoid (then judged again)
        self._passing = False  # driving on past a mover under the clearance threshold (said once)
        self._unsaid: str | None = None  # the present wait's notice, until its second cycle
        self.estopped: str | None = None  # reason, while an emergency stop holds the robot
        self._robot_lock = threading.RLock()  # the robot is driven by one thread at a time
        self.retrain_status: dict | None = None  # latest retraining progress (for displays)
        self.on_retrain_status: Callable[[dict], None] | None = None

    @property
    def occupancy(self):
        """The remembered map (an ``OccupancyMap``) with a planner, else None (mission logs
        record it on ``/twin/map``)."""
        return self.navigator.map if self.navigator is not None else None

    @property
    def clearance(self) -> float:
        """[m] the robot's clearance as the twin sees it: the mirrored world's, or for td3 (no
        twin) the nearest finite return of the last scan (inf without one)."""
        if self.settings.method != "td3":
            return float(self.twin.clearance)
        scan = self.last_scan
        r = np.asarray(scan.ranges, dtype=np.float64) if scan is not None else np.empty(0)
        r = r[np.isfinite(r)]
        return float(r.min()) if r.size else math.inf

    @property
    def link(self) -> Link:
        """The robot's data as the last cycle saw it: ok, waiting, stale or lost."""
        return self.watch.link

    @property
    def link_reason(self) -> str:
        return self.watch.link_reason

    @property
    def _localizes(self) -> bool:
        return self.settings.method != "td3" and self.settings.localize

    def _retrainer(self, agent, buffers, seed: int) -> Retrainer:
        if buffers is None:
            raise ValueError("twin retraining needs the replay and priority buffers")
        sampler, replay, priority = buffers
        st = self.settings
        return Retrainer(agent, sampler, replay, priority, st.retrain, seed,
                         st.safety.margin, st.safety.escape_band,
                         (st.safety.stall_s, st.safety.stall_m))  # fmt: skip

    def _event(self, kind, message: str) -> None:
        self.events.append({"time_s": round(self.clock, 2), "kind": str(kind), "message": message})
        if self.say is not None:
            self.say(message)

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

    def cycle(self) -> Outcome | None:
        """One control cycle; returns a mission outcome when the mission ends."""
        with self._robot_lock:
            ended = self._cycle()
        if isinstance(ended, _Retrain):  # retraining never touches the robot: no lock held
            return self._retrain(ended.reason, ended.kind)
        return ended

    def _halt(self, reason: str, in_wait: bool = False) -> None:
        """Zero velocity at once, then HALTED with the reason (``in_wait``: an e-stop within
        a wait, which goes on: it is judged again next cycle)."""
        self.robot.stop()
        self.command = (0.0, 0.0)
        self.watch.commanded(0.0)
        if not in_wait:
            self.waiter.end(self.clock, resolved=False)
            self._unsaid = None
        self.way.drop()
        if self.approach is not None:
            self.approach.reset()
        self.modes.to(Mode.HALTED, self.clock, reason)

    def _hold(self, reason: str, twist: tuple[float, float]) -> None:
        """WAITING: zero velocity (or a back-off or sidestep the look-ahead passed) while a
        mover passes; the policy's look-ahead is re-checked every cycle."""
        v, om = twist
        if v == 0.0 and om == 0.0:
            self.robot.stop()
        else:
            self.robot.send_velocity(v, om)
        self.command = (v, om)
        self.watch.commanded(v)
        self.prev_action = self.nav.twist_to_action(v, om).astype(np.float64)
        self.safety.restart_stall()  # holding still for a mover is not a stall
        if self.modes.mode != Mode.WAITING:
            self.modes.to(Mode.WAITING, self.clock, reason)
            # said from its second cycle on: a robot that slows for a walker ahead waits one
            # cycle at a time, and each would be two lines of noise
            self._unsaid = f"{reason} (at most {self.settings.wait.timeout_s:g} s)"
        elif self._unsaid is not None:
            self._event(Mode.WAITING, self._unsaid)
            self._unsaid = None

    def _cycle(self):
        if self.estopped is not None:
            if self.modes.mode != Mode.HALTED or self.modes.reason != self.estopped:
                self._halt(self.estopped)
            else:
                self.robot.stop()
                self.command = (0.0, 0.0)
            return None
        now = self.robot.now()
        scan, odom = self.robot.latest_scan(), self.robot.latest_odometry()
        problem = self.watch.check(now, scan, odom)
        if problem is not None:
            self._halt(problem.reason)
            return Outcome.ROBOT_LOST if self.watch.lost(now) else None
        relocalized = self.watch.take_localizer()
        if relocalized is not None:  # after an odometry jump: the new odom frame, a new twin
            self.localizer = relocalized if self._localizes else None
            self.tracker.reset()
        if self.localizer is not None:
            odom = self.localizer.correct(scan, odom)
        self.last_scan, self.last_odom = scan, odom
        if math.hypot(odom.x - self.goal[0], odom.y - self.goal[1]) < self.nav.goal_radius:
            self.robot.stop()
            return Outcome.SUCCESS
        if self.settings.method == "td3":
            return self._baseline(scan, odom)
        return self._twin_cycle(scan, odom)

    def _baseline(self, scan: Scan, odom: Odometry):
        """The TD3 baseline: the policy on the raw scan, no look-ahead."""
        if self.modes.mode == Mode.HALTED:
            self.modes.to(Mode.AUTONOMOUS, self.clock, "fresh data")
        obs = observation_from_scan(scan, odom, self.goal, self.prev_action, self.nav)
        return self._forward(np.asarray(self._policy(obs), dtype=np.float64))

    def _twin_cycle(self, scan: Scan, odom: Odometry):
        # obstacles placed from where the robot was when the scan was taken (it arrives late)
        seen_from = odom_at(odom, float(scan.stamp))
        detections = self.perception.detect(scan, seen_from)
        # what the scan saw empty tells real movers from static objects whose seen part slides
        free = free_space_probe(scan, (seen_from.x, seen_from.y, seen_from.yaw),
                                range_sigma=self.perception.config.range_sigma)  # fmt: skip
        tracks = self.tracker.update(detections, scan.stamp, free)
        nav = self._navigate(scan, seen_from, odom, tracks)
        if nav is not None and self.navigator.map.sweeps < MAP_SWEEPS:
            # a cell needs two sweeps' hits (spurious returns): before that the map is empty
            # and the planner would send the policy straight at the goal through any wall
            self._halt("building the map (its first sweeps)")
            return None
        if nav is not None:  # the static world is the remembered map's; the tracks add movers
            self.twin.mirror(self.navigator.unmapped(tracks), odom, self.prev_action,
                             goal=nav.subgoal, map_boxes=nav.boxes)  # fmt: skip
        else:
            self.twin.mirror(tracks, odom, self.prev_action)
        dt = self.settings.control_dt
        if self.way.pending:
            action = self._along_way(dt)
            if action is not None:
                return self._forward(action)
        verdict = self.safety.check(self.twin.core, self._policy, self.clock, dt,
                                    progress=self._progress())  # fmt: skip
        self.last_verdict = verdict
        if verdict.risk is None and self.modes.mode == Mode.WAITING:
            if not self.waiter.clear(self.twin, self._policy, dt):
                # safe for the look-ahead, not yet over the hold horizon: the wait goes on
                # where a hold still keeps the floor, else the policy drives (the check passed)
                near = Verdict("a mover is still in the way", verdict.path,
                               verdict.predicted_min_clearance, False,
                               Risk.PREDICTED_COLLISION)  # fmt: skip
                wait = self.waiter.judge(self.twin, near, self._policy, self.clock, dt)
                if wait.wait:
                    return self._hold(wait.reason, wait.twist)
        if verdict.risk is None and self.modes.mode == Mode.AUTONOMOUS:
            early = self.waiter.ahead(self.twin, self._policy, self.clock, dt)
            if early is not None:  # a mover ahead beyond the look-ahead: stop while it helps
                return self._hold(early.reason, early.twist)
        if verdict.risk is None:
            self._passing = False
            return self._resume()
        wait = self.waiter.judge(self.twin, verdict, self._policy, self.clock, dt)
        if wait.wait:
            return self._hold(wait.reason, wait.twist)
        if (
            wait.unsafe_hold
            and self.waiter.drives_past(self.twin, verdict)
            and self.modes.mode in (Mode.AUTONOMOUS, Mode.WAITING)
        ):
            return self._drive_past(verdict)
        if wait.unsafe_hold and self._brake(dt):
            # only movers at risk, and no hold keeps the floor from the present speed: the
            # e-stop now, and the judgement again every cycle while the robot brakes and once
            # from standstill (with a fresh estimate of the movers' paths) before any retraining
            self._halt(f"{verdict.risk}: stopping for a mover", in_wait=True)
            return None
        turn = self._turn(verdict, nav)
        if isinstance(turn, str):  # STOP_FIRST: the e-stop now, the turn from standstill next
            self._halt(f"{verdict.risk}: stopping to turn on the spot")
            return None
        if turn is not None:
            return self._forward(turn)
        follow = self._follow(verdict, nav)
        if follow is not None:
            return self._forward(follow)
        reason = verdict.risk
        if self.waiter.waiting:
            reason = f"{wait.reason} ({verdict.risk})"
            self._event(Mode.HALTED, f"{reason}: halted, retraining")
        self._halt(reason)
        st = self.settings
        learned = sum(1 for r in self.retrainings if r["episodes"] > 0)
        if learned >= st.max_retrainings or len(self.retrainings) >= st.max_risk_events:
            return Outcome.OPERATOR_NEEDED
        return _Retrain(reason, verdict.kind)

    def _along_way(self, dt: float) -> np.ndarray | None:
        """The next action of the human's way, where the look-ahead along the rest of it (then
        the policy) passes; else None, the way is dropped and the policy drives (said)."""
        policy = self.way.policy(self._policy)
        verdict = self.safety.check(self.twin.core, policy, self.clock, dt,
                                    progress=self._progress())  # fmt: skip
        if verdict.risk is not None:
            self._event(Mode.AUTONOMOUS, f"the operator's way no longer passes the check "
                                         f"({verdict.risk}): the policy drives")  # fmt: skip
            self.way.drop()
            return None
        self.last_verdict = verdict
        return self.way.pop()

    def _drive_past(self, verdict: Verdict) -> Outcome | None:
        """Under the clearance threshold near a mover, where no hold keeps the floor and the
        policy's look-ahead does: its action (a wait ends here, unresolved); said once."""
        if not self._passing:
            self._event(Mode.AUTONOMOUS, f"{verdict.risk}, from a mover that stopping would "
                                         "not let by: driving on past it")  # fmt: skip
        self._passing = True
        if self.modes.mode == Mode.WAITING:
            self.waiter.end(self.clock, resolved=False)
            self._unsaid = None
            self.modes.to(Mode.AUTONOMOUS, self.clock, "driving on past a mover")
        return self._resume()

    def _brake(self, dt: float) -> bool:
        """May the e-stop for movers go on a cycle more, to be judged again (a robot still
        rolling, for at most ``BRAKE_S``; then once from standstill)?"""
        rolling = self.last_odom is not None and abs(self.last_odom.v) > STILL
        if (self._braked >= 1 and not rolling) or self._braked * dt >= BRAKE_S:
            return False
        self._braked += 1
        return True

    def _resume(self) -> Outcome | None:
        """The check passed: AUTONOMOUS (from a wait or a halt) and the policy's action."""
        self._braked = 0
        self._following = False
        if self.recovery is not None:
            self.recovery.stop()
        if self.modes.mode == Mode.WAITING:
            waited = self.waiter.end(self.clock, resolved=True)
            self.modes.to(Mode.AUTONOMOUS, self.clock, f"the way is clear after {waited:.1f} s")
            if self._unsaid is None:  # a wait of one cycle was never said
                self._event(Mode.AUTONOMOUS, f"the way is clear after waiting {waited:.1f} s: "
                                             "resuming, no retraining")  # fmt: skip
            self._unsaid = None
            self.safety.reset_progress(self.clock, self._progress())
        elif self.modes.mode == Mode.HALTED:
            self.modes.to(Mode.AUTONOMOUS, self.clock, "fresh data, checks pass")
            self.safety.reset_progress(self.clock, self._progress())
        action = self._final_approach()
        if action is None:
            action = np.asarray(self._policy(self.twin.obs), dtype=np.float64)
        return self._forward(action)

    def _final_approach(self) -> np.ndarray | None:
        """The final approach's action, where it steers now and its look-ahead is safe (None:
        the policy's own, already checked, drives); said when it begins."""
        if self.approach is None or self.last_odom is None:
            return None
        if not self.approach.update(self.clock, self.last_odom.x, self.last_odom.y):
            return None
        action = self.approach.action(self.twin.core)
        if action is not None and not self.approach.said:
            self.approach.said = True
            self._event(Mode.AUTONOMOUS, "the policy circles the goal: the twin steers onto it")
        return action

    def _follow(self, verdict: Verdict, nav) -> np.ndarray | None:
        """The path follower's action for this risk (None: halt as usual); said when it begins."""
        if self.follower is None or self.waiter.waiting or nav is None:
            return None
        action = self.follower.action(self.twin.core, verdict.kind, nav.path)
        if action is None:
            self._following = False
            return None
        if self.modes.mode == Mode.HALTED:
            self.modes.to(Mode.AUTONOMOUS, self.clock, "following the planned path")
        if not self._following:
            self._event(Mode.AUTONOMOUS, f"{verdict.risk}: the twin follows the planned path")
        self._following = True
        return action

    def _turn(self, verdict: Verdict, nav) -> np.ndarray | str | None:
        """The spin recovery's action for this risk (None: halt as usual); said when it begins."""
        if self.recovery is None or self.waiter.waiting:
            return None
        was = self.recovery.turning
        has_path = nav is not None and nav.path is not None
        action = self.recovery.turn(self.twin.core, verdict.kind, has_path)
        if isinstance(action, np.ndarray) and not was:
            if self.modes.mode == Mode.HALTED:
                self.modes.to(Mode.AUTONOMOUS, self.clock, "turning on the spot")
            self._event(Mode.AUTONOMOUS, f"{verdict.risk}: turning on the spot towards the "
                                         "planned path first")  # fmt: skip
        return action

    def _navigate(self, scan: Scan, seen_from: Odometry, odom: Odometry, tracks):
        """With a planner: fold the scan into the map, plan, pick the subgoal (else None). A
        path grown longer than the best progress so far by more than the rule's ``progress_m``
        (the map showed a dead end) restarts the no-progress clock from the new path's length;
        the stall rule's clock runs on (a replan does not move the robot)."""
        if self.navigator is None:
            return None
        self.navigator.observe(scan, (seen_from.x, seen_from.y, seen_from.yaw), tracks)
        nav = self.navigator.step((odom.x, odom.y), float(scan.stamp))
        grown = nav.progress - self.safety.best_distance
        if nav.replanned and grown > self.safety.settings.progress_m:
            self.safety.reset_progress(self.clock, nav.progress, stall=False)
        return nav

    def _progress(self) -> float:
        """[m] the no-progress rule's measure: the path's length to the goal with a planner,
        else the straight-line goal distance."""
        nav = self.navigator.last if self.navigator is not None else None
        return self.twin.goal_distance if nav is None else nav.progress

    def _forward(self, action: np.ndarray) -> Outcome | None:
        """Send the action's twist; a non-finite one halts the robot for an operator (a policy
        that outputs NaN cannot be retrained from, and would poison the shared buffers)."""
        v, om = self.nav.action_to_twist(action)
        if not (np.isfinite(action).all() and math.isfinite(v) and math.isfinite(om)):
            problem = Problem(Risk.NON_FINITE, f"non-finite action from the policy {action}")
            self._halt(problem.reason)
            self._event(problem.kind, f"{problem.reason}: robot halted, operator needed")
            return Outcome.OPERATOR_NEEDED
        self.command = (float(v), float(om))
        self.robot.send_velocity(float(v), float(om))
        self.watch.commanded(float(v))
        self.prev_action = np.clip(action, -1, 1)
        return None

    # -- retraining ------------------------------------------------------------------------------

    def _retrain(self, reason: str, kind: Risk | None = None) -> Outcome | None:
        t_halt = self.clock
        self.modes.to(Mode.RETRAINING, self.clock, reason)
        if self.twin.core.config.has_drive_train:
            # the e-stop left the robot standing where it halted: retraining starts from there,
            # not from the speed it had (on ramped wheels every move from 1 m/s a few cm from a
            # wall comes closer: no episode could get past its first step)
            self.twin.core.set_wheels(0, 0.0, 0.0)
        human = self.human
        if human is not None:
            human.notify({"mode": "RETRAINING", "human_enabled": True, "driver": "human",
                          "path": self._path()})  # fmt: skip
            self.modes.to(Mode.HUMAN, self.clock, "operator may steer the twin")
        t0 = time.perf_counter()

        def progress(status: dict) -> None:
            self.retrain_status = status
            if self.on_retrain_status is not None:
                self.on_retrain_status(status)

        try:
            # a halt for no progress: the policy must not merely get there in the end
            # ... and must get there within the steps the mission has left
            left = self.settings.max_steps - self.steps
            result = self.retrainer.run(
                self.twin.core, human=human, on_status=progress, abort=lambda: self.estopped,
                strict=kind == Risk.NO_PROGRESS, steps_left=left,
            )  # fmt: skip
        finally:
            self.retrain_status = None
        seconds = time.perf_counter() - t0
        if human is not None:
            human.notify({"mode": "AUTONOMOUS", "human_enabled": False, "driver": "agent"})
            self.modes.to(Mode.RETRAINING, self.clock, "operator handed back")
        self.clock += seconds
        self.retrainings.append(_record(t_halt, reason, seconds, result))
        if result.end == RetrainEnd.ABORTED:
            self.modes.to(Mode.HALTED, self.clock, self.estopped or result.reason)
            return None  # held until released; then the checks run afresh
        if not result.success:
            self.modes.to(Mode.HALTED, self.clock, "retraining budget exhausted")
            return Outcome.OPERATOR_NEEDED
        self._actor.refresh()  # the retrained weights drive from now on
        self.safety.disarm_clearance()
        self.safety.reset_progress(self.clock, self._progress())
        self.modes.to(Mode.AUTONOMOUS, self.clock, f"retrained ({result.reason})")
        steps = self.way.load(result.prefix)
        if steps:
            self._event(Mode.AUTONOMOUS, f"retrained along the operator's way: the robot "
                                         f"drives its {steps} steps, then the policy")  # fmt: skip
        return None

    def _path(self) -> list[tuple[float, float]] | None:
        """The planner's path to the goal [m] for the operator (None without one)."""
        nav = self.navigator.last if self.navigator is not None else None
        return None if nav is None or nav.path is None else [tuple(p) for p in nav.path]

    # -- the mission ---------------------------------------------------------------------------

    def run(self) -> MissionResult:
        """Cycle until the mission ends; the robot gets zero velocity however it ends."""
        log = _MissionLog()
        self.steps = 0
        outcome = Outcome.TIMEOUT
        self.safety.reset_progress(0.0, float("inf"))
        truth = self.robot if isinstance(self.robot, GroundTruth) else None
        self._stepped = isinstance(self.robot, Stepped)  # a simulation on its own clock
        try:
            while self.steps < self.settings.max_steps:
                try:
                    ended = self._iteration(log, truth)
                except Exception as exc:  # noqa: BLE001 -- the loop must not throw at the robot
                    ended = self._fail(exc, log)
                if ended is not None:
                    outcome = ended
                    break
        finally:
            self._stop_robot()  # also on Ctrl-C or SystemExit, before anything else
        self.modes.to(Mode.DONE, self.clock, outcome)
        st = self.settings
        return MissionResult(
            outcome, self.steps, (self.steps - log.waiting_steps) * st.control_dt, self.clock,
            self.retrainings,
            log.min_clear, log.collisions, sum(r["human_steps"] for r in self.retrainings),
            list(self.modes.log), log.trajectory,
            log.pose_err if truth is not None else float("nan"), list(self.events), log.error,
            log.waiting_steps * st.control_dt, self.waiter.waits, self.waiter.resolved,
            (self.recovery.steps if self.recovery is not None else 0)
            + (self.follower.steps if self.follower is not None else 0),
            self.approach.steps if self.approach is not None else 0,
        )  # fmt: skip

    def _iteration(self, log: _MissionLog, truth: GroundTruth | None) -> Outcome | None:
        """One cycle, its bookkeeping and the robot's time step; an outcome ends the mission."""
        st = self.settings
        t_cycle = time.perf_counter()
        ended = self.cycle()
        o = self.last_odom  # the odometry driven on (the twin's: localised) vs the truth
        if truth is not None and o is not None:
            x, y = truth.truth()["pose"][:2]
            log.pose_err = max(log.pose_err, math.hypot(o.x - x, o.y - y))
        if self.on_cycle is not None:
            self.on_cycle(self, self.last_verdict)
        if ended is not None:
            return ended
        if self._stepped:
            with self._robot_lock:
                self.robot.advance(st.control_dt)
        elif st.realtime:
            time.sleep(max(0.0, st.control_dt - (time.perf_counter() - t_cycle)))
        self.steps += 1
        log.waiting_steps += self.modes.mode == Mode.WAITING
        self.clock += st.control_dt
        if truth is not None:
            t = truth.truth()
            log.trajectory.append(tuple(float(v) for v in t["pose"]))
            log.min_clear = min(log.min_clear, float(t["clearance"]))
            if t["collided"]:
                log.collisions = 1
                return Outcome.COLLISION
        elif self.last_odom is not None:
            o = self.last_odom
            log.trajectory.append((o.x, o.y, o.yaw))
            log.min_clear = min(log.min_clear, self.twin.clearance)
        return None

    def _stop_robot(self) -> bool:
        """Zero velocity, whatever state the robot link is in; False if even that failed."""
        self.command = (0.0, 0.0)
        try:
            self.robot.stop()
        except Exception:  # noqa: BLE001 -- a dead link must not hide the error that led here
            return False
        return True

    def _fail(self, exc: Exception, log: _MissionLog) -> Outcome:
        """An unexpected error in a cycle: zero velocity first, then say what happened."""
        stopped = self._stop_robot()
        log.error = "".join(traceback.format_exception(exc))
        note = "robot stopped" if stopped else "the stop command failed too"
        self._event(Risk.ERROR, f"internal error in a control cycle ({note}): "
                                f"{type(exc).__name__}: {exc}")  # fmt: skip
        return Outcome.ERROR


def _record(t_halt: float, reason: str, seconds: float, result) -> dict:
    """One retraining as the mission report lists it."""
    return {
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
        "course_changes": result.course_changes,  # what retraining changed when stalled
        "wall_capped": result.wall_capped,  # the wall-clock safety cap ended it, not the budget
        # validated along the operator's way: its steps, driven before the policy (0: none)
        "human_way_steps": result.human_way_steps,
    }
