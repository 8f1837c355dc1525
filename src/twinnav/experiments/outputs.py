"""Output paths checked before any work: a file option names a writable file, a report folder
holds no earlier report unless the user asked to overwrite it.

Every problem is a ``UserError`` naming the option, the path and what is wrong (one line).
"""

from __future__ import annotations

import os
from pathlib import Path

from twinnav.errors import UserError


def check_output_file(path: str | Path | None, option: str) -> None:
    """``path`` (given to ``option``) can be written: not a folder, its folder exists and is
    writable, and an existing file there may be replaced. ``None`` passes."""
    if path is None:
        return
    p = Path(path)
    if p.is_dir():
        raise UserError(f"{option} {p}: is a folder; give a file name")
    parent = p.parent
    if not parent.exists():
        raise UserError(f"{option} {p}: folder {parent} does not exist")
    if not parent.is_dir():
        raise UserError(f"{option} {p}: {parent} is not a folder")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise UserError(f"{option} {p}: cannot write in folder {parent}")
    if p.exists() and not os.access(p, os.W_OK):
        raise UserError(f"{option} {p}: the file is not writable")


def check_report_folder(
    folder: str | Path, reports: tuple[str, ...], force: bool, option: str = "--out"
) -> Path:
    """``folder`` can take a new report: a folder or nothing yet, writable, and holding none of
    ``reports`` (file names) unless ``force``. Returns the folder as a ``Path``."""
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise UserError(f"{option} {out}: is a file, not a folder")
    existing = [name for name in reports if (out / name).exists()]
    if existing and not force:
        raise UserError(
            f"{option} {out}: already holds a report ({', '.join(existing)}); "
            "pass --force to overwrite it, or choose another folder"
        )
    base = out
    while not base.exists():  # the nearest folder that exists must let us create the rest
        base = base.parent
    if not base.is_dir():
        raise UserError(f"{option} {out}: {base} is a file, not a folder")
    if not os.access(base, os.W_OK | os.X_OK):
        raise UserError(f"{option} {out}: cannot write in folder {base}")
    return out
