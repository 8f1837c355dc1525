"""A scripted operator that stands in for the human expert during retraining (phase 3).

In the paper a person watches the digital twin and steers the robot with nine keys for the first
steps of a retraining episode, then hands control back to the agent. :class:`ScriptedOperator`
plays that person, under the same constraints:

* It sees only what the twin shows: the robot's pose, the goal and the *mirrored* obstacles the
  twin perceived, handed to :meth:`~ScriptedOperator.observe` each control cycle. It never reads
  the ground truth, the agent or the environment.
* It acts only by pressing keys, through ``teleop.press(key, now)`` -- the same nine keys, with
  the same meanings (``twinnav.human.keys``), a person presses. ``s`` hands control back.
* It reacts late. What it presses at time ``t`` it decided from what it saw at
  ``t - delay``, ``delay`` drawn per decision from ``reaction_delay + U(0, delay_jitter)``. If
  several decisions fall due in one cycle, only the newest is pressed: the older ones are stale.
* It drives until clear, as a person would: it hands back (``s``, after the reaction delay)
  when the twin tells it the policy can take over from the robot's present state
  (:meth:`~ScriptedOperator.tell_can_hand_back`: the twin's validation rollout from there
  reaches the goal), when the robot stands on the goal, or after ``assist_steps`` (150) key
  presses, a generous cap. A twin that says nothing of the kind (``twin_advises`` False) gets
  the old rule instead: clearance to the mirrored obstacles (and the walls) above 1.5 m and the
  heading within 30 degrees of the path ahead.

How it drives
-------------
It plans a path on the mirrored map with :func:`twinnav.human.planner.plan_path` (first with a
comfortable 1.0 m inflation where the robot has that room, or 0.9 m in a tighter spot -- a plan
that first climbs out of the inflation would start with a half turn on the spot -- then with
the planner's 0.8 m if that finds nothing), and replans
when the goal or the mirrored obstacles change or when the robot has strayed more than 0.5 m from
the path. Then a pure-pursuit-like rule picks one key from the heading error ``e`` to the path
point ``lookahead`` metres ahead:

=================================================  =======================================
situation                                          key
=================================================  =======================================
clearance < 0.8 m to an obstacle within about      back out: ``b``, or ``d`` / ``z`` to swing
45 degrees of the heading                          the nose towards the path while reversing
``|e|`` > 0.6 rad (34 deg)                         turn in place: ``l`` / ``r``
0.2 rad < ``|e|`` <= 0.6 rad                       gentle curve: ``a`` / ``w``
otherwise                                          ``f``
=================================================  =======================================

Like a careful person it does not press a key that would drive into something: it imagines the
key's motion for its reaction delay plus 0.3 s and, if that would bring the clearance under the
collision distance plus 15 cm (or under the present clearance, when already closer), it turns in
place towards the path instead (a round robot turning on the spot cannot collide), or backs out
when the path is straight ahead.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Protocol

import numpy as np

from twinnav.human.keys import HAND_BACK_KEY, PAPER_ANGULAR, PAPER_LINEAR, key_table
from twinnav.human.planner import DEFAULT_INFLATION, plan_path
from twinnav.planning.polyline import arc_lengths, point_at, project
from twinnav.sim.geometry import clearance

COLLISION_DISTANCE = 0.7  # [m] the Husky's minimum collision distance (envs.config.NavConfig)
PLAN_INFLATION = 1.0  # [m] collision distance + 0.3 m: room for the key's coarse steering
# [m] ... used only where the robot has that room already (its clearance >= PLAN_INFLATION +
# ROOM_MARGIN); in a tighter spot a plan at 1.0 m would first climb out of the inflation --
# often straight behind the robot, a half turn on the spot at the keys' 0.5 rad/s, which is most
# of the assisted steps -- so there it plans at TIGHT_INFLATION: still 5 cm beyond what the
# operator's own key check keeps (collision distance + SAFETY_MARGIN).
ROOM_MARGIN = 0.15  # [m] covers the grid's cell diagonal: the robot's cell is then free
TIGHT_INFLATION = 0.9  # [m]
REPLAN_DISTANCE = 0.5  # [m] strayed this far from the path -> plan again
LOOKAHEAD = 0.8  # [m] along the path: the point the operator steers at
TURN_IN_PLACE = 0.6  # [rad] heading error above which it turns on the spot (l / r)
GENTLE_CURVE = 0.2  # [rad] heading error above which it curves while driving (a / w)
BACK_OUT_CLEARANCE = 0.8  # [m] something this close in front -> reverse (b / d / z)
HAND_BACK_CLEARANCE = 1.5  # [m] clear of the tight spot when every obstacle is farther than this
HAND_BACK_HEADING = math.radians(30.0)  # [rad] ...and the heading points along the path
GOAL_REACHED = 0.5  # [m] standing on the goal: nothing left to help with (NavConfig.goal_radius)
SAFETY_MARGIN = 0.15  # [m] a key may not take the clearance below collision distance + this
# (the twin's safety check keeps collision distance + 0.1 m: a person watching it keeps more)
PREVIEW = 0.3  # [s] how far past its reaction delay the operator imagines a key's motion
PREVIEW_STEP = 0.05  # [s] sampling of that imagined motion (0.025 m at 0.5 m/s)
AHEAD_PROBE = 0.1  # [m] probe distance ahead, to tell what lies in front
# "In front": driving forward closes in on the obstacle at more than cos(45 deg) of the speed, so
# it lies within about 45 degrees of the heading (passing alongside closes in hardly at all).
FRONT_CONE = math.radians(45.0)  # [rad]
_DUE_EPS = 1e-9  # [s] a decision due at 0.3 is due at 0.1 + 0.1 + 0.1 too


class Keypad(Protocol):
    """What the operator presses keys on: :class:`twinnav.human.teleop.TeleopState` does."""

    def press(self, key: str, now: float | None = None) -> object:
        """Press ``key`` at ``now`` [s]; return None if the press was not accepted."""
        ...


class ScriptedOperator:
    """A stand-in for the human expert: plans on the mirrored twin, drives with the nine keys.

    ``teleop``: where it presses keys (a :class:`~twinnav.human.teleop.TeleopState`).
    ``arena_w``, ``arena_h`` [m]: the twin's arena, walls on all four sides, origin lower-left.
    ``assist_steps``: key presses it makes at most before handing back with ``s``.
    ``reaction_delay`` [s], ``delay_jitter`` [s]: each decision is pressed after
    ``reaction_delay + U(0, delay_jitter)``. ``linear`` [m/s], ``angular`` [rad/s]: the keys'
    magnitudes, to imagine what a key will do (set them as the teleop's key table has them).
    ``seed``: the jitter's generator. ``inflation`` [m]: the clearance its plans keep.
    ``collision_distance`` [m], ``lookahead`` [m]: see the module's constants.
    """

    def __init__(
        self,
        teleop: Keypad,
        arena_w: float,
        arena_h: float,
        *,
        assist_steps: int = 150,
        reaction_delay: float = 0.3,
        linear: float = PAPER_LINEAR,
        angular: float = PAPER_ANGULAR,
        seed: int | None = 0,
        delay_jitter: float = 0.1,
        inflation: float = PLAN_INFLATION,
        collision_distance: float = COLLISION_DISTANCE,
        lookahead: float = LOOKAHEAD,
    ) -> None:
        if assist_steps < 0:
            raise ValueError(f"assist_steps must be >= 0, got {assist_steps}")
        if not (reaction_delay >= 0.0 and delay_jitter >= 0.0):
            raise ValueError(f"delays must be >= 0 s, got {reaction_delay}, {delay_jitter}")
        if not (arena_w > 0.0 and arena_h > 0.0 and lookahead > 0.0):
            raise ValueError("arena sides and lookahead must be > 0 m")
        self.teleop = teleop
        self.arena_w = float(arena_w)
        self.arena_h = float(arena_h)
        self.assist_steps = int(assist_steps)
        self.reaction_delay = float(reaction_delay)
        self.delay_jitter = float(delay_jitter)
        self.inflation = float(inflation)
        self.collision_distance = float(collision_distance)
        self.lookahead = float(lookahead)
        self._keys = key_table(linear, angular)
        self._rng = np.random.default_rng(seed)
        self.twin_advises = False  # True once the twin says when its policy can take over
        self._given: tuple[np.ndarray, np.ndarray] | None = None  # the twin's path, arc lengths
        self.reset()

    # -- episode -------------------------------------------------------------------------------

    def reset(self, seed: int | None = None) -> None:
        """Forget everything of the last retraining episode (``seed``: re-seed the jitter)."""
        if seed is not None:
            self._rng = np.random.default_rng(seed)
        self._pending: list[tuple[float, str]] = []  # (due time [s], key), in decision order
        self._steps = 0
        self._engaged = False
        self._finished = False
        self._hand_back_decided = False
        self._told = False  # the twin said its policy can take over from here
        self._path: np.ndarray | None = None  # (k, 2) [m]
        self._cum: np.ndarray | None = None  # (k,) [m] arc length at each path point
        self._planned_for: tuple | None = None  # (goal, obstacles) the path was planned for
        self.plans = 0  # planner calls this episode
        self.last_reason = ""  # why the last decision was taken, in words (for logs and tests)

    def tell_can_hand_back(self) -> None:
        """The twin says its policy can take over from the present state: hand back."""
        self.twin_advises = True
        self._told = True

    @property
    def engaged(self) -> bool:
        """True from its first accepted key until it hands back."""
        return self._engaged

    @property
    def finished(self) -> bool:
        """True once it has pressed ``s``: it presses nothing more this episode."""
        return self._finished

    @property
    def steps_used(self) -> int:
        """Accepted moving-key presses this episode (each drives one control step)."""
        return self._steps

    @property
    def path(self) -> list[tuple[float, float]] | None:
        """The path [m] it is following, or None."""
        return None if self._path is None else [(float(x), float(y)) for x, y in self._path]

    def follow(self, path) -> None:
        """Follow ``path`` ([m] points, the twin's global planner's) while within REPLAN_DISTANCE
        of it, instead of planning its own; None: plan its own. Kept across episodes."""
        if path is None or len(path) < 2:
            self._given = None
            return
        p = np.asarray(path, dtype=np.float64).reshape(-1, 2)
        self._given = (p, arc_lengths(p))

    # -- the control cycle -------------------------------------------------------------------------

    def observe(
        self,
        now: float,
        pose: Sequence[float],
        goal: Sequence[float],
        obstacles: Sequence,
    ) -> str | None:
        """One control cycle: see the twin at ``now`` [s], press at most one key.

        ``pose``: (x [m], y [m], yaw [rad]) of the robot in the twin; ``goal``: (x, y) [m];
        ``obstacles``: the mirrored ones (:class:`~twinnav.sim.scenario.Circle`,
        :class:`~twinnav.sim.scenario.Box`). Returns the key pressed now, or None.
        """
        if self._finished:
            return None
        now = float(now)
        if self._steps >= self.assist_steps:
            self.last_reason = f"used its {self.assist_steps} assisted steps"
            return self._press_hand_back(now)
        if not self._hand_back_decided:
            key = self._decide(pose, goal, tuple(obstacles))
            delay = self.reaction_delay + self._rng.uniform(0.0, self.delay_jitter)
            self._pending.append((now + delay, key))
            self._hand_back_decided = key == HAND_BACK_KEY
        due = [i for i, (t, _) in enumerate(self._pending) if t <= now + _DUE_EPS]
        if not due:
            return None  # still reacting
        key = self._pending[due[-1]][1]  # the newest decision that is due; older ones are stale
        del self._pending[: due[-1] + 1]
        if key == HAND_BACK_KEY:
            return self._press_hand_back(now)
        if self.teleop.press(key, now) is None:
            return None  # not accepted (human input disabled): not a step
        self._steps += 1
        self._engaged = True
        return key

    def _press_hand_back(self, now: float) -> str:
        self.teleop.press(HAND_BACK_KEY, now)
        self._finished = True
        self._engaged = False
        self._pending.clear()
        return HAND_BACK_KEY

    # -- deciding ----------------------------------------------------------------------------------

    def _decide(self, pose: Sequence[float], goal: Sequence[float], obstacles: tuple) -> str:
        """The key a person would press for what is seen now."""
        x, y, yaw = (float(v) for v in pose)
        gx, gy = float(goal[0]), float(goal[1])
        if math.hypot(gx - x, gy - y) < GOAL_REACHED:
            self.last_reason = "on the goal"
            return HAND_BACK_KEY
        if self._told:
            self.last_reason = "the twin can take over"
            return HAND_BACK_KEY
        self._update_path(x, y, (gx, gy), obstacles)
        tx, ty = self._target(x, y, (gx, gy))
        e = _wrap(math.atan2(ty - y, tx - x) - yaw)  # heading error to the lookahead point
        here = self._clearance(x, y, obstacles)
        if not self.twin_advises and here > HAND_BACK_CLEARANCE and abs(e) < HAND_BACK_HEADING:
            self.last_reason = f"clear: clearance {here:.2f} m, heading error {e:+.2f} rad"
            return HAND_BACK_KEY
        key = self._rule(x, y, yaw, e, here, obstacles)
        return self._checked(key, (x, y, yaw), e, here, obstacles)

    def _rule(self, x, y, yaw, e, here, obstacles) -> str:
        ahead = self._clearance(x + AHEAD_PROBE * math.cos(yaw), y + AHEAD_PROBE * math.sin(yaw),
                                obstacles)  # fmt: skip
        if here < BACK_OUT_CLEARANCE and here - ahead > AHEAD_PROBE * math.cos(FRONT_CONE):
            self.last_reason = f"back out: {here:.2f} m in front"
            if abs(e) <= GENTLE_CURVE:
                return "b"
            return "d" if e > 0 else "z"  # reverse while the nose swings towards the path
        if abs(e) > TURN_IN_PLACE:
            self.last_reason = f"turn in place: heading error {e:+.2f} rad"
            return "l" if e > 0 else "r"
        if abs(e) > GENTLE_CURVE:
            self.last_reason = f"curve: heading error {e:+.2f} rad"
            return "a" if e > 0 else "w"
        self.last_reason = "aligned"
        return "f"

    def _checked(self, key, pose, e, here, obstacles) -> str:
        """``key`` if its imagined motion is safe, else the safest sensible alternative."""
        if self._keys[key].v == 0.0:
            return key  # turning on the spot: the round robot's footprint does not move
        floor = min(self.collision_distance + SAFETY_MARGIN, here)
        if self._preview(key, pose, obstacles) >= floor:
            return key
        if abs(e) > 0.5 * GENTLE_CURVE or self._keys[key].v < 0.0:
            self.last_reason = f"{key!r} would come too close: turn towards the path"
            return "l" if e > 0 else "r"
        best, best_clear = "l" if e > 0 else "r", -math.inf
        for back in ("b", "d", "z"):
            c = self._preview(back, pose, obstacles)
            if c >= floor and c > best_clear:
                best, best_clear = back, c
        self.last_reason = f"{key!r} would come too close: {best!r} instead"
        return best

    def _preview(self, key, pose, obstacles) -> float:
        """Least clearance [m] along the motion of holding ``key`` for delay + PREVIEW."""
        cmd = self._keys[key]
        horizon = self.reaction_delay + self.delay_jitter + PREVIEW
        t = np.arange(1, math.ceil(horizon / PREVIEW_STEP) + 1) * PREVIEW_STEP
        x, y, th = pose
        if abs(cmd.omega) > 1e-9:
            th2 = th + cmd.omega * t
            px = x + cmd.v / cmd.omega * (np.sin(th2) - math.sin(th))
            py = y - cmd.v / cmd.omega * (np.cos(th2) - math.cos(th))
        else:
            px = x + cmd.v * t * math.cos(th)
            py = y + cmd.v * t * math.sin(th)
        return float(clearance(px, py, self.arena_w, self.arena_h, obstacles).min())

    def _clearance(self, x: float, y: float, obstacles) -> float:
        return float(clearance(x, y, self.arena_w, self.arena_h, obstacles))

    # -- the path ----------------------------------------------------------------------------------

    def _update_path(self, x: float, y: float, goal: tuple[float, float], obstacles) -> None:
        if self._given is not None:  # the twin's path, while the robot is on it
            own = (self._path, self._cum)
            self._path, self._cum = self._given
            if self._distance_to_path(x, y)[0] <= REPLAN_DISTANCE:
                return
            self._path, self._cum = (None, None) if own[0] is self._given[0] else own
        seen = (goal, obstacles)
        if (
            self._path is not None
            and self._planned_for == seen
            and self._distance_to_path(x, y)[0] <= REPLAN_DISTANCE
        ):
            return
        self.plans += 1
        self._planned_for = seen
        path = None
        roomy = self._clearance(x, y, obstacles) >= self.inflation + ROOM_MARGIN
        first = self.inflation if roomy else min(self.inflation, TIGHT_INFLATION)
        for inflation in dict.fromkeys((first, DEFAULT_INFLATION)):
            path = plan_path(self.arena_w, self.arena_h, obstacles, (x, y), goal, inflation)
            if path is not None:
                break
        if path is None:
            self._path = self._cum = None  # no way found: head for the goal, carefully
            return
        self._path = np.asarray(path, dtype=np.float64)
        self._cum = arc_lengths(self._path)

    def _distance_to_path(self, x: float, y: float) -> tuple[float, float]:
        """([m] distance to the path, [m] arc length of the nearest point on it)."""
        return project(self._path, self._cum, x, y)

    def _target(self, x: float, y: float, goal: tuple[float, float]) -> tuple[float, float]:
        """The point to steer at: ``lookahead`` metres along the path past the robot."""
        if self._path is None:
            return goal
        _, s = self._distance_to_path(x, y)
        return point_at(self._path, self._cum, s + self.lookahead)


def _wrap(a: float) -> float:
    """Angle wrapped to [-pi, pi)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi
