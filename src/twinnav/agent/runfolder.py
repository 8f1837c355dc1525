"""A training run folder: never overwritten by a new run, resumed from its newest valid checkpoint.

* :func:`prepare_run_folder` refuses a folder that already holds a run unless asked to resume
  it, and on ``restart`` moves the old run aside to a timestamped sibling (never deletes it).
* :func:`newest_valid_checkpoint` walks the checkpoints newest first and returns the first that
  loads and whose trainer fields in ``meta.json`` (not covered by the file hashes) are sane, so
  a missing or broken ``latest`` does not throw away an intact older checkpoint.
* :func:`truncate_log` cuts ``metrics.csv`` / ``eval.csv`` back to the checkpoint's episode
  count, so rows written after the checkpoint are not duplicated when the run goes on.
"""

from __future__ import annotations

import csv
import io
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from twinnav.agent.checkpoint import Checkpoint, checkpoint_folders, load_checkpoint
from twinnav.agent.config import TD3Config
from twinnav.envs.config import NavConfig
from twinnav.errors import CheckpointError, UserError
from twinnav.io import write_text

__all__ = [
    "RUN_FILES",
    "holds_run",
    "newest_valid_checkpoint",
    "prepare_run_folder",
    "resume_config",
    "truncate_log",
    "validate_train_meta",
]

RUN_FILES = ("settings.json", "metrics.csv", "eval.csv", "latest", "policy.safetensors")
"""Files whose presence marks a folder as a training run."""


def holds_run(out: Path) -> bool:
    """True if ``out`` holds any trace of a training run (its files or a checkpoint)."""
    if not out.is_dir():
        return False
    return any((out / name).exists() for name in RUN_FILES) or bool(checkpoint_folders(out))


def prepare_run_folder(out: Path, resume: bool, restart: bool) -> Path | None:
    """Check ``out`` before any work; with ``restart``, move an existing run aside.

    Returns the folder the old run was moved to (None if nothing moved). Raises
    :class:`UserError` for a path that is a file, for ``resume`` with ``restart``, and for a
    folder holding a run when neither ``resume`` nor ``restart`` is given.
    """
    if resume and restart:
        raise UserError("--resume and --restart exclude each other: continue the run or start over")
    if out.exists() and not out.is_dir():
        raise UserError(f"--out {out}: is a file, not a run folder; name a folder")
    if not holds_run(out):
        return None
    if restart:
        stamp = time.strftime("%Y%m%d-%H%M%S")
        aside = out.with_name(f"{out.name}.old-{stamp}")
        n = 1
        while aside.exists():
            n += 1
            aside = out.with_name(f"{out.name}.old-{stamp}-{n}")
        try:
            os.rename(out, aside)
        except OSError as exc:
            raise UserError(f"--out {out}: cannot move the old run aside: {exc.strerror}") from None
        return aside
    if not resume:
        raise UserError(
            f"--out {out}: already holds a training run; continue it with --resume, start over "
            f"with --restart (moves the old run aside), or name a new folder"
        )
    return None


def _count(meta: dict, key: str, path: Path) -> int:
    value = meta.get(key)
    if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < 2**62:
        raise CheckpointError(path, f"meta.{key} must be a count >= 0, got {value!r}")
    return value


def validate_train_meta(ck: Checkpoint) -> None:
    """Raise :class:`CheckpointError` (naming meta.json and the key) if the trainer's fields of
    a checkpoint's meta cannot be resumed from: counters, elapsed time, RNG state, nav config."""
    path = ck.path / "meta.json"
    meta = ck.meta
    if not isinstance(meta, dict):
        raise CheckpointError(path, f"meta must be an object, got {type(meta).__name__}")
    steps = _count(meta, "env_steps", path)
    _count(meta, "updates", path)
    episodes = _count(meta, "episodes", path)
    if episodes > steps:
        raise CheckpointError(path, f"meta.episodes {episodes} > meta.env_steps {steps}")
    elapsed = meta.get("elapsed_s", 0.0)
    if (
        isinstance(elapsed, bool)
        or not isinstance(elapsed, int | float)
        or not (math.isfinite(elapsed) and elapsed >= 0)
    ):
        raise CheckpointError(path, f"meta.elapsed_s must be a finite time >= 0, got {elapsed!r}")
    best = meta.get("best_eval")
    if best is not None:
        rate = best.get("success_rate") if isinstance(best, dict) else None
        if isinstance(rate, bool) or not isinstance(rate, int | float) or not 0 <= rate <= 1:
            raise CheckpointError(path, "meta.best_eval must hold a success_rate in [0, 1]")
    if "rng" in meta:
        try:
            np.random.default_rng().bit_generator.state = meta["rng"]
        except (TypeError, ValueError, KeyError, OverflowError):
            raise CheckpointError(path, "meta.rng is not a PCG64 generator state") from None
    if "nav" in meta:
        try:
            nav = NavConfig.from_dict(meta["nav"]) if isinstance(meta["nav"], dict) else None
        except (TypeError, ValueError) as exc:
            raise CheckpointError(path, f"meta.nav: {exc}") from None
        if nav is None:
            raise CheckpointError(path, "meta.nav must be an object of NavConfig fields")
        if nav.obs_dim != ck.agent.obs_dim:
            raise CheckpointError(
                path,
                f"meta.nav gives {nav.obs_dim} observations, the model takes {ck.agent.obs_dim}",
            )


def newest_valid_checkpoint(
    out: Path, accept: Callable[[Checkpoint], None] | None = None, log=print
) -> Checkpoint | None:
    """The newest checkpoint of run folder ``out`` that loads, passes :func:`validate_train_meta`
    and ``accept`` (which raises :class:`CheckpointError` to refuse one); None if there are
    no checkpoints. Each refused one is logged; if all are refused, the newest's error is raised
    (nothing on disk is changed)."""
    first_error: CheckpointError | None = None
    for folder in checkpoint_folders(out):
        try:
            ck = load_checkpoint(folder)
            validate_train_meta(ck)
            if accept is not None:
                accept(ck)
        except CheckpointError as exc:
            log(f"skipping {folder.name}: {exc}")
            first_error = first_error or exc
            continue
        return ck
    if first_error is not None:
        raise first_error
    return None


def resume_config(out: Path) -> TD3Config | None:
    """The TD3 config of run folder ``out``'s newest valid checkpoint (None if it has none)."""
    if not out.is_dir():
        return None
    ck = newest_valid_checkpoint(out, log=lambda _msg: None)
    return ck.config if ck is not None else None


def truncate_log(path: Path, episodes: int) -> int:
    """Keep the header and the rows of episodes ``1..episodes`` (in order, complete rows only)
    of a CSV log with an ``episode`` column, atomically; return the rows dropped."""
    if not path.is_file():
        return 0
    text = path.read_text(encoding="utf-8", errors="replace")
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return 0
    header, body = rows[0], rows[1:]
    if "episode" not in header:
        raise CheckpointError(path, "has no 'episode' column; move it away to resume")
    col = header.index("episode")
    one_per_episode = "scenario" not in header  # eval.csv has a row per scenario
    kept, last = [], 0
    for row in body:
        try:
            ep = int(row[col]) if len(row) == len(header) else -1
        except ValueError:
            ep = -1
        in_order = ep == last + 1 if one_per_episode else last <= ep
        if not in_order or not 1 <= ep <= episodes:
            continue  # a cut row, a duplicate or a row after the checkpoint
        kept.append(row)
        last = ep
    if len(kept) == len(body):
        return 0
    buf = io.StringIO()
    writer = csv.writer(buf)
    writer.writerow(header)
    writer.writerows(kept)
    write_text(path, buf.getvalue())
    return len(body) - len(kept)
