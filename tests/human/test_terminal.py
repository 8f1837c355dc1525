"""Terminal teleop, driven through real pseudo-terminals.

Most tests run the teleop in a child process whose stdin/stdout/stderr are the slave side of a
pty: the test types into the master, reads what the child prints, and checks with
``termios.tcgetattr`` on the slave that the terminal settings come back on every way out.
"""

from __future__ import annotations

import fcntl
import io
import os
import pty
import re
import select
import signal
import struct
import subprocess
import sys
import termios
import textwrap
import time

import pytest

from twinnav.human.keys import KEYMAP
from twinnav.human.teleop import TeleopState
from twinnav.human.terminal import KeyDecoder, TerminalTeleop, help_text, status_text

KEY_LINE = re.compile(r"key ([a-z]) -> v=([+-]\d+\.\d\d) m/s, omega=([+-]\d+\.\d\d) rad/s")


class PtyChild:
    """A Python child process on the slave side of a fresh pty."""

    def __init__(self, args: list[str]) -> None:
        self.master, self.slave = pty.openpty()
        fcntl.ioctl(self.slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 120, 0, 0))
        self.before = termios.tcgetattr(self.slave)
        self.proc = subprocess.Popen(
            [sys.executable, *args],
            stdin=self.slave,
            stdout=self.slave,
            stderr=self.slave,
            start_new_session=True,
            # as in a user's terminal: a shell's background job (a CI runner, `cmd &`) inherits
            # SIGINT ignored, and Python then installs no KeyboardInterrupt handler at all
            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
        )
        self.out = ""

    def read_until(self, pattern: str, timeout: float = 5.0) -> str:
        """Read the master until ``pattern`` (a regex) shows up; return all output so far."""
        deadline = time.monotonic() + timeout
        while not re.search(pattern, self.out):
            left = deadline - time.monotonic()
            if left <= 0:
                raise AssertionError(f"{pattern!r} not seen; output so far:\n{self.out}")
            self._read(min(left, 0.1))
        return self.out

    def _read(self, timeout: float) -> None:
        ready, _, _ = select.select([self.master], [], [], timeout)
        if ready:
            self.out += os.read(self.master, 4096).decode(errors="replace")

    def send(self, data: bytes) -> None:
        os.write(self.master, data)

    def lflag(self) -> int:
        return termios.tcgetattr(self.slave)[3]

    def wait_raw(self) -> None:
        self.read_until("quit teleop")  # the help is printed after raw mode is on
        assert not self.lflag() & termios.ICANON
        assert not self.lflag() & termios.ECHO

    def finish(self, timeout: float = 5.0) -> int:
        rc = self.proc.wait(timeout)
        self._read(0.2)
        return rc

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()
        os.close(self.master)
        os.close(self.slave)


@pytest.fixture
def spawn():
    children: list[PtyChild] = []

    def _spawn(*args: str) -> PtyChild:
        child = PtyChild(list(args))
        children.append(child)
        return child

    yield _spawn
    for child in children:
        child.close()


# A stand-in twin: asks for the human's command in a loop; how it ends is chosen by argv[1].
TWIN = textwrap.dedent(
    """
    import sys
    from twinnav.human.teleop import TeleopState
    from twinnav.human.terminal import TerminalTeleop

    class BrokenState(TeleopState):
        def press(self, key, now=None):
            raise RuntimeError("reader crashed")

    how = sys.argv[1]
    state = BrokenState() if how == "reader-crash" else TeleopState()
    try:
        if how in ("no-with", "exit"):  # start() without a context manager or stop()
            t = TerminalTeleop(state, verbose=True)
            t.start()
            while state.presses == 0:
                t.wait(0.02)
            if how == "exit":
                sys.exit(3)  # no excepthook here: atexit restores the terminal
            raise RuntimeError("twin crashed without cleanup")
        with TerminalTeleop(state, verbose=True) as t:
            while not t.wait(0.02):
                if how == "raise" and state.presses:
                    raise RuntimeError("twin crashed")
                state.command()
        print("ENDED", t.end_reason, state.engaged, flush=True)
    except KeyboardInterrupt:
        print("MAIN GOT KeyboardInterrupt", flush=True)
        sys.exit(130)
    """
)


# -- pure parts ------------------------------------------------------------------------------------


def test_decoder_swallows_escape_sequences():
    dec = KeyDecoder()
    # arrows (CSI and SS3 forms), F5, Alt+d, then real keys
    assert dec.feed(b"\x1b[A\x1b[D\x1bOB\x1b[15~\x1bdw") == ["w"]
    assert dec.feed(b"\x1b[") == []  # a sequence split across reads
    assert dec.feed(b"Df") == ["f"]
    assert dec.feed("é".encode() + b"\x03q") == ["\x03", "q"]


def test_help_lists_nine_keys_with_meanings_and_velocities():
    text = help_text(KEYMAP)
    for cmd in KEYMAP.values():
        line = next(ln for ln in text.splitlines() if ln.strip().startswith(cmd.key + " "))
        assert cmd.meaning in line
        assert f"{cmd.v:+5.2f}" in line and f"{cmd.omega:+5.2f}" in line
    assert "q or Ctrl-C" in text and "0.5 s" in text


def test_status_says_mode_episode_driver_and_command():
    state = TeleopState()
    state.notify({"mode": "retrain", "episode": 4, "driver": "agent"})
    head, cmd = status_text(state.snapshot(0.0)).split("\n")
    assert head == "mode retrain | episode 4 | driver agent | human steps 0"
    assert cmd.startswith("human command: none, the agent drives")
    state.press("w", now=0.0)
    state.notify({"mode": "retrain", "episode": 4, "driver": "human"})
    state.command(0.05)
    head, cmd = status_text(state.snapshot(0.1)).split("\n")
    assert head == "mode retrain | episode 4 | driver human | human steps 1"
    assert cmd == "human command: v=+0.50 m/s  omega=-0.50 rad/s  (w forward-right)"
    assert "(no key: zero)" in status_text(state.snapshot(0.6))
    state.enabled = False
    assert "keys OFF" in status_text(state.snapshot(0.7))
    for text in (status_text(state.snapshot(0.7)), head, cmd):
        assert max(len(line) for line in text.split("\n")) < 80  # fits a small terminal


# -- in this process, caller-driven poll() ---------------------------------------------------------


@pytest.fixture
def tty_pair():
    master, slave = pty.openpty()
    stream = os.fdopen(slave, "rb", buffering=0, closefd=False)
    yield master, slave, stream
    stream.close()
    os.close(master)
    os.close(slave)


def test_poll_turns_keys_into_commands_and_restores(tty_pair):
    master, slave, stream = tty_pair
    before = termios.tcgetattr(slave)
    state = TeleopState()
    out = io.StringIO()
    teleop = TerminalTeleop(state, stream_in=stream, stream_out=out, verbose=True)
    assert teleop.start(thread=False)
    assert termios.tcgetattr(slave) != before
    os.write(master, b"fW\x1b[Dz")
    got = []
    deadline = time.monotonic() + 2.0
    while len(got) < 3 and time.monotonic() < deadline:
        got += teleop.poll(0.2)
    assert [c.key for c in got] == ["f", "w", "z"]
    assert state.peek() == (-0.5, -0.5)
    assert "key z -> v=-0.50 m/s, omega=-0.50 rad/s (backward-right)" in out.getvalue()
    os.write(master, b"q")
    teleop.poll(1.0)
    assert teleop.end_reason == "quit" and not teleop.running
    assert termios.tcgetattr(slave) == before
    assert not state.engaged  # quitting teleop hands control back


def test_poll_ctrl_c_restores_then_raises(tty_pair):
    master, slave, stream = tty_pair
    before = termios.tcgetattr(slave)
    teleop = TerminalTeleop(TeleopState(), stream_in=stream, stream_out=io.StringIO())
    teleop.start(thread=False)
    os.write(master, b"\x03")
    with pytest.raises(KeyboardInterrupt):
        teleop.poll(1.0)
    assert teleop.end_reason == "interrupt"
    assert termios.tcgetattr(slave) == before


def test_thread_reads_keys_and_stop_restores(tty_pair):
    master, slave, stream = tty_pair
    before = termios.tcgetattr(slave)
    state = TeleopState()
    with TerminalTeleop(state, stream_in=stream, stream_out=io.StringIO()) as teleop:
        os.write(master, b"l")
        deadline = time.monotonic() + 2.0
        while state.presses == 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert state.peek() == (0.0, 0.5)
        assert teleop.running
    assert teleop.end_reason == "stopped"
    assert termios.tcgetattr(slave) == before


def test_disabled_keys_are_reported_and_ignored(tty_pair):
    master, _, stream = tty_pair
    state = TeleopState(enabled=False)
    out = io.StringIO()
    teleop = TerminalTeleop(state, stream_in=stream, stream_out=out, verbose=True)
    teleop.start(thread=False)
    os.write(master, b"f")
    assert teleop.poll(1.0) == []
    teleop.stop()
    assert state.rejected == 1 and state.command() is None
    assert "key f ignored" in out.getvalue() and "human command: keys OFF" in out.getvalue()


def test_not_a_tty_prints_one_line_and_does_nothing():
    out = io.StringIO()
    state = TeleopState()
    teleop = TerminalTeleop(state, stream_in=io.StringIO("fff"), stream_out=out)
    assert not teleop.start()
    assert out.getvalue().count("\n") == 1 and "not a terminal" in out.getvalue()
    assert teleop.wait(0.0) and teleop.end_reason == "no tty"
    state.take_over()
    teleop.stop()  # harmless, and leaves the state alone
    assert out.getvalue().count("\n") == 1
    assert state.presses == 0 and state.engaged


# -- a child process on a pty --------------------------------------------------------------------


def test_demo_prints_commands_for_all_nine_keys(spawn):
    child = spawn("-m", "twinnav.human.terminal")
    child.wait_raw()
    child.send(b"flrwazdb")
    child.read_until(r"key b -> ")
    child.send(b"s")
    out = child.read_until(r"key s -> ")
    got = {m[0]: (float(m[1]), float(m[2])) for m in KEY_LINE.findall(out)}
    assert got == {k: (c.v, c.omega) for k, c in KEYMAP.items()}
    # REP 103 on screen: l turns left (omega > 0), w is forward-right (omega < 0)
    assert got["l"][1] > 0 and got["r"][1] < 0 and got["w"] == (0.5, -0.5)
    child.send(b"w")
    child.read_until(r"driver human .*\s+human command: v=\+0\.50 m/s  omega=-0\.50 rad/s  \(w ")
    child.read_until(r"no key: zero", timeout=3.0)  # 0.5 s later, nothing held
    child.send(b"q")
    assert child.finish() == 0, child.out
    assert "teleop ended (quit)" in child.out
    assert termios.tcgetattr(child.slave) == child.before


def test_demo_ctrl_c_restores_and_exits_130(spawn):
    child = spawn("-m", "twinnav.human.terminal")
    child.wait_raw()
    child.send(b"f\x03")
    assert child.finish() == 130, child.out
    assert "teleop ended (interrupt)" in child.out and "Traceback" not in child.out
    assert termios.tcgetattr(child.slave) == child.before


def test_ctrl_c_reaches_the_main_thread(spawn):
    child = spawn("-c", TWIN, "wait")
    child.wait_raw()
    child.send(b"\x03")
    assert child.finish() == 130, child.out
    assert "MAIN GOT KeyboardInterrupt" in child.out
    assert termios.tcgetattr(child.slave) == child.before


def test_q_ends_teleop_and_hands_back(spawn):
    child = spawn("-c", TWIN, "wait")
    child.wait_raw()
    child.send(b"a")
    child.read_until("key a -> ")
    child.send(b"Q")
    assert child.finish() == 0, child.out
    assert "ENDED quit False" in child.out
    assert termios.tcgetattr(child.slave) == child.before


def test_exception_in_the_with_block_restores(spawn):
    child = spawn("-c", TWIN, "raise")
    child.wait_raw()
    child.send(b"d")
    assert child.finish() == 1, child.out
    assert "RuntimeError: twin crashed" in child.out
    assert termios.tcgetattr(child.slave) == child.before


def test_crash_without_cleanup_restores_at_exit(spawn):
    child = spawn("-c", TWIN, "no-with")
    child.wait_raw()
    child.send(b"b")
    assert child.finish() == 1, child.out
    assert "RuntimeError: twin crashed without cleanup" in child.out
    assert termios.tcgetattr(child.slave) == child.before


def test_exit_without_stop_restores_via_atexit(spawn):
    child = spawn("-c", TWIN, "exit")
    child.wait_raw()
    child.send(b"f")
    assert child.finish() == 3, child.out
    assert termios.tcgetattr(child.slave) == child.before


def test_reader_thread_crash_restores_and_ends(spawn):
    child = spawn("-c", TWIN, "reader-crash")
    child.wait_raw()
    child.send(b"f")
    assert child.finish() == 0, child.out
    assert "RuntimeError: reader crashed" in child.out  # the thread's traceback
    assert "ENDED error False" in child.out
    assert termios.tcgetattr(child.slave) == child.before


def test_demo_without_a_tty_says_so():
    proc = subprocess.run(
        [sys.executable, "-m", "twinnav.human.terminal"],
        stdin=subprocess.DEVNULL,
        capture_output=True,
        text=True,
        timeout=10,
    )
    assert proc.returncode == 1
    assert proc.stdout.count("\n") == 1 and "not a terminal" in proc.stdout
    assert proc.stderr == ""
