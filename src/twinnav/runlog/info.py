"""What a run log holds, and repairing a cut one: the work behind ``twinnav log info|repair``.

``describe`` reads a file's summary when it has one (a run that ended, was stopped with Ctrl-C or
SIGTERM) and otherwise reads it front to back up to the last whole record (a run killed with
SIGKILL, or still running); ``format_description`` says it in a few lines. ``repair_file`` writes
what is readable as a new complete file with summary and footer (``reader.repair_log``), beside
the original unless told where, never over a file unless told to. ``LAYOUT`` is the shipped
Foxglove layout; ``copy_layout`` puts a copy where a user wants it.
"""

from __future__ import annotations

import datetime
import os
import stat
from collections import Counter
from pathlib import Path
from typing import Any

from mcap.exceptions import McapError
from mcap.reader import make_reader

from twinnav.errors import UserError
from twinnav.io import atomic_write
from twinnav.runlog.reader import complete_length, read_raw, repair_log

REPAIRED_SUFFIX = ".repaired.mcap"
# The shipped Foxglove layout (docs/FOXGLOVE.md): 3D view, mode, clearance, retraining, events.
LAYOUT = Path(__file__).with_name("foxglove-layout.json")


def _open_log(path: str | os.PathLike[str]):
    """``path`` opened for reading, or a one-line ``UserError`` naming it and the problem."""
    p = Path(path)
    if not p.exists():
        raise UserError(f"{p}: no such file")
    if not p.is_file():
        raise UserError(f"{p}: not a file")
    try:
        return open(p, "rb")
    except OSError as error:
        raise UserError(f"{p}: cannot be read ({error.strerror})") from error


def describe(path: str | os.PathLike[str]) -> dict[str, Any]:
    """Size, completeness, chunks, time range and per-topic counts of the MCAP at ``path``.

    Keys: ``path``, ``bytes``, ``complete`` (summary and footer present), ``readable_bytes``
    (whole records from the start), ``chunks``, ``compression`` (sorted names), ``messages``,
    ``start``/``end`` (log times [s], None without messages), ``topics`` ({topic: {"type",
    "messages"}}). ``UserError`` for a missing file or one that is not MCAP.
    """
    with _open_log(path) as stream:
        size = stream.seek(0, os.SEEK_END)
        try:
            readable = complete_length(stream)
        except McapError as error:
            raise UserError(f"{path}: not an MCAP file ({error})") from error
        summary = None
        try:
            stream.seek(0)
            summary = make_reader(stream).get_summary()
        except Exception:  # no footer (a cut file): the probe fails in several ways
            summary = None
    info: dict[str, Any] = {"path": str(path), "bytes": size, "readable_bytes": readable}
    if summary is not None and summary.statistics is not None:
        stats = summary.statistics
        counts = {summary.channels[c].topic: n for c, n in stats.channel_message_counts.items()}
        types = {
            ch.topic: summary.schemas[ch.schema_id].name if ch.schema_id else ""
            for ch in summary.channels.values()
        }
        compression = {c.compression or "none" for c in summary.chunk_indexes}
        info.update(complete=True, chunks=len(summary.chunk_indexes), messages=stats.message_count)
        start, end = stats.message_start_time, stats.message_end_time
    else:
        counts, types, times, chunks = Counter(), {}, [], 0
        for schema, channel, message in read_raw(path):
            counts[channel.topic] += 1
            types[channel.topic] = schema.name if schema is not None else ""
            times.append(message.log_time)
        compression = set()  # only a complete file's index lists its chunks
        info.update(complete=False, chunks=chunks, messages=sum(counts.values()))
        start, end = (min(times), max(times)) if times else (None, None)
    info["compression"] = sorted(compression)
    has = info["messages"] > 0
    info["start"] = start / 1e9 if has else None
    info["end"] = end / 1e9 if has else None
    info["topics"] = {
        topic: {"type": types.get(topic, ""), "messages": counts.get(topic, 0)}
        for topic in sorted(types)
    }
    return info


def _utc(seconds: float) -> str:
    when = datetime.datetime.fromtimestamp(seconds, tz=datetime.UTC)
    return when.isoformat(timespec="milliseconds").replace("+00:00", "Z")


def format_description(info: dict[str, Any]) -> str:
    """``describe``'s result as a few lines of text."""
    size = f"{info['bytes'] / 1024:.1f} KiB"
    if info["complete"]:
        n = info["chunks"]
        kinds = ", ".join(info["compression"]) or "none"
        chunks = f"{n} chunk{'s' if n != 1 else ''} ({kinds})" if n else "unchunked"
        state = f"complete (summary and footer), {chunks}"
    else:
        cut = info["bytes"] - info["readable_bytes"]
        state = (
            f"INCOMPLETE: no summary or footer (a killed run, or one still running); "
            f"{cut} bytes at the end are not a whole record. "
            f"Repair: twinnav log repair {info['path']}"
        )
    lines = [f"{info['path']}: {size}, {state}"]
    if info["start"] is not None:
        span = info["end"] - info["start"]
        lines.append(
            f"  {info['messages']} messages from {_utc(info['start'])} "
            f"to {_utc(info['end'])} ({span:.1f} s)"
        )
    else:
        lines.append("  no messages")
    width = max((len(t) for t in info["topics"]), default=0)
    for topic, t in info["topics"].items():
        lines.append(f"  {topic:{width}s}  {t['messages']:7d}  {t['type']}")
    return "\n".join(lines)


def repaired_name(path: str | os.PathLike[str]) -> Path:
    """Where ``repair_file`` writes by default: ``run.mcap`` -> ``run.repaired.mcap``."""
    p = Path(path)
    stem = p.name[: -len(".mcap")] if p.name.endswith(".mcap") else p.name
    return p.with_name(stem + REPAIRED_SUFFIX)


def repair_file(
    source: str | os.PathLike[str],
    target: str | os.PathLike[str] | None = None,
    *,
    force: bool = False,
) -> tuple[Path, int]:
    """Write what is readable of ``source`` as a complete MCAP; returns (target, messages).

    ``target`` defaults to ``repaired_name(source)``; an existing target is refused unless
    ``force`` (the source itself may be the target: the new file replaces it in one rename).
    ``UserError`` for a missing, unreadable or non-MCAP source or a refused target.
    """
    describe(source)  # the one-line errors for a missing or foreign file
    out = repaired_name(source) if target is None else Path(target)
    same = out.exists() and os.path.samefile(out, source)
    if out.exists() and not force:
        hint = "" if same else " (--force to overwrite)"
        raise UserError(f"{out}: exists{hint}; name another with --out")
    if out.exists() and not out.is_file():
        raise UserError(f"{out}: not a file")
    if not out.parent.is_dir():
        raise UserError(f"{out.parent}: no such folder")
    try:
        copied = repair_log(source, out)
        os.chmod(out, stat.S_IMODE(os.stat(source).st_mode))  # as readable as the original
    except OSError as error:
        raise UserError(f"{out}: cannot be written ({error.strerror})") from error
    return out, copied


def copy_layout(target: str | os.PathLike[str], *, force: bool = False) -> Path:
    """Write the shipped Foxglove layout to ``target`` (refused if it exists, unless ``force``)."""
    out = Path(target)
    if out.exists() and not force:
        raise UserError(f"{out}: exists (--force to overwrite)")
    if not out.parent.is_dir():
        raise UserError(f"{out.parent}: no such folder")
    data = LAYOUT.read_bytes()
    try:
        with atomic_write(out, "wb") as f:
            f.write(data)
        os.chmod(out, 0o644)  # a layout to share, not a private temp file
    except OSError as error:
        raise UserError(f"{out}: cannot be written ({error.strerror})") from error
    return out
