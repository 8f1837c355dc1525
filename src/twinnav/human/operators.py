"""Operators the twin can hand retraining to: a scripted stand-in and a person at the keyboard.

Both implement the twin's ``HumanInput`` protocol (``engaged``, ``command(now)``,
``notify(status)``) over the same :class:`~twinnav.human.teleop.TeleopState` and the same nine
keys, so the twin cannot tell them apart. :func:`make_operator` builds the one a mission needs.
"""

from __future__ import annotations

from twinnav.human.scripted import ScriptedOperator
from twinnav.human.teleop import TeleopState
from twinnav.sim.scenario import Scenario
from twinnav.sim.worlds import load_scenario

OPERATORS = ("scripted", "keyboard")


def make_operator(method: str, operator: str, scenario: str | Scenario, seed: int = 0):
    """The operator for a mission of ``method``: None unless it is ``hitl``; else the scripted
    stand-in (seeded, sized to the scenario's arena) or a person at this terminal (``keyboard``).
    A web operator lives with the dashboard (``twinnav.dashboard.WebHuman``)."""
    if method != "hitl":
        return None
    if operator == "keyboard":
        return KeyboardHuman()
    if operator != "scripted":
        raise ValueError(f"operator must be one of {OPERATORS}, got {operator!r}")
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    return ScriptedHuman(sc.width, sc.height, seed=seed)


class ScriptedHuman:
    """The scripted operator, fed by the twin's status (pose, goal, mirrored obstacles)."""

    realtime = False  # acts on the retraining's own clock

    def __init__(self, arena_w: float, arena_h: float, *, assist_steps: int = 150,
                 reaction_delay: float = 0.3, seed: int = 0):  # fmt: skip
        self._now = 0.0
        self.teleop = TeleopState(clock=lambda: self._now)
        self.operator = ScriptedOperator(
            self.teleop, arena_w, arena_h, assist_steps=assist_steps,
            reaction_delay=reaction_delay, seed=seed,
        )  # fmt: skip
        self._episode = None

    @property
    def engaged(self) -> bool:
        return self.teleop.engaged

    def notify(self, status: dict) -> None:
        self.teleop.notify(status)
        if "path" in status:  # the twin's planned path (None without a planner)
            self.operator.follow(status["path"])
        if "pose" not in status:
            return
        self._now = float(status["time"])
        if status.get("episode") != self._episode:
            self._episode = status.get("episode")
            self.operator.reset()
            self.teleop.hand_back()
        if "can_hand_back" in status:  # the twin says when its policy could take over
            self.operator.twin_advises = True
            if status["can_hand_back"]:
                self.operator.tell_can_hand_back()
        self.operator.observe(self._now, status["pose"], status["goal"], status["obstacles"])

    def command(self, now: float):
        self._now = float(now)
        return self.teleop.command(now)

    @property
    def human_steps(self) -> int:
        return self.teleop.human_steps


class KeyboardHuman:
    """A person at this terminal: the nine keys in raw mode while retraining allows a human."""

    realtime = True  # a person needs the virtual robot to move at the robot's own pace

    def __init__(self):
        from twinnav.human.terminal import TerminalTeleop

        self.teleop = TeleopState()
        self.terminal = TerminalTeleop(self.teleop)
        self.active = self.terminal.start()

    @property
    def engaged(self) -> bool:
        return self.teleop.engaged

    def notify(self, status: dict) -> None:
        self.teleop.notify({k: v for k, v in status.items() if k != "obstacles"})

    def command(self, now: float):
        return self.teleop.command()

    def close(self) -> None:
        self.terminal.stop()
