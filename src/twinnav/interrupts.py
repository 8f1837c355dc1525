"""Sections of the main thread that a stop signal must not cut in two.

The CLI turns SIGINT, SIGTERM and SIGHUP into ``KeyboardInterrupt`` in the main thread, which
Python raises between any two bytecodes: inside a half-written MCAP record, say. Code that must
finish what it started wraps it in :func:`deferred`; a stop that arrives meanwhile is raised as
soon as the outermost such section ends. Other threads are never interrupted, so their sections
need no deferring.
"""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

_depth = 0  # nesting of deferred sections in the main thread
_pending: str | None = None  # the stop that arrived inside one


@contextlib.contextmanager
def deferred() -> Iterator[None]:
    """Hold back a stop signal until the block is done (main thread; elsewhere a no-op)."""
    global _depth, _pending
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0 and _pending is not None:
            name, _pending = _pending, None
            raise KeyboardInterrupt(name)


def interrupt_now(name: str) -> bool:
    """Called by a signal handler: True to raise at once, False when held back for a section."""
    global _pending
    if _depth > 0:
        _pending = name
        return False
    return True
