"""SIGTERM and SIGHUP stop a command the way Ctrl-C does.

While a command runs, all three signals raise ``KeyboardInterrupt`` in the main thread (held
back while a :func:`twinnav.interrupts.deferred` section finishes, a log record say), so every
existing Ctrl-C path (the twin's zero-velocity stop and message, the trainer's last checkpoint,
``finally`` blocks removing temp files) runs for them too. The exit code is 128 + the signal's
number (130 SIGINT, 143 SIGTERM, 129 SIGHUP), as a shell reports a process killed by it.
"""

from __future__ import annotations

import contextlib
import signal
import threading
from collections.abc import Iterator

from twinnav.interrupts import interrupt_now

STOP_SIGNALS = tuple(
    s for s in (signal.SIGINT, signal.SIGTERM, getattr(signal, "SIGHUP", None)) if s
)


class StopRequest:
    """The signal that stopped the command (SIGINT unless another one arrived)."""

    def __init__(self) -> None:
        self.signum = signal.SIGINT

    @property
    def exit_code(self) -> int:
        return 128 + int(self.signum)

    @property
    def name(self) -> str:
        return signal.Signals(self.signum).name


@contextlib.contextmanager
def stop_on_signals() -> Iterator[StopRequest]:
    """Turn SIGTERM and SIGHUP into ``KeyboardInterrupt`` inside the block (main thread only)."""
    request = StopRequest()
    if threading.current_thread() is not threading.main_thread():
        yield request
        return

    def handler(signum, _frame):
        request.signum = signum
        if interrupt_now(signal.Signals(signum).name):  # else raised once a section ends
            raise KeyboardInterrupt(signal.Signals(signum).name)

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    try:
        yield request
    finally:
        for s, old in previous.items():
            signal.signal(s, old)
