"""A recovery the twin tries before it halts: turn on the spot towards the planner's path.

A policy trained on goals in open space answers a subgoal *behind* it (a dead end to back out
of, a wall it starts facing, a room whose exit is behind) with a forward arc, and in a narrow
place that arc is a predicted collision: the robot halts and retrains, where turning round first
would have done. Nav2's behaviour trees answer the same trouble with a *spin* recovery.
:class:`Recovery` is that, for the twin with a planner (``TwinSettings.recovery = "spin"``):

* it is tried only for a static risk the waiter did not take (a predicted collision or the
  clearance rule, never no-progress or stale data), with a planned path, when the subgoal lies
  more than ``start_angle`` off the heading;
* it begins from standstill: a robot still rolling (odometry faster than ``standing_speed``) is
  stopped first with the e-stop, exactly as a halt would stop it (a turn command is ramped:
  at 1 m/s on the Husky's 1 m/s^2 it would roll on for half a metre), and turns next cycle;
* the turn (v = 0, omega = +-omega_max towards the subgoal) passes the same look-ahead as any
  action, with the movers advancing: it may come no closer to anything than the robot is
  (:class:`~twinnav.twin.safety.ClearanceFloor`), so the safety check stays as strict;
* once begun it goes on while the risk lasts, until the subgoal is within ``stop_angle`` of the
  heading; the policy's own action is checked first every cycle and drives as soon as it is safe;
* at most ``max_steps`` turning steps a mission (a turn that solves nothing ends in the halt it
  replaced).

The turning steps count in the mission report (``recovery_steps``): they are the twin's, not
the policy's. The paper's methods (no planner) never turn.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from twinnav.envs.core import NavCore
from twinnav.twin.safety import SafetySettings, lookahead
from twinnav.types import Risk

RECOVERIES = ("spin", "none")
TURNABLE = (Risk.PREDICTED_COLLISION, Risk.CLEARANCE)
STOP_FIRST = "stop first"  # Recovery.turn: a turn applies, but the robot must stand first


@dataclass
class RecoverySettings:
    start_angle: float = math.radians(45.0)  # [rad] a subgoal this far off the heading: turn
    stop_angle: float = math.radians(15.0)  # [rad] ... until it is this near
    max_steps: int = 200  # turning steps a mission at most (20 s at 10 Hz)
    standing_speed: float = 0.05  # [m/s] faster than this (odometry): stop first, then turn


class Recovery:
    """Decides each cycle whether the robot turns on the spot instead of halting."""

    def __init__(
        self, settings: RecoverySettings | None = None, safety: SafetySettings | None = None
    ):
        self.settings = settings or RecoverySettings()
        self.safety = safety or SafetySettings()  # the look-ahead its turn must pass
        self.turning = False
        self.steps = 0  # turning steps taken this mission
        self._stopping = False  # the last answer was STOP_FIRST

    def stop(self) -> None:
        self.turning = self._stopping = False

    def turn(self, core: NavCore, kind: Risk | None, has_path: bool) -> np.ndarray | str | None:
        """The action that turns world 0's robot towards its goal (the subgoal); ``STOP_FIRST``
        when a turn applies but the robot still rolls (``core.wheels``: odometry's speeds);
        None when no turn applies or the turn is not safe. ``core`` is restored exactly."""
        s = self.settings
        if kind not in TURNABLE or not has_path or self.steps >= s.max_steps:
            self.turning = False
            return None
        error = float(core.heading_error[0])
        limit = s.stop_angle if self.turning else s.start_angle
        if abs(error) <= limit:
            self.turning = False
            return None
        if abs(float(core.wheels[0, 0])) > s.standing_speed:
            # one e-stop; a robot that still rolls the cycle after is halted as usual
            self._stopping = not self._stopping
            return STOP_FIRST if self._stopping else None
        self._stopping = False
        action = core.config.twist_to_action(0.0, math.copysign(core.config.omega_max, error))
        if not self._safe(core, np.asarray(action, dtype=np.float64)):
            self.turning = False
            return None
        self.turning = True
        self.steps += 1
        return np.asarray(action, dtype=np.float64)

    def _safe(self, core: NavCore, action: np.ndarray) -> bool:
        """The turn held over the horizon passes the safety check's look-ahead: no collision,
        never closer to anything than the robot is (from inside the escape band: no closer)."""
        sf = self.safety
        steps = max(1, int(round(sf.horizon_s / core.config.dt)))
        turn = action.reshape(1, 2)
        return lookahead(core, lambda obs: turn, steps, sf.margin, sf.escape_band).risk is None
