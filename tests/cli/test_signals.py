"""A stop signal that arrives inside a deferred section is raised when the section ends."""

import os
import signal

import pytest

from twinnav.cli.signals import stop_on_signals
from twinnav.interrupts import deferred


@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_inside_a_deferred_section_waits_for_its_end(signum):
    done = []
    with stop_on_signals() as stop:
        with pytest.raises(KeyboardInterrupt):
            with deferred():
                os.kill(os.getpid(), signum)  # delivered here, between bytecodes
                done.append("first half")
                done.append("second half")  # the record is finished before the stop
            done.append("after the section")  # never reached
    assert done == ["first half", "second half"]
    assert stop.signum == signum and stop.exit_code == 128 + int(signum)


def test_outside_a_section_the_stop_is_raised_at_once():
    done = []
    with stop_on_signals(), pytest.raises(KeyboardInterrupt):
        os.kill(os.getpid(), signal.SIGTERM)
        for _ in range(1000):  # a handler runs within a few bytecodes
            done.append(1)
    assert len(done) < 1000
