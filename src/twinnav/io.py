"""Atomic file writes (a temp file in the same folder, flushed to disk, then renamed over) and
strict JSON: every JSON file twinnav writes is RFC 8259 JSON, NaN and infinities become null.

A written file gets the mode a plain ``open`` would give it (0o666 less the process umask), not
the 0o600 of the temp file.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import tempfile
from pathlib import Path


def _umask() -> int:
    """The process umask, read from /proc where it can be (setting it to read it is racy)."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_write(path: str | Path, mode: str = "wb"):
    """Open a temp file beside ``path``; on success it replaces ``path`` in one rename.

    On an exception the temp file is removed and ``path`` is left as it was.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, mode) as f:
            yield f
            f.flush()
            os.fsync(f.fileno())
            os.chmod(f.fileno(), 0o666 & ~_umask())
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise


def to_strict_json(data):
    """A copy of ``data`` that strict JSON can hold: NaN, +inf and -inf (Python or numpy floats)
    become None (null), numpy scalars and arrays become Python numbers and lists, tuples lists.

    A value that is not a number (e.g. ``max_pose_error_m`` of a mission with no pose) thus reads
    as null in every JSON reader instead of the non-standard ``NaN`` that Python writes by default.
    """
    if isinstance(data, dict):
        return {k: to_strict_json(v) for k, v in data.items()}
    if isinstance(data, list | tuple):
        return [to_strict_json(v) for v in data]
    if hasattr(data, "tolist") and hasattr(data, "dtype"):  # numpy array or scalar, no import
        return to_strict_json(data.tolist())
    if isinstance(data, float) and not math.isfinite(data):
        return None
    return data


def dumps_strict(data, **kwargs) -> str:
    """``json.dumps`` of :func:`to_strict_json` (``data``) with ``allow_nan=False``."""
    return json.dumps(to_strict_json(data), allow_nan=False, **kwargs)


def write_json(path: str | Path, data) -> None:
    """Write ``data`` as indented strict JSON (NaN and infinities as null), atomically."""
    text = dumps_strict(data, indent=2, sort_keys=False)
    with atomic_write(path, "w") as f:
        f.write(text + "\n")


def write_text(path: str | Path, text: str) -> None:
    with atomic_write(path, "w") as f:
        f.write(text)
