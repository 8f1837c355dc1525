"""Keyboard teleop in a terminal: the nine keys of the paper, read one at a time.

:class:`TerminalTeleop` puts the terminal into raw mode (as ROS's teleop_twist_keyboard does),
reads keys with ``select`` on a background thread (or from a :meth:`~TerminalTeleop.poll` the
caller drives) and hands each one to a :class:`~twinnav.human.teleop.TeleopState`. It prints the
key help once and keeps two status lines -- mode, retraining episode, who drives; the current
command -- redrawn whenever something changes (a key, the twin's ``notify``, a key timing out).

Raw mode here is ``tty.setraw`` minus one thing: output post-processing stays on, so other
threads' prints keep their line breaks. Signals from the keyboard are off, so Ctrl-C arrives as a
key: it ends teleop, restores the terminal, then raises ``KeyboardInterrupt`` in the main thread
(by sending it SIGINT, so the main thread's own SIGINT handler decides). ``q`` (or Ctrl-D) ends
teleop quietly. The terminal settings are restored on every way out: ``q``, Ctrl-C,
:meth:`~TerminalTeleop.stop`, leaving the ``with`` block on an exception, an uncaught exception
(a ``sys.excepthook`` wrapper ends teleop before the traceback prints), a crash of the reader
thread (``try/finally``) and interpreter exit (``atexit``). Ending teleop also hands control back
to the agent, since nobody is left at the keyboard.

Ctrl-C can come as soon as :meth:`~TerminalTeleop.start` has switched the terminal to raw mode,
so a ``KeyboardInterrupt`` may surface inside ``start()`` itself; the terminal is restored by
then. While teleop runs, print through :meth:`~TerminalTeleop.log`: it puts the line above the
status lines, where a plain ``print`` would land at the end of the status.

When standard input is not a terminal, :meth:`~TerminalTeleop.start` prints one line saying so
and does nothing else.

Try it: ``python -m twinnav.human.terminal`` (options: ``--help``).
"""

from __future__ import annotations

import argparse
import atexit
import os
import select
import shutil
import signal
import sys
import termios
import threading
from collections.abc import Mapping, Sequence
from typing import IO, Any

from twinnav.human.keys import KeyCommand, key_table, lookup
from twinnav.human.teleop import (
    HAND_BACK_HINT,
    KEY_TIMEOUT,
    STATUS_DRIVER,
    STATUS_EPISODE,
    STATUS_MODE,
    TeleopSnapshot,
    TeleopState,
)

CTRL_C = "\x03"
CTRL_D = "\x04"
QUIT_KEYS = frozenset({"q", "Q", CTRL_D})
POLL_INTERVAL = 0.05  # [s] reader wake-up period: how fast stop() and key timeouts are seen

_ESC = 0x1B


class KeyDecoder:
    """Bytes from a raw terminal -> single-character keys.

    Escape sequences (arrow and function keys, Alt+key) are swallowed whole, so that the ``D`` of
    left-arrow (``ESC [ D``) never reads as the ``d`` key. Non-ASCII bytes are dropped. The
    decoder keeps state, so a sequence split across two reads is still recognised.
    """

    def __init__(self) -> None:
        self._state = "text"  # "text" | "esc" (after ESC) | "csi" (after ESC [) | "ss3" (ESC O)

    def feed(self, data: bytes) -> list[str]:
        keys: list[str] = []
        for byte in data:
            if self._state == "esc":
                if byte == ord("["):
                    self._state = "csi"
                elif byte == ord("O"):
                    self._state = "ss3"
                elif byte == _ESC:
                    pass  # ESC ESC: still in an escape
                else:
                    self._state = "text"  # Alt+key: drop the key
            elif self._state == "csi":
                if 0x40 <= byte <= 0x7E:  # the final byte ends a CSI sequence
                    self._state = "text"
            elif self._state == "ss3":
                self._state = "text"  # ESC O x: one more byte
            elif byte == _ESC:
                self._state = "esc"
            elif byte < 0x80:
                keys.append(chr(byte))
        return keys

    def reset(self) -> None:
        self._state = "text"


def _raw_attrs(attrs: list[Any]) -> list[Any]:
    """``attrs`` (from ``tcgetattr``) changed to raw input, one byte at a time, no echo."""
    new = list(attrs)
    new[6] = list(attrs[6])
    new[0] &= ~(termios.BRKINT | termios.ICRNL | termios.INPCK | termios.ISTRIP | termios.IXON)
    new[3] &= ~(termios.ECHO | termios.ICANON | termios.IEXTEN | termios.ISIG)
    new[6][termios.VMIN] = 1
    new[6][termios.VTIME] = 0
    return new


def _fmt_twist(v: float, omega: float) -> str:
    return f"v={v:+.2f} m/s, omega={omega:+.2f} rad/s"


def help_text(keys: Mapping[str, KeyCommand], timeout: float = KEY_TIMEOUT) -> str:
    """The key help: each key, what it does, and its velocities (REP 103 signs)."""
    lines = [
        "twinnav teleop -- drive the robot as the human expert",
        "",
        "  key  action             v [m/s]  omega [rad/s]   (omega > 0 turns left)",
    ]
    for cmd in keys.values():
        note = "  -> agent drives again" if cmd.hand_back else ""
        lines.append(f"   {cmd.key}   {cmd.meaning:<17}  {cmd.v:+5.2f}    {cmd.omega:+5.2f}{note}")
    lines += [
        "",
        f"  Hold a key to keep driving; after {timeout:.1f} s without a key the command is zero.",
        "  Any moving key takes over from the agent; s hands control back.",
        "  q or Ctrl-C: quit teleop.",
        "",
    ]
    return "\n".join(lines)


def status_text(snap: TeleopSnapshot) -> str:
    """The status, two lines: mode, retraining episode, who drives; then the human's command."""
    status = snap.status
    driver = status.get(STATUS_DRIVER) or ("human" if snap.engaged else "agent")
    head = [f"mode {status.get(STATUS_MODE, '-')}"]
    if status.get(STATUS_EPISODE) is not None:
        head.append(f"episode {status[STATUS_EPISODE]}")
    head += [f"driver {driver}", f"human steps {snap.human_steps}"]
    if not snap.enabled:
        cmd = "keys OFF: a human may drive only while retraining"
    elif snap.command is None:
        cmd = "none, the agent drives (a moving key takes over)"
    else:
        v, omega = snap.command
        key = snap.last_key
        what = f"{key.key} {key.meaning}" if (v, omega) != (0.0, 0.0) and key else "no key: zero"
        cmd = f"v={v:+.2f} m/s  omega={omega:+.2f} rad/s  ({what})"
    if snap.can_hand_back and snap.enabled:
        cmd += f" -- {HAND_BACK_HINT}"
    return " | ".join(head) + "\nhuman command: " + cmd


class TerminalTeleop:
    """Reads the nine keys from a terminal into a :class:`TeleopState`.

    Use as a context manager (``with TerminalTeleop(state) as t: ...``) or with
    :meth:`start`/:meth:`stop`. ``start(thread=False)`` enters raw mode without a thread; then
    call :meth:`poll` yourself.
    """

    def __init__(
        self,
        state: TeleopState,
        stream_in: IO[Any] | None = None,
        stream_out: IO[str] | None = None,
        *,
        verbose: bool = False,
        poll_interval: float = POLL_INTERVAL,
    ) -> None:
        """``stream_in``/``stream_out`` default to ``sys.stdin``/``sys.stdout`` at call time;
        ``verbose`` prints a line per new key with the command it became; ``poll_interval`` [s]
        is how often the reader thread wakes when no key comes."""
        self.state = state
        self._in = sys.stdin if stream_in is None else stream_in
        self._out = sys.stdout if stream_out is None else stream_out
        self._verbose = verbose
        self._poll_interval = float(poll_interval)
        self._decoder = KeyDecoder()
        self._io_lock = threading.RLock()  # one writer at a time; guards start/end too
        self._fd: int | None = None
        self._saved: list[Any] | None = None  # terminal attributes to restore
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._ended = threading.Event()
        self._end_reason: str | None = None
        self._unsubscribe: Any = None
        self._drawn = ""  # the status lines on screen now
        self._out_tty = _isatty(self._out)
        self._logged: tuple[str, float] | None = None  # (key, time) of the last logged key
        self._prev_excepthook = sys.excepthook

    # -- life cycle ----------------------------------------------------------------------------

    @property
    def is_tty(self) -> bool:
        """Is the input stream a terminal (so that teleop can run)?"""
        return _isatty(self._in)

    @property
    def running(self) -> bool:
        """In raw mode and reading keys."""
        return self._saved is not None and self._end_reason is None

    @property
    def end_reason(self) -> str | None:
        """Why teleop ended: ``"quit"``, ``"interrupt"``, ``"stopped"``, ``"eof"``,
        ``"error"``, or ``"no tty"`` (it never ran); ``None`` while running or before start."""
        return self._end_reason

    def start(self, thread: bool = True) -> bool:
        """Enter raw mode, print the help, start reading (on a daemon thread if ``thread``).

        Returns False, after printing one line, when the input is not a terminal.
        """
        with self._io_lock:
            if self._saved is not None or self._end_reason is not None:
                return self.running
            if not self.is_tty:
                self._write("twinnav teleop: stdin is not a terminal; keyboard teleop is off.\n")
                self._end_reason = "no tty"
                self._ended.set()
                return False
            fd = self._in.fileno()
            saved = termios.tcgetattr(fd)
            atexit.register(self._restore_terminal)
            self._fd, self._saved = fd, saved
            termios.tcsetattr(fd, termios.TCSADRAIN, _raw_attrs(saved))
            self._prev_excepthook = sys.excepthook
            sys.excepthook = self._excepthook
            self._write(help_text(self.state.keys, self.state.timeout) + "\n")
            self._unsubscribe = self.state.subscribe(self.redraw)
            self.redraw()
        if thread:
            self._thread = threading.Thread(target=self._run, name="terminal-teleop", daemon=True)
            self._thread.start()
        return True

    def stop(self) -> None:
        """End teleop (if running), join the reader thread, restore the terminal."""
        self._stop.set()
        t = self._thread
        if t is not None and t is not threading.current_thread():
            t.join(timeout=2.0)
        self._end("stopped")

    def wait(self, timeout: float | None = None) -> bool:
        """Block until teleop ends (``q``, Ctrl-C, :meth:`stop`); True if it has."""
        return self._ended.wait(timeout)

    def __enter__(self) -> TerminalTeleop:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    # -- reading -------------------------------------------------------------------------------

    def poll(self, timeout: float = 0.0) -> list[KeyCommand]:
        """Read the keys waiting (up to ``timeout`` [s] for the first) and apply them.

        Returns the commands accepted. Ctrl-C ends teleop and raises ``KeyboardInterrupt`` here
        when called on the main thread (from the reader thread, the main thread gets SIGINT).
        """
        if not self.running or self._fd is None:
            return []
        accepted: list[KeyCommand] = []
        try:
            ready, _, _ = select.select([self._fd], [], [], max(0.0, timeout))
            data = os.read(self._fd, 64) if ready else None
        except (OSError, ValueError):  # the terminal went away under us
            self._end("eof")
            return accepted
        if data == b"":
            self._end("eof")
            return accepted
        for key in self._decoder.feed(data or b""):
            if key == CTRL_C:
                self._end("interrupt", interrupt=True)  # raises KeyboardInterrupt on main
                return accepted
            if key in QUIT_KEYS:
                self._end("quit")
                return accepted
            cmd = self.state.press(key)
            if cmd is not None:
                accepted.append(cmd)
                self._log_key(cmd)
            elif lookup(key, self.state.keys) is not None and self._verbose and self.running:
                self.log(f"key {key.lower()} ignored: human input is off (only while retraining)")
        self.redraw()  # catches the key timeout too, once per poll
        return accepted

    def _run(self) -> None:
        try:
            while not self._stop.is_set() and self.running:
                self.poll(self._poll_interval)
        except BaseException:
            self._end("error")
            raise
        finally:
            self._end("stopped")

    # -- ending --------------------------------------------------------------------------------

    def _end(self, reason: str, interrupt: bool = False) -> None:
        """End teleop once: restore the terminal, hand back, then (Ctrl-C) interrupt main."""
        with self._io_lock:
            if self._end_reason is not None:
                return
            self._end_reason = reason
            if self._unsubscribe is not None:
                self._unsubscribe()
                self._unsubscribe = None
            was_running = self._restore_terminal()
            atexit.unregister(self._restore_terminal)
            if sys.excepthook == self._excepthook:
                sys.excepthook = self._prev_excepthook
            if was_running:
                self._clear_status()
                self._write(f"teleop ended ({reason}); control is back with the agent\n")
        if was_running:
            self.state.hand_back()
        main = threading.main_thread()
        on_main = threading.current_thread() is main
        if interrupt and not on_main and main.is_alive() and main.ident is not None:
            # Signal before waking wait(): the main thread sees KeyboardInterrupt first.
            signal.pthread_kill(main.ident, signal.SIGINT)
        self._ended.set()
        if interrupt and on_main:
            raise KeyboardInterrupt

    def _excepthook(self, kind: type[BaseException], value: BaseException, tb: Any) -> None:
        """An uncaught exception: end teleop first, so the traceback prints on a sane terminal."""
        self._end("interrupt" if issubclass(kind, KeyboardInterrupt) else "error")
        self._prev_excepthook(kind, value, tb)

    def _restore_terminal(self) -> bool:
        """Put the saved terminal attributes back; True if there were any."""
        with self._io_lock:
            fd, saved = self._fd, self._saved
            self._saved = None
            if fd is None or saved is None:
                return False
            try:
                termios.tcsetattr(fd, termios.TCSADRAIN, saved)
            except (termios.error, OSError, ValueError):
                pass  # the terminal is gone; nothing left to restore
            return True

    # -- drawing -------------------------------------------------------------------------------

    def redraw(self) -> None:
        """Redraw the status lines if their text changed (safe from any thread)."""
        with self._io_lock:
            if not self.running:
                return
            text = status_text(self.state.snapshot())
            if text == self._drawn:
                return
            if self._out_tty:
                width = max(20, shutil.get_terminal_size((100, 24)).columns - 1)  # never wrap
                self._clear_status()
                self._write("\n".join(line[:width] for line in text.split("\n")))
            else:
                self._write(text + "\n")
            self._drawn = text

    def log(self, line: str) -> None:
        """Print ``line`` above the status lines."""
        with self._io_lock:
            self._clear_status()
            self._write(line + "\n")
            if self.running:
                self.redraw()

    def _clear_status(self) -> None:
        """Erase the status lines; the cursor ends at the start of the first one."""
        if self._drawn and self._out_tty:
            self._write("\r\x1b[2K" + "\x1b[1A\x1b[2K" * self._drawn.count("\n"))
        self._drawn = ""

    def _log_key(self, cmd: KeyCommand) -> None:
        if not self._verbose:
            return
        now = self.state.clock()
        last = self._logged
        self._logged = (cmd.key, now)
        if last is not None and last[0] == cmd.key and now - last[1] < self.state.timeout:
            return  # the same key held down: logged once
        what = "stop human input; the agent drives" if cmd.hand_back else cmd.meaning
        with self._io_lock:
            if self.running:  # ended meanwhile (say, by a crash): the screen is not ours
                self.log(f"key {cmd.key} -> {_fmt_twist(cmd.v, cmd.omega)} ({what})")

    def _write(self, text: str) -> None:
        try:
            self._out.write(text)
            self._out.flush()
        except (OSError, ValueError):
            pass  # output closed: keep reading keys regardless


def _isatty(stream: Any) -> bool:
    try:
        return bool(stream is not None and stream.isatty())
    except (AttributeError, OSError, ValueError):
        return False


# -- demo ----------------------------------------------------------------------------------------


def main(argv: Sequence[str] | None = None) -> int:
    """Try the keys: a stand-in twin asks for the human's command ten times a second."""
    parser = argparse.ArgumentParser(
        prog="python -m twinnav.human.terminal",
        description="Keyboard teleop demo: shows each key turned into (v, omega).",
    )
    parser.add_argument("--linear", type=float, default=0.5, help="speed of moving keys [m/s]")
    parser.add_argument("--angular", type=float, default=0.5, help="turn rate of keys [rad/s]")
    parser.add_argument("--timeout", type=float, default=KEY_TIMEOUT, help="key timeout [s]")
    parser.add_argument("--rate", type=float, default=10.0, help="control rate [Hz]")
    args = parser.parse_args(argv)

    state = TeleopState(key_table(args.linear, args.angular), timeout=args.timeout)
    teleop = TerminalTeleop(state, verbose=True)
    try:  # Ctrl-C may come as soon as raw mode is on, even inside start()
        if not teleop.start():
            return 1
        while not teleop.wait(1.0 / args.rate):
            cmd = state.command()  # one control step of the stand-in twin
            driver = "agent" if cmd is None else "human"
            state.notify({STATUS_MODE: "demo", STATUS_EPISODE: 1, STATUS_DRIVER: driver})
    except KeyboardInterrupt:
        return 130
    finally:
        teleop.stop()
    # Ctrl-C ended teleop but its signal had not reached this thread yet (a loaded machine)
    return 130 if teleop.end_reason == "interrupt" else 0


if __name__ == "__main__":
    sys.exit(main())
