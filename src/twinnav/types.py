"""Shared enums of the twin's control loop: mission outcomes, risk kinds, retraining ends, modes.

A bottom module (imports nothing of twinnav). Every enum is a ``StrEnum``, so code that still
compares with the plain strings (``outcome == "success"``) keeps working.
"""

from __future__ import annotations

import enum


class Outcome(enum.StrEnum):
    """How a mission ended; ``exit_code`` is what the ``twin`` command should exit with."""

    SUCCESS = "success"  # reached the goal
    COLLISION = "collision"  # the physical robot collided
    TIMEOUT = "timeout"  # max_steps control steps driven
    OPERATOR_NEEDED = "operator-needed"  # halted; retraining did not (or may not) solve it
    LINK_LOST = "link-lost"  # a remote robot went away (ROS 2)
    ROBOT_LOST = "robot-lost"  # no data from the robot for TwinSettings.lost_after_s
    ERROR = "error"  # an unexpected exception in a control cycle (robot stopped first)

    @property
    def exit_code(self) -> int:
        return _EXIT_CODES.get(self, 1)


_EXIT_CODES = {
    Outcome.SUCCESS: 0,
    Outcome.COLLISION: 0,
    Outcome.TIMEOUT: 0,
    Outcome.OPERATOR_NEEDED: 0,
    Outcome.LINK_LOST: 4,
    Outcome.ROBOT_LOST: 4,
    Outcome.ERROR: 3,
}


class Risk(enum.StrEnum):
    """Why the twin halted the robot (the human-readable reason goes with it)."""

    PREDICTED_COLLISION = "predicted collision"
    CLEARANCE = "clearance"
    NO_PROGRESS = "no progress"
    STALE_DATA = "stale data"
    NON_FINITE = "non-finite input"  # a NaN/inf pose, scan field or action
    ODOMETRY_JUMP = "odometry jump"  # the pose moved further than the robot could drive
    EMERGENCY_STOP = "emergency stop"
    ERROR = "error"


class RetrainEnd(enum.StrEnum):
    """How a retraining ended."""

    ALREADY_WORKS = "already works"  # the policy reached the goal from the halt as it was
    VALIDATED = "validated"
    BUDGET = "budget exhausted"  # its updates or experience ran out
    WALL_CAP = "wall-clock cap"  # the outer safety cap on wall time bit first
    CONTACT = "contact in the twin"  # deeper inside an obstacle than the escape band
    ABORTED = "aborted"  # an emergency stop during the retraining


class Link(enum.StrEnum):
    """The state of the robot's data as the control loop sees it."""

    OK = "ok"
    WAITING = "waiting"  # no scan or odometry yet
    STALE = "stale"  # older than SafetySettings.stale_after_s
    LOST = "lost"  # stale for TwinSettings.lost_after_s: the mission ends ROBOT_LOST


class Mode(enum.StrEnum):
    AUTONOMOUS = "AUTONOMOUS"  # the policy drives; every action checked in the twin first
    WAITING = "WAITING"  # held at zero velocity while a tracked mover passes; no retraining
    HALTED = "HALTED"  # the physical robot is held at zero velocity
    RETRAINING = "RETRAINING"  # the model learns in the twin from the current snapshot
    HUMAN = "HUMAN"  # retraining, with a human steering the virtual robot
    DONE = "DONE"  # mission over (goal, collision, time-out or stopped)
