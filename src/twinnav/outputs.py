"""Output paths checked before any work: a file option names a file that can be written, a
folder option a folder that can be made, and a report folder holds no earlier report unless the
user asked to overwrite it. Each problem is a :class:`~twinnav.errors.UserError` naming the
option, the path and what is wrong; nothing here creates a file or a folder.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

from twinnav.errors import UserError


def _probe_folder(folder: Path, option: str, shown: str) -> None:
    """Refuse unless a file can be created in the existing ``folder`` (a real probe)."""
    try:
        with tempfile.TemporaryFile(dir=folder, prefix=".twinnav-probe-"):
            pass
    except OSError as e:
        reason = e.strerror or str(e)
        raise UserError(f"{option} {shown}: cannot write in {folder}: {reason}") from None


def check_output_file(path: str | None, option: str) -> None:
    """``path`` can be written as a file: not a folder, its folder exists and is writable."""
    if path is None:
        return
    p = Path(path)
    if path.endswith(("/", os.sep)) or p.is_dir():
        raise UserError(f"{option} {path}: names a folder; give a file name")
    parent = p.parent
    if not parent.exists():
        raise UserError(f"{option} {path}: folder {parent} does not exist")
    if not parent.is_dir():
        raise UserError(f"{option} {path}: {parent} is not a folder")
    if p.exists() and not os.access(p, os.W_OK) and os.geteuid() != 0:
        raise UserError(f"{option} {path}: the file is not writable")
    _probe_folder(parent, option, path)


def check_output_folder(path: str | None, option: str) -> None:
    """``path`` is a folder or can become one: no file in the way, the nearest folder writable."""
    if path is None:
        return
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise UserError(f"{option} {path}: names a file, not a folder")
    existing = p
    while not existing.exists():
        if existing.parent == existing:
            break
        existing = existing.parent
    if existing.exists() and not existing.is_dir():
        raise UserError(f"{option} {path}: {existing} is a file, not a folder")
    _probe_folder(existing, option, path)


def check_report_folder(
    folder: str | Path, reports: tuple[str, ...], force: bool, option: str = "--out"
) -> Path:
    """``folder`` can take a new report: a folder or nothing yet, writable, and holding none of
    ``reports`` (file names) unless ``force``. Returns the folder as a ``Path``."""
    check_output_folder(str(folder), option)
    out = Path(folder)
    existing = [name for name in reports if (out / name).exists()]
    if existing and not force:
        raise UserError(
            f"{option} {out}: already holds a report ({', '.join(existing)}); "
            "pass --force to overwrite it, or choose another folder"
        )
    return out
