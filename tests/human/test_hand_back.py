"""The operator is told when the twin's policy can take over: the scripted one hands back, a
person sees it on the terminal (and the web page: the dashboard's human block)."""

from twinnav.human.keys import HAND_BACK_KEY
from twinnav.human.scripted import ScriptedOperator
from twinnav.human.teleop import HAND_BACK_HINT, TeleopState
from twinnav.human.terminal import status_text
from twinnav.sim.scenario import Circle

OPEN = (Circle(8.0, 1.0, 0.3),)  # one far obstacle: the robot stands in open space


def _operator(advises: bool):
    teleop = TeleopState(clock=lambda: 0.0)
    teleop.enabled = True
    op = ScriptedOperator(teleop, 10.0, 8.0, reaction_delay=0.2, delay_jitter=0.0)
    op.twin_advises = advises
    return op


def _drive(op, told_at: int | None, cycles: int = 40):
    keys = []
    for k in range(cycles):
        if k == told_at:
            op.tell_can_hand_back()
        keys.append(op.observe(0.1 * k, (2.0, 4.0, 0.0), (8.0, 6.0), OPEN))
        if op.finished:
            break
    return keys


def test_told_it_hands_back_after_its_reaction_delay():
    op = _operator(advises=True)
    keys = _drive(op, told_at=10)
    assert keys[-1] == HAND_BACK_KEY and op.last_reason == "the twin can take over"
    assert len(keys) - 1 == 10 + 2  # pressed 0.2 s (two cycles) after it was told


def test_while_the_twin_advises_open_space_alone_does_not_end_the_help():
    advised = _operator(advises=True)
    assert not _drive(advised, told_at=None).count(HAND_BACK_KEY)  # drives on, not told
    legacy = _operator(advises=False)  # a twin that says nothing: the old clearance rule
    assert _drive(legacy, told_at=None)[-1] == HAND_BACK_KEY


def test_the_terminal_shows_when_the_twin_can_take_over():
    teleop = TeleopState(clock=lambda: 0.0)
    teleop.notify({"mode": "HUMAN", "human_enabled": True, "can_hand_back": False})
    assert HAND_BACK_HINT not in status_text(teleop.snapshot())
    teleop.notify({"mode": "HUMAN", "human_enabled": True, "can_hand_back": True})
    assert teleop.can_hand_back and teleop.snapshot().can_hand_back
    assert HAND_BACK_HINT in status_text(teleop.snapshot())
