"""The check every action passes in the twin before it reaches the physical robot.

Risk is any of (the paper's, made concrete):

* **predicted collision**: the twin rolled forward over ``horizon_s`` with the policy's own actions
  and the moving obstacles advanced at their tracked velocity comes within the collision distance
  plus ``margin`` (the mirrored world is a few cm off the real one: fits, tracking, latency);
* **clearance** under ``retrain_clearance`` (1.0 m, the paper's retraining threshold). After a
  retraining has validated a way out from there, this rule stays quiet until the clearance has
  risen back above the threshold plus ``rearm_margin``, so the robot can leave the tight spot the
  retraining just solved (the look-ahead still guards every step of it);
* **no progress**: the goal distance has not shrunk by ``progress_m`` for ``no_progress_s``, or
  the robot has *stalled*: it has stayed within ``stall_m`` of one spot for ``stall_s`` (a
  reactive policy that dithers forwards and backwards in front of an obstacle it will not pass:
  it makes no progress long before the slower rule notices);
* **stale data**: no scan or odometry for ``stale_after_s`` (0.3 s).

A twin whose robot is already inside the collision distance of a mirrored obstacle while the
physical robot is not (the mirrored world is a few cm off the real one) would report a collision
at every step it looks ahead, and no retraining could start from there. Up to ``escape_band``
inside, the look-ahead, the retraining and its validation therefore let the robot *leave*: a
step collides only if it comes closer than it already is (:func:`collision_threshold`), and the
:class:`ClearanceFloor` then demands the margin again once it has been regained. Deeper inside is
contact in the twin: a halt for the operator.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from twinnav.envs.core import NavCore
from twinnav.types import Risk


@dataclass
class SafetySettings:
    horizon_s: float = 1.5  # [s] look-ahead (Nav2's collision monitor uses 2 s)
    retrain_clearance: float = 1.0  # [m] the paper's threshold that triggers retraining
    rearm_margin: float = 0.2  # [m] hysteresis before the clearance rule fires again
    no_progress_s: float = 20.0  # [s]
    progress_m: float = 0.5  # [m]
    stall_s: float = 6.0  # [s] within stall_m of one spot this long: stalled (0: off)
    stall_m: float = 0.5  # [m]
    stale_after_s: float = 0.3  # [s]
    margin: float = 0.1  # [m] look-ahead keeps this much beyond the collision distance
    escape_band: float = 0.15  # [m] this far inside the collision distance the robot may leave


@dataclass
class Verdict:
    risk: str | None  # None: safe to forward; else the reason, in words
    path: list[tuple[float, float]] = field(default_factory=list)  # look-ahead positions [m]
    predicted_min_clearance: float = float("inf")  # [m]
    reaches_goal: bool = False
    kind: Risk | None = None  # the risk's kind, None when safe


class SafetyCheck:
    def __init__(self, settings: SafetySettings | None = None):
        self.settings = settings or SafetySettings()
        self.clearance_armed = True
        self._best_distance = float("inf")
        self._best_time = 0.0
        self._stall = StallRule()

    def reset_progress(self, now: float, distance: float, stall: bool = True) -> None:
        """The no-progress rule counts from ``now`` and ``distance`` [m]; ``stall``: the stall
        rule's clock restarts too (the robot held still on purpose, or was halted)."""
        self._best_distance, self._best_time = distance, now
        if stall:
            self.restart_stall()

    def restart_stall(self) -> None:
        """The stall rule's clock from the next check: the robot holds still on purpose (a
        wait for a mover), which is not a stall."""
        self._stall.restart()

    @property
    def best_distance(self) -> float:
        """[m] the least goal distance (or path length) seen since progress was last made."""
        return self._best_distance

    def disarm_clearance(self) -> None:
        """A retraining validated the way out of the present spot."""
        self.clearance_armed = False

    def stale(self, now: float, scan_stamp: float | None, odom_stamp: float | None) -> str | None:
        for name, stamp in (("scan", scan_stamp), ("odometry", odom_stamp)):
            if stamp is None:
                return f"no {name} yet"
            if now - stamp > self.settings.stale_after_s:
                return f"stale {name} (older than {self.settings.stale_after_s:g} s)"
        return None

    def check(
        self,
        core: NavCore,
        policy: Callable[[np.ndarray], np.ndarray],
        now: float,
        dt: float,
        progress: float | None = None,
    ) -> Verdict:
        """Look ahead in world 0 of ``core`` (restored afterwards) and judge the present state;
        ``progress`` [m]: what the no-progress rule measures (default: the goal distance; with a
        planner the path's length to the goal, as world 0's goal is then a subgoal)."""
        s = self.settings
        clearance = float(core.clearance[0])
        distance = float(core.goal_distance[0]) if progress is None else float(progress)
        if clearance > s.retrain_clearance + s.rearm_margin:
            self.clearance_armed = True
        steps = max(1, int(round(s.horizon_s / dt)))
        verdict = lookahead(core, policy, steps, s.margin, s.escape_band)
        if verdict.risk is not None:
            return verdict
        if self.clearance_armed and clearance < s.retrain_clearance:
            verdict.risk = f"clearance {clearance:.2f} m under {s.retrain_clearance:g} m"
            verdict.kind = Risk.CLEARANCE
            return verdict
        if distance < self._best_distance - s.progress_m:
            self._best_distance, self._best_time = distance, now
        elif now - self._best_time > s.no_progress_s:
            verdict.risk = f"no progress for {now - self._best_time:.0f} s"
            verdict.kind = Risk.NO_PROGRESS
            return verdict
        x, y = float(core.poses[0, 0]), float(core.poses[0, 1])
        stalled = self._stall.update(now, x, y, s.stall_s, s.stall_m)
        if stalled is not None:
            verdict.risk = f"stalled: within {s.stall_m:g} m of one spot for {stalled:.0f} s"
            verdict.kind = Risk.NO_PROGRESS
        return verdict


class StallRule:
    """The stall rule's spot: how long the robot has stayed within ``spot_m`` of one spot, once
    that is over ``seconds`` (0: never); the spot moves on whenever the robot leaves it. The
    safety check applies it to the robot; after a halt on no progress, retraining's validation
    applies it to its rollout too (a policy that crawls on the spot is no way out of such a
    halt). Both pass ``SafetySettings.stall_s`` and ``stall_m``."""

    def __init__(self):
        self._anchor: tuple[float, float, float] | None = None  # (time, x, y)

    def restart(self) -> None:
        self._anchor = None

    def update(self, now: float, x: float, y: float, seconds: float, spot_m: float) -> float | None:
        """[s] the time spent within ``spot_m`` of the spot, once over ``seconds``; else None."""
        a = self._anchor
        if a is None or (x - a[1]) ** 2 + (y - a[2]) ** 2 > spot_m**2:
            self._anchor = (now, x, y)
            return None
        if seconds > 0 and now - a[0] > seconds:
            return now - a[0]
        return None


FLOOR_SLACK = 0.02  # [m] wobble a rollout may show while it follows a contour


def collision_threshold(
    clearance: float, collision_distance: float, band: float, slack: float = FLOOR_SLACK
) -> float | None:
    """The clearance under which a rollout from a state with ``clearance`` collides.

    The collision distance; for a state up to ``band`` inside it, a little under the present
    clearance (the robot may drive away, not closer); None deeper inside (nothing to try).
    """
    if clearance >= collision_distance:
        return collision_distance
    if clearance < collision_distance - band:
        return None
    return clearance - slack


class ClearanceFloor:
    """The clearance a rollout must keep: ``limit`` (collision distance plus margin), or, for a
    rollout that starts closer than that, no closer than it has been since -- so a robot that is
    already near an obstacle may drive away from it. ``slack`` absorbs a few mm of wobble while
    it follows a contour.

    The robot answers for its own motion: where a moving obstacle alone came closer in a step
    (``pushed`` [m], see :class:`MoverPush`), the floor gives way by as much, down to
    ``bottom`` -- a walker closing in on a robot that is driving away breaks no floor, while a
    robot that drives toward it does.
    """

    def __init__(
        self, start: float, limit: float, slack: float = FLOOR_SLACK, bottom: float | None = None
    ):
        self.limit, self.slack = limit, slack
        self.floor = min(limit, start)
        self.bottom = self.floor if bottom is None else min(bottom, self.floor)

    def ok(self, clearance: float, pushed: float = 0.0) -> bool:
        if pushed > 0.0:
            self.floor = max(self.bottom, self.floor - pushed)
        if clearance < self.floor - self.slack:
            return False
        self.floor = min(self.limit, max(self.floor, clearance))
        return True


MOVER_SHARE = 0.5  # of the margin a mover's own approach may take; the rest stays against the
# mirror's error, largest for a walker (a tracked velocity, a fitted radius): giving way the
# whole margin cost a physical graze (docs/PERFORMANCE.md, ninth round)


def rollout_floor(
    start: float, distance: float, margin: float, movers_give_way: bool
) -> ClearanceFloor:
    """The :class:`ClearanceFloor` of a rollout from a state with clearance ``start``: the
    collision ``distance`` plus ``margin``; with ``movers_give_way`` (and a margin to give) a
    mover's own approach may take ``MOVER_SHARE`` of the margin, never more."""
    bottom = distance + (1.0 - MOVER_SHARE) * margin if movers_give_way and margin > 0 else None
    return ClearanceFloor(start, distance + margin, bottom=bottom)


class MoverPush:
    """How much closer the moving obstacles alone came to each world's robot in one step: the
    clearance before the step less the clearance the robot would have had, had it stayed where
    it was. Zero in worlds without movers (and nothing is computed there)."""

    def __init__(self, core: NavCore):
        self.core = core
        self._xy = np.zeros((core.n, 2))
        self._clear = np.zeros(core.n)
        self._still = np.zeros(core.n)
        self._none = np.zeros(core.n)

    @property
    def on(self) -> bool:
        """Whether any world holds movers now."""
        return bool(np.any(self.core.world.n_dyn > 0))

    def before(self) -> None:
        if self.on:
            self._xy[:] = self.core.poses[:, :2]
            self._clear[:] = self.core.clearance

    def after(self) -> np.ndarray:
        """(N,) [m] the movers' own approach in the step just taken (zeros without movers)."""
        if not self.on:
            return self._none
        self.core.world.clearance(self._xy, out=self._still)
        return np.maximum(0.0, self._clear - self._still)


def lookahead(
    core: NavCore,
    policy,
    steps: int,
    margin: float = 0.0,
    escape_band: float = 0.0,
    movers_give_way: bool = True,
) -> Verdict:
    """Roll world 0 forward ``steps`` steps with the policy, then restore it exactly.

    A step that collides, or breaks the :class:`ClearanceFloor` of the collision distance plus
    ``margin``, is a risk; with ``movers_give_way`` (the default) a mover's own approach may
    take part of the margin (:func:`rollout_floor`), without it none (a wait's "is the way
    clear"). From up to ``escape_band`` inside the collision distance a step collides only
    when it comes closer (:func:`collision_threshold`).
    """
    distance = core.config.collision_distance
    push = MoverPush(core)
    floor = rollout_floor(float(core.clearance[0]), distance, margin, push.on and movers_give_way)
    threshold = collision_threshold(float(core.clearance[0]), distance, escape_band)
    core.set_collision_distance(distance if threshold is None else threshold)
    snap = core.snapshot(0)
    path = []
    min_clear = float(core.clearance[0])
    risk = None
    reached = False
    try:
        for k in range(steps):
            action = np.asarray(policy(core.obs[0]), dtype=np.float64).reshape(1, 2)
            push.before()
            _, _, term, _, collided, got = core.step(action)
            p0 = float(push.after()[0])
            path.append((float(core.poses[0, 0]), float(core.poses[0, 1])))
            min_clear = min(min_clear, float(core.clearance[0]))
            if collided[0] or (margin > 0.0 and not got[0] and not floor.ok(core.clearance[0], p0)):
                risk = f"predicted collision in {(k + 1) * core.config.dt:.1f} s"
                break
            if got[0]:
                reached = True
                break
    finally:
        core.restore(0, snap)
        core.set_collision_distance(distance)
    kind = Risk.PREDICTED_COLLISION if risk is not None else None
    return Verdict(risk, path, min_clear, reached, kind)
