"""The ``twinnav`` command line: thin over the library, one sub-command per job.

Every value is checked while parsing (:mod:`.values`) and every file, folder, port and profile
before the work starts (:mod:`.checks`). Every user error ends with one line on stderr naming
what and where, and exit code 2; never a traceback. SIGTERM and SIGHUP stop a command as Ctrl-C
does (:mod:`.signals`). Exit codes: docs/LIMITS.md.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
from collections.abc import Callable

from twinnav.cli.parsers import add_commands
from twinnav.cli.signals import StopRequest, stop_on_signals
from twinnav.errors import EXIT_USER_ERROR, TwinnavError, UserError

__all__ = ["EXIT_USER_ERROR", "UserError", "build_parser", "main", "run_guarded"]


class OneLineParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line on stderr (the usage is in ``--help``)."""

    def error(self, message: str):
        text = " ".join(message.split())
        where = self.prog.removeprefix("twinnav").strip()
        prefix = f"twinnav: error: {where}: " if where else "twinnav: error: "
        self.exit(EXIT_USER_ERROR, f"{prefix}{text} (see --help)\n")


def build_parser() -> argparse.ArgumentParser:
    """The ``twinnav`` parser with every sub-command (:mod:`twinnav.cli.parsers`)."""
    p = OneLineParser(
        prog="twinnav",
        description=(
            "Robot navigation learned by TD3 and deployed through a self-improving digital twin "
            "with human-assisted retraining."
        ),
    )
    add_commands(p)
    return p


def _command(spec: str) -> Callable:
    module, _, name = spec.partition(":")
    return getattr(importlib.import_module(module), name)


def main(argv: list[str] | None = None) -> int:
    """Parse ``argv`` (default ``sys.argv[1:]``), run the command; the exit code."""
    # One OpenMP thread per process unless the user says otherwise: the simulator, the control
    # loop and the network updates share a small machine's cores, and spinning OpenMP workers
    # slowed training 50-fold when another process held a core (docs/PERFORMANCE.md).
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help (0) or a bad value (2, one line already printed)
        return e.code if isinstance(e.code, int) else EXIT_USER_ERROR
    if not getattr(args, "run", None):
        parser.print_help()
        return 0
    return run_guarded(lambda a: _command(a.run)(a), args)


def run_guarded(func: Callable, args) -> int:
    """Run a command; user errors become one line on stderr and exit code 2.

    Ctrl-C, SIGTERM and SIGHUP end it through ``KeyboardInterrupt`` with 128 + the signal.
    """
    stop = StopRequest()
    try:
        with stop_on_signals() as stop:
            code = int(func(args) or 0)
    except TwinnavError as e:
        print(f"twinnav: error: {e}", file=sys.stderr)
        return EXIT_USER_ERROR
    except KeyboardInterrupt:
        print(f"twinnav: stopped ({stop.name})", file=sys.stderr)
        return stop.exit_code
    if code == 130 and stop.exit_code != 130:  # a command that caught the interrupt itself
        return stop.exit_code
    return code
