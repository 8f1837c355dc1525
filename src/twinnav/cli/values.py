"""Argparse ``type=`` helpers: every command-line value checked while parsing, before any work.

Each helper turns the option's text into a value or raises ``argparse.ArgumentTypeError`` with a
short reason; the parser prints it as one line naming the option, exit code 2. The bounds are the
ones docs/LIMITS.md lists.
"""

from __future__ import annotations

import argparse
import math
import socket
from collections.abc import Callable

MAX_SEED = 2**63 - 1  # numpy and torch seeds are 64-bit
MAX_ENVS = 256  # worlds stepped in parallel: memory and one process's cores
MAX_SIM_STEPS = 100_000  # `sim --steps`: 10^4 s of robot time
MAX_EPISODES = 10_000_000  # training episodes
MAX_EVAL_EPISODES = 10_000  # evaluation episodes per scenario
MAX_SEEDS = 100  # `reproduce --seeds`
MAX_UTD = 100.0  # gradient updates per env step
MAX_SECONDS = 7 * 24 * 3600.0  # [s] a week: any time budget
MAX_RATE_HZ = 1000.0  # robot-sim loop rate
MIN_DOMAIN_ID, MAX_DOMAIN_ID = 0, 232  # ROS 2 / DDS domain ids
MIN_PORT, MAX_PORT = 1, 65535


def _whole(text: str) -> int:
    try:
        return int(str(text).strip())
    except ValueError:
        shown = text if len(str(text)) <= 40 else f"{str(text)[:40]}..."
        raise argparse.ArgumentTypeError(f"expected a whole number, got {shown!r}") from None


def _real(text: str) -> float:
    try:
        value = float(str(text).strip())
    except (ValueError, OverflowError):
        shown = text if len(str(text)) <= 40 else f"{str(text)[:40]}..."
        raise argparse.ArgumentTypeError(f"expected a number, got {shown!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def whole(lo: int, hi: int, what: str = "") -> Callable[[str], int]:
    """A whole number in ``[lo, hi]`` (Python ints: no overflow however many digits)."""

    def parse(text: str) -> int:
        value = _whole(text)
        if not lo <= value <= hi:
            shown = str(value) if len(str(value)) <= 24 else f"a {len(str(value))}-digit number"
            extra = f" ({what})" if what else ""
            raise argparse.ArgumentTypeError(f"must be in [{lo}, {hi}]{extra}, got {shown}")
        return value

    parse.__name__ = "whole number"
    return parse


def real(lo: float, hi: float, *, lo_open: bool = True) -> Callable[[str], float]:
    """A finite number in ``(lo, hi]`` (or ``[lo, hi]`` with ``lo_open=False``)."""

    def parse(text: str) -> float:
        value = _real(text)
        low_ok = value > lo if lo_open else value >= lo
        if not (low_ok and value <= hi):
            bracket = "(" if lo_open else "["
            raise argparse.ArgumentTypeError(f"must be in {bracket}{lo:g}, {hi:g}], got {value:g}")
        return value

    parse.__name__ = "number"
    return parse


seed = whole(0, MAX_SEED, "a 64-bit seed")
port = whole(MIN_PORT, MAX_PORT, "a TCP port")
domain_id = whole(MIN_DOMAIN_ID, MAX_DOMAIN_ID, "a ROS 2 domain id")
envs = whole(1, MAX_ENVS)
sim_steps = whole(1, MAX_SIM_STEPS)
episodes = whole(1, MAX_EPISODES)
eval_episodes = whole(1, MAX_EVAL_EPISODES)
eval_every = whole(0, MAX_EPISODES)
seeds = whole(1, MAX_SEEDS)
workers = whole(1, 256, "a worker count")
retries = whole(0, 10, "a retry count")
seconds = real(0.0, MAX_SECONDS)
minutes = real(0.0, MAX_SECONDS / 60)
utd = real(0.0, MAX_UTD)
success_rate = real(0.0, 1.0)
rate_hz = real(0.0, MAX_RATE_HZ)


def interface(text: str) -> str:
    """The name of a network interface of this machine."""
    names = sorted(name for _, name in socket.if_nameindex())
    if text not in names:
        raise argparse.ArgumentTypeError(
            f"no network interface {text!r} on this machine (there are: {', '.join(names)})"
        )
    return text


def text(value: str) -> str:
    """A non-empty string without control characters (names, hosts, paths)."""
    if not value.strip() or any(ord(c) < 32 for c in value) or "\x00" in value:
        raise argparse.ArgumentTypeError(f"expected a non-empty name, got {value!r}")
    return value
