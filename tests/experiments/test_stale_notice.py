"""The twin command's terminal says when the robot's data goes stale and when it flows again."""

import io
from types import SimpleNamespace

from twinnav.experiments.commands import say_stale_data
from twinnav.twin.modes import Mode, ModeMachine


def test_stale_data_and_its_end_are_said_once_each():
    rt = SimpleNamespace(modes=ModeMachine())  # what say_stale_data reads: the mode machine
    out = io.StringIO()
    say_stale_data(rt, out=out)
    rt.modes.to(Mode.HALTED, 1.0, "stale scan (older than 0.3 s)")
    rt.modes.to(Mode.HALTED, 1.1, "stale scan (older than 0.3 s)")  # no new transition
    rt.modes.to(Mode.AUTONOMOUS, 4.0, "fresh data, checks pass")
    rt.modes.to(Mode.HALTED, 5.0, "clearance 0.9 m under 1 m")  # a risk, not stale data
    lines = out.getvalue().splitlines()
    assert len(lines) == 2, lines
    assert "stale scan" in lines[0] and "t=1.0 s" in lines[0] and "waiting" in lines[0]
    assert "data again at t=4.0 s" in lines[1]
