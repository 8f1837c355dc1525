"""WAITING: hold still while a tracked mover passes, instead of retraining against it.

A person crossing in front trips the look-ahead, but there is nothing to learn there: the right
answer is to let them pass (as Nav2's collision monitor stops and resumes when its zone clears).
:class:`Waiter` decides, for a risk the safety check found, whether the robot may wait:

* the risk is a predicted collision or a clearance under the threshold (never no-progress or
  stale data), and it comes only from tracked moving obstacles: the same look-ahead in the twin
  with the movers removed is safe, and so is the clearance there (a static risk never waits);
* holding still is safe: a zero-velocity rollout with the movers advancing at their tracked
  velocities keeps the look-ahead's clearance floor over ``hold_horizon_s`` (3 s, twice the
  look-ahead's: the movers' predicted paths must clear the robot's within a few seconds; a
  walker coming straight at the robot does not) -- or, where it does not, yielding does: first
  a **sidestep** out of the mover's way (a walker coming at the robot): steering to a heading
  square to the mover's line, on the side the robot is already on first, then the other side,
  then straight away from it, at ``sidestep_speeds`` (forwards or backwards, whichever needs
  the smaller turn); then backing off straight at ``yield_speeds`` (a walker passing close to
  where the robot stopped, with no room to the sides). Each is a closed-loop rollout under the
  same look-ahead, and the first that keeps the floor is held for this cycle (the choice is
  made afresh every cycle). The holds are plain commands, not the policy, so they are judged
  on the robot's own wheels: a twin on instant wheels (no drive train, the paper's twin
  without a planner) cannot predict how a ramped robot brakes, turns and rolls into a yield,
  so given the robot's drive train (``wheels``; the runtime always gives it) the holds run in
  a copy of its world on those wheels; without it, it offers no sidestep and backs off only
  from standstill or on from a back-off (a robot rolling forwards gets the e-stop alone, then
  the judgement again from standstill);
* the wait has lasted less than ``timeout_s``, and the mover that causes it still moves (a
  tracked speed of at least ``stopped_speed``: one that stands in the way will not clear it).

While the look-ahead lets the robot drive on, :meth:`Waiter.ahead` may begin a wait early: the
policy's rollout over ``hold_horizon_s`` meets a mover only, and standing still lets every mover
pass for ``timeout_s`` (else, for a mover that is not coming straight at the robot, the holds
above are judged): a robot at 1 m/s that first sees a walker 1.5 s ahead is often past the
point where standing lets it by.

Where the clearance rule alone fires, from movers only, and no hold keeps the floor,
:meth:`Waiter.drives_past` lets the policy's action (its look-ahead passed) drive on: the robot
is passing a walker under the paper's 1 m, and a halt would leave it standing in the walker's
way. Only in a twin that models the robot's drive train (on instant wheels the paper's rule
halts).

The runtime re-checks the policy's look-ahead every cycle while WAITING and resumes AUTONOMOUS
the first time it is safe over the hold horizon too (:meth:`Waiter.clear`), or safe for the
look-ahead where no hold keeps the floor any more; when :meth:`Waiter.judge` says no more, it
halts and retrains. The waiting time counts apart from the travel time in the mission report.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.sim.kernels import wrap_angle
from twinnav.sim.layout import Layout
from twinnav.twin.safety import SafetySettings, Verdict, lookahead
from twinnav.types import Risk

WAITABLE = (Risk.PREDICTED_COLLISION, Risk.CLEARANCE)
STILL = 0.05  # [m/s] odometry speed under which the robot counts as standing


@dataclass
class WaitSettings:
    enabled: bool = True
    timeout_s: float = 6.0  # [s] a wait longer than this halts and retrains
    stopped_speed: float = 0.1  # [m/s] a causing mover slower than this stands in the way
    reach_m: float = 0.3  # [m] beyond the clearance threshold: a mover this near the way causes
    hold_horizon_s: float = 3.0  # [s] a hold must keep the floor this long (>= the look-ahead)
    yield_speeds: tuple[float, ...] = (0.0, -0.2, -0.4)  # [m/s] holds tried in turn (0: stand)
    sidestep_speeds: tuple[float, ...] = (0.5, 1.0)  # [m/s] out of a mover's way ((): never)
    # wait early: the policy's rollout over hold_horizon_s (movers taking none of the margin)
    # runs into a mover while the same rollout without movers is safe -- before the
    # look-ahead's 1.5 s, while standing still can still let the mover pass
    early: bool = True


@dataclass(frozen=True)
class WaitDecision:
    wait: bool
    reason: str  # why it waits, or why it may not (in words, for the mode change and the log)
    twist: tuple[float, float] = (0.0, 0.0)  # (v [m/s], omega [rad/s]) held while waiting
    # only movers cause it, and no hold keeps the floor from the present speed as a twin that
    # models the drive train predicts it (then an e-stop and a second look may still wait)
    unsafe_hold: bool = False


class Waiter:
    """Judges risks for WAITING and keeps the mission's waiting time (``total_s``, ``waits``)."""

    def __init__(
        self,
        settings: WaitSettings | None = None,
        safety: SafetySettings | None = None,
        wheels: NavConfig | None = None,
    ):
        self.settings = settings or WaitSettings()
        self.safety = safety or SafetySettings()
        # the robot's own drive train, for the holds of a twin on instant wheels (None: the
        # twin's wheels, and on instant wheels no sidestep and no back-off from speed)
        self.wheels = wheels if wheels is not None and wheels.has_drive_train else None
        self._held: NavCore | None = None
        self.since: float | None = None  # mission time the present wait began, None if none
        self.total_s = 0.0  # [s] time spent waiting this mission
        self.waits = 0  # waits begun
        self.resolved = 0  # waits that ended with the policy's look-ahead safe again
        self._scratch: NavCore | None = None
        self._length = 0.0  # [s] of the present wait, at the last judgement
        self._quiet_until = -math.inf  # [s] no early wait before this (one timed out)

    @property
    def waiting(self) -> bool:
        return self.since is not None

    def tick(self, dt: float) -> None:
        """One control cycle spent waiting."""
        if self.since is not None:
            self.total_s += dt

    def _begin(self, now: float) -> None:
        """A wait begins at mission time ``now`` [s]."""
        self.since, self._length = now, 0.0
        self.waits += 1

    def end(self, now: float, resolved: bool) -> float:
        """The wait is over (resolved: the look-ahead is safe again); its length [s]."""
        if self.since is None:
            return 0.0
        length, self.since = now - self.since, None
        self.resolved += int(resolved)
        return length

    def clear(self, twin, policy, dt: float) -> bool:
        """Is the way clear over ``hold_horizon_s`` too (the policy's own rollout keeps the
        floor that long)? While it is not, and a hold still keeps the floor, the wait goes on:
        a robot that stepped aside for a walker coming at it must not drive back into its way
        the moment the walker is 1.5 s off. "Clear" is strict: no mover may take any of the
        margin (the look-ahead lets a mover's own approach take half of it)."""
        if not twin.core.config.has_drive_train and self.wheels is None:
            return True  # a twin on instant wheels alone never sidesteps: nothing to undo
        return self._far_look(twin.core, policy, dt).risk is None

    def ahead(self, twin, policy, now: float, dt: float) -> WaitDecision | None:
        """The early wait (``early``), for a robot the look-ahead lets drive on: where the
        policy's rollout over ``hold_horizon_s`` runs into a mover only (the same rollout
        without movers is safe) and standing still lets every mover pass for ``timeout_s``
        (a walker crossing ahead; not one coming along the robot's way, which standing only
        lets come on), the wait begins now; else None, and the robot drives on. Not for
        ``timeout_s`` after a wait timed out (a walker pacing beside the way must not hold
        the robot for good)."""
        s = self.settings
        if not (s.enabled and s.early and twin.moving) or now < self._quiet_until:
            return None
        if not twin.core.config.has_drive_train and self.wheels is None:
            return None
        verdict = self._far_look(twin.core, policy, dt)
        if verdict.risk is None:
            return None
        if self._far_look(self._static_world(twin), policy, dt).risk is not None:
            return None  # a static risk ahead: the look-ahead meets it in its time
        causes = self._causes(twin, verdict)
        if causes and all(m.speed < s.stopped_speed for m in causes):
            return None
        core = self._hold_world(twin)
        steps = max(1, int(round(s.timeout_s / dt)))
        if self._keeps_floor(core, _constant(core, 0.0), steps, estop=True):  # standing
            self._begin(now)
            return WaitDecision(True, f"waiting for a mover to pass ({verdict.risk})", (0.0, 0.0))
        if any(_coming_at(m, core.poses[0]) for m in causes):
            return None  # waiting only lets it come on: the robot drives on, the policy evades
        wait = self.judge(twin, verdict, policy, now, dt)  # a crossing mover: yield as usual
        return wait if wait.wait else None

    def drives_past(self, twin, verdict: Verdict) -> bool:
        """For a risk from movers only where no hold keeps the floor (``judge``'s
        ``unsafe_hold``): may the policy drive on? For a clearance under the threshold, yes --
        the policy's look-ahead passed (a clearance risk is only judged after it), so the robot
        is passing a walker closer than the paper's 1 m, and stopping there would leave it in
        the walker's way (every retraining episode from that halt ends at its first steps). Only
        in a twin that models the robot's own drive train: on instant wheels (the paper's twin)
        the look-ahead cannot tell how the ramped robot gets past, and the paper's rule halts."""
        return (
            self.settings.enabled
            and verdict.kind == Risk.CLEARANCE
            and twin.core.config.has_drive_train
        )

    def _far_look(self, core: NavCore, policy, dt: float) -> Verdict:
        """The policy's rollout over the hold horizon, no mover taking any of the margin."""
        sf = self.safety
        steps = max(1, int(round(max(sf.horizon_s, self.settings.hold_horizon_s) / dt)))
        return lookahead(core, policy, steps, sf.margin, sf.escape_band, movers_give_way=False)

    def judge(self, twin, verdict: Verdict, policy, now: float, dt: float) -> WaitDecision:
        """May the robot hold still for this risk (``verdict`` of the policy's look-ahead)?"""
        s = self.settings
        if not s.enabled or verdict.kind not in WAITABLE or not twin.moving:
            return WaitDecision(False, "not a risk from movers")
        if self.since is not None:
            self._length = now - self.since
            if self._length >= s.timeout_s:
                self._quiet_until = now + s.timeout_s
                return WaitDecision(False, f"waited {self._length:.1f} s: the way is not clear")
        steps = max(1, int(round(self.safety.horizon_s / dt)))
        if not self._safe_without_movers(twin, policy, steps):
            return WaitDecision(False, "the risk is not only from movers")
        causes = self._causes(twin, verdict)
        if causes and all(m.speed < s.stopped_speed for m in causes):
            return WaitDecision(False, "a mover stopped in the way")
        hold = max(self.safety.horizon_s, s.hold_horizon_s)
        core = self._hold_world(twin)
        found = self._safe_hold(core, max(steps, int(round(hold / dt))), causes)
        if found is None:
            # seen from the robot's present speed on wheels that ramp; instant wheels offer a
            # robot rolling forwards no back-off: either may still wait from standstill
            rolling = float(core.wheels[0, 0]) > STILL
            return WaitDecision(False, "holding still is not safe either",
                                unsafe_hold=core.config.has_drive_train or rolling)  # fmt: skip
        how, twist = found
        if self.since is None:
            self._begin(now)
        return WaitDecision(True, f"{how} for a mover to pass ({verdict.risk})", twist)

    # -- the checks ------------------------------------------------------------------------------

    def _safe_without_movers(self, twin, policy, steps: int) -> bool:
        """The policy's look-ahead and the clearance rule in the twin with its movers removed."""
        core = self._static_world(twin)
        clear = float(core.clearance[0])
        if clear < self.safety.retrain_clearance:
            return False
        sf = self.safety
        return lookahead(core, policy, steps, sf.margin, sf.escape_band).risk is None

    def _safe_hold(self, core: NavCore, steps: int, causes: list):
        """The first hold whose rollout keeps the floor: (what it is, in words; its twist now),
        or None if none does."""
        for how, policy, estop in self._holds(core, causes):
            if self._keeps_floor(core, policy, steps, estop):
                if estop:  # exactly zero: the runtime e-stops on it (the action's round trip
                    return how, (0.0, 0.0)  # gives -7e-9 m/s: a ramped stop that rolls on)
                v, om = core.config.action_to_twist(np.asarray(policy(core.obs[0])))
                return how, (float(v), float(om))
        return None

    def _keeps_floor(self, core: NavCore, policy, steps: int, estop: bool) -> bool:
        """Does the hold ``policy`` keep the look-ahead's floor over ``steps``? ``estop``:
        standing is the e-stop (TwinRuntime._hold), so the wheels and the command in flight
        are zero at once. ``core`` is restored exactly."""
        sf = self.safety
        saved = core.wheels[0].copy(), core.prev_action[0].copy()
        if estop:
            core.set_wheels(0, 0.0, 0.0)
            core.prev_action[0] = policy(core.obs[0])
        try:
            return lookahead(core, policy, steps, sf.margin, sf.escape_band).risk is None
        finally:
            core.wheels[0], core.prev_action[0] = saved

    def _holds(self, core: NavCore, causes: list):
        """The holds in the order they are tried, each (in words, policy, held as the e-stop):
        standing; then sidesteps square to each causing mover's line (nearest mover first) and
        straight away from it, so a walker coming at the robot is let past rather than merely
        put off; then backing off slowly (a walker passing close to where the robot stopped,
        where no sidestep is free)."""
        cfg = core.config
        backs = [max(float(v), cfg.v_min) for v in self.settings.yield_speeds]
        for v in (v for v in backs if v == 0.0):
            yield "waiting", _constant(core, v), True
        if not cfg.has_drive_train and float(core.wheels[0, 0]) > STILL:
            # instant wheels in the twin: a robot rolling forwards gets the e-stop alone (one
            # already backing off goes on: the twin's only error is how soon it is at speed)
            return
        if cfg.has_drive_train:  # a twin on instant wheels cannot tell how a ramped robot
            yield from self._sidesteps(core, causes)  # turns and rolls into a sidestep
        for v in (v for v in backs if v != 0.0):
            yield f"yielding (backing off at {-v:g} m/s)", _constant(core, v), False

    def _sidesteps(self, core: NavCore, causes: list):
        """Sidesteps square to each causing mover's line (nearest first), on the side the
        robot is on, then the other, then straight away from the mover."""
        x, y = (float(a) for a in core.poses[0, :2])
        for m in sorted(causes, key=lambda m: math.hypot(m.x - x, m.y - y)):
            ux, uy = _direction(m)
            side = 1.0 if ux * (y - m.y) - uy * (x - m.x) >= 0.0 else -1.0  # robot left of it?
            away = math.atan2(y - m.y, x - m.x)
            base = math.atan2(uy, ux)
            for heading in (base + side * math.pi / 2, base - side * math.pi / 2, away):
                deg = math.degrees(wrap_angle(heading))
                for speed in self.settings.sidestep_speeds:
                    how = f"yielding (sidestepping towards {deg:.0f} deg at {speed:g} m/s)"
                    yield how, _steer(core, heading, speed), False

    def _hold_world(self, twin) -> NavCore:
        """Where the holds are judged: the twin itself, or -- a twin on instant wheels (the
        paper's) given the robot's ``wheels`` -- a copy of its world on the robot's own drive
        train. A hold is a plain command, not the policy, so nothing ties it to the wheels the
        policy was trained on; only the robot's own tell how it brakes from speed, turns and
        rolls into a yield (on instant wheels a robot at 1 m/s "stands" at once, and a back-off
        that keeps pace with a walker on paper loses to it on ramps)."""
        if twin.core.config.has_drive_train or self.wheels is None:
            return twin.core
        self._held = _world_copy(self._held, twin, self.wheels, movers=True)
        return self._held

    def _static_world(self, twin) -> NavCore:
        self._scratch = _world_copy(self._scratch, twin, twin.core.config, movers=False)
        return self._scratch

    def _causes(self, twin, verdict: Verdict) -> list:
        """The movers near enough to the robot's look-ahead path to cause its risk."""
        pose = twin.core.poses[0]
        points = np.array([(float(pose[0]), float(pose[1]))] + list(verdict.path))
        near = self.safety.retrain_clearance + self.settings.reach_m
        out = []
        for m in twin.moving:
            reach = near + m.speed * self.safety.horizon_s
            d = np.hypot(points[:, 0] - m.x, points[:, 1] - m.y).min() - m.radius
            if d < reach:
                out.append(m)
        return out


def _world_copy(core: NavCore | None, twin, config: NavConfig, movers: bool) -> NavCore:
    """``twin``'s world on ``config``'s wheels, in ``core`` (a new one where None or of another
    config): its static obstacles, and its movers where ``movers``; the robot's pose, goal,
    last action and wheel speeds (the odometry's: the mirror sets them) as the twin has them."""
    src = twin.core
    if core is None or core.config is not config:
        core = NavCore(src.scenarios[0], 1, config)
        x, y, yaw = (float(v) for v in src.poses[0])
        gx, gy = (float(v) for v in src.goals[0])
        core.reset(0, Layout((), (), (), (x, y, yaw), (gx, gy)))
    core.world.arena[0] = src.world.arena[0]
    core.world.set_static(0, twin.circles, twin.boxes)
    core.world.set_dynamic(0, tuple(twin.moving) if movers else (), seed=0)
    core.set_pose(0, *(float(v) for v in src.poses[0]))
    core.set_goal(0, *(float(v) for v in src.goals[0]))
    core.prev_action[0] = src.prev_action[0]
    core.wheels[0] = src.wheels[0]
    core.steps[0] = 0
    core.refresh(0)
    return core


HEAD_ON = math.cos(math.radians(30.0))  # a mover heading within 30 deg of the robot


def _coming_at(m, pose) -> bool:
    """Is the mirrored mover ``m`` heading (within 30 deg) straight at ``pose``?"""
    ux, uy = _direction(m)
    dx, dy = float(pose[0]) - m.x, float(pose[1]) - m.y
    d = math.hypot(dx, dy)
    return d > 1e-9 and (ux * dx + uy * dy) / d > HEAD_ON


def _direction(m) -> tuple[float, float]:
    """A mirrored mover's unit direction of travel (its first leg); (1, 0) if it has none."""
    (ax, ay), (bx, by) = m.waypoints[0], m.waypoints[-1]
    n = math.hypot(bx - ax, by - ay)
    return ((bx - ax) / n, (by - ay) / n) if n > 1e-9 else (1.0, 0.0)


def _steer(core: NavCore, heading: float, speed: float):
    """A policy that steers world 0's robot to ``heading`` [rad] and drives along it at
    ``speed`` [m/s], backwards where that needs the smaller turn (turning on the spot first)."""
    cfg = core.config

    def policy(obs):
        err = wrap_angle(heading - float(core.poses[0, 2]))
        sign = 1.0
        if abs(err) > math.pi / 2:  # the heading lies behind: drive backwards along it
            err, sign = wrap_angle(err + math.pi), -1.0
        omega = max(-cfg.omega_max, min(cfg.omega_max, 2.0 * err))
        v = speed * max(0.0, math.cos(err)) ** 4
        v = min(v, cfg.v_max) if sign > 0 else max(-v, cfg.v_min)
        return np.asarray(cfg.twist_to_action(v, omega), dtype=np.float64)

    return policy


def _constant(core: NavCore, v: float):
    """A policy that drives straight at ``v`` [m/s] (0: holds the robot still)."""
    action = np.asarray(core.config.twist_to_action(v, 0.0), dtype=np.float64)

    def policy(obs):
        return action

    return policy
