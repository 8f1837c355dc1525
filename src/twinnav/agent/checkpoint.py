"""Crash-safe, pickle-free checkpoints of the TD3 agent, and the small shipped policy file.

A run folder holds numbered checkpoints and a pointer to the newest complete one::

    run/
      latest                  # text: "ckpt-000007"
      ckpt-000006/            # the previous one, kept until the next is complete
      ckpt-000007/
        model.safetensors     # actor, critics and their targets
        optim.safetensors     # Adam states, counters, noise generators (tensors + JSON index)
        config.json           # TD3Config.to_dict()
        buffers.npz           # optional extra arrays (replay buffers), no pickled objects
        rng.safetensors       # optional caller random state (tensors + JSON index)
        meta.json             # versions, dims, counters, caller meta, sha256 + size of each file

Writing: every file goes to a temporary name in its folder, is fsynced and ``os.replace``-d; the
checkpoint is assembled in ``ckpt-<n>.tmp/``, renamed to ``ckpt-<n>/`` when complete, and only
then is ``latest`` switched (atomically). A crash at any point leaves ``latest`` naming a
complete checkpoint; stale ``.tmp`` folders are removed by the next save.

Reading never unpickles (no ``torch.load``, ``allow_pickle=False``), never writes, checks the
sha256 of every file against ``meta.json`` and every tensor's name and shape against the
config, and turns every failure into one :class:`CheckpointError` naming the path and reason.

The shipped policy (:func:`save_policy` / :func:`load_policy`, in :mod:`twinnav.agent.policy_file`,
re-exported here) is ONE safetensors file; the pickle-free tensor format both use is in
:mod:`twinnav.agent.tensorfiles`.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import shutil
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import safetensors.torch
import torch

from twinnav.agent.config import TD3Config
from twinnav.agent.policy_file import Policy, load_policy, save_policy
from twinnav.agent.td3 import TD3
from twinnav.agent.tensorfiles import (
    CHECKPOINT_FORMAT,
    FORMAT_VERSION,
    POLICY_FORMAT,
    check_tensors,
    json_loads,
    pack_state,
    parse_config,
    parse_dims,
    parse_safetensors,
    read_bytes,
    sha256_file,
    unpack_state,
    versions,
)
from twinnav.errors import CheckpointError
from twinnav.io import atomic_write

__all__ = [
    "Checkpoint",
    "CheckpointError",
    "Policy",
    "checkpoint_folders",
    "latest_checkpoint",
    "load_checkpoint",
    "load_policy",
    "save_checkpoint",
    "save_policy",
]

MODEL_FILE = "model.safetensors"
OPTIM_FILE = "optim.safetensors"
CONFIG_FILE = "config.json"
META_FILE = "meta.json"
BUFFERS_FILE = "buffers.npz"
RNG_FILE = "rng.safetensors"
LATEST_FILE = "latest"
_REQUIRED = (MODEL_FILE, OPTIM_FILE, CONFIG_FILE)
_CKPT_NAME = re.compile(r"ckpt-(\d{6,})")
_ARRAY_NAME = re.compile(r"[A-Za-z0-9_\-][A-Za-z0-9_.\-]*(/[A-Za-z0-9_\-][A-Za-z0-9_.\-]*)*")
_MODULES = ("actor", "critic", "actor_target", "critic_target")


@dataclass
class Checkpoint:
    """What :func:`load_checkpoint` returns."""

    path: Path
    """The checkpoint folder (or policy file) actually read."""
    agent: TD3
    config: TD3Config
    meta: dict[str, Any]
    """The ``meta`` dict given to the save."""
    arrays: dict[str, np.ndarray]
    """The ``extra_arrays`` given to the save (empty if none)."""
    rng_state: dict[str, Any] | None
    """The ``rng_state`` given to the save (None if none)."""
    info: dict[str, Any]
    """All of ``meta.json``: versions, dims, counters, file hashes."""


# --- atomic files -------------------------------------------------------------------------------


def _fsync_dir(directory: Path) -> None:
    """Make a rename inside ``directory`` durable (no-op where directories cannot be opened)."""
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _put(path: Path, payload: bytes | Callable[[IO[bytes]], None]) -> str:
    """Write ``payload`` (bytes, or a function writing to a binary file) with
    :func:`twinnav.io.atomic_write`, make the rename durable; return the file's sha256 (hex)."""
    with atomic_write(path) as f:
        if isinstance(payload, bytes | bytearray | memoryview):
            f.write(payload)
        else:
            payload(f)
    _fsync_dir(path.parent)
    if isinstance(payload, bytes | bytearray | memoryview):
        return hashlib.sha256(payload).hexdigest()
    return sha256_file(path)


# --- save ---------------------------------------------------------------------------------------


def _check_architecture(path: Path, agent: TD3, config: TD3Config) -> None:
    if not isinstance(config, TD3Config):
        raise CheckpointError(path, f"config must be a TD3Config, got {type(config).__name__}")
    mine = (agent.config.hidden, agent.config.critic)
    if (config.hidden, config.critic) != mine:
        raise CheckpointError(
            path,
            f"config (hidden={config.hidden}, critic={config.critic!r}) does not describe the "
            f"agent (hidden={mine[0]}, critic={mine[1]!r})",
        )


def _model_tensors(agent: TD3) -> dict[str, torch.Tensor]:
    state = agent.state_dict()
    return {
        f"{module}.{name}": t.detach().to("cpu").contiguous()
        for module in _MODULES
        for name, t in state[module].items()
    }


def _training_state(agent: TD3) -> dict[str, Any]:
    state = agent.state_dict()
    return {k: v for k, v in state.items() if k not in _MODULES}


def _npz_writer(arrays: dict[str, np.ndarray]) -> Callable[[IO[bytes]], None]:
    def write(f: IO[bytes]) -> None:
        np.savez(f, allow_pickle=False, **arrays)

    return write


def _checked_arrays(path: Path, extra_arrays: dict[str, Any]) -> dict[str, np.ndarray]:
    arrays = {}
    for name, value in extra_arrays.items():
        if not isinstance(name, str) or not _ARRAY_NAME.fullmatch(name) or name == "allow_pickle":
            raise CheckpointError(
                path,
                f"array name {name!r} is not a plain name like 'replay/obs'",
            )
        arr = np.asarray(value)
        if arr.dtype.hasobject:
            raise CheckpointError(path, f"array {name!r} holds Python objects (would need pickle)")
        arrays[name] = arr
    return arrays


def _existing_indices(run: Path) -> list[int]:
    out = []
    for child in run.iterdir():
        m = _CKPT_NAME.fullmatch(child.name.removesuffix(".tmp"))
        if m:
            out.append(int(m.group(1)))
    return out


def save_checkpoint(
    directory: str | os.PathLike[str],
    agent: TD3,
    config: TD3Config,
    meta: dict[str, Any],
    extra_arrays: dict[str, np.ndarray] | None = None,
    rng_state: dict[str, Any] | None = None,
    *,
    keep: int | None = 2,
) -> Path:
    """Write a new checkpoint ``ckpt-<n>`` into the run folder ``directory``; return its path.

    ``meta`` (JSON-able) and ``extra_arrays`` / ``rng_state`` come back from
    :func:`load_checkpoint` as given. ``rng_state`` may nest dicts, lists, tuples, numbers,
    strings, numpy arrays and tensors (e.g. ``np_rng.bit_generator.state``,
    ``torch.get_rng_state()``, ``random.getstate()``). After ``latest`` names the new checkpoint,
    all but the newest ``keep`` complete checkpoints are deleted (``keep=None``: none are).
    Failures raise :class:`CheckpointError`; the previous checkpoint stays untouched.
    """
    run = Path(directory)
    if keep is not None and keep < 1:
        raise CheckpointError(run, f"keep must be >= 1 or None, got {keep!r}")
    _check_architecture(run, agent, config)
    arrays = _checked_arrays(run, extra_arrays) if extra_arrays else None
    try:
        meta_text = json.dumps(meta, allow_nan=True)
    except (TypeError, ValueError) as exc:
        raise CheckpointError(run, f"meta is not JSON-serialisable ({exc})") from None

    try:
        run.mkdir(parents=True, exist_ok=True)
        for stale in run.glob("ckpt-*.tmp"):  # left by a crashed save
            shutil.rmtree(stale, ignore_errors=True)
        index = max(_existing_indices(run), default=0) + 1
        final = run / f"ckpt-{index:06d}"
        tmp = run / f"ckpt-{index:06d}.tmp"
        tmp.mkdir()
    except OSError as exc:
        raise CheckpointError(run, f"cannot prepare the run folder: {exc}") from None

    try:
        files: dict[str, dict[str, Any]] = {}

        def put(name: str, payload: bytes | Callable[[IO[bytes]], None]) -> None:
            digest = _put(tmp / name, payload)
            files[name] = {"sha256": digest, "bytes": (tmp / name).stat().st_size}

        model_meta = {
            "format": CHECKPOINT_FORMAT,
            "obs_dim": str(agent.obs_dim),
            "act_dim": str(agent.act_dim),
        }
        put(MODEL_FILE, safetensors.torch.save(_model_tensors(agent), metadata=model_meta))
        put(OPTIM_FILE, pack_state(_training_state(agent), {"format": CHECKPOINT_FORMAT}))
        put(CONFIG_FILE, json.dumps(config.to_dict(), indent=2, sort_keys=True).encode())
        if arrays:
            put(BUFFERS_FILE, _npz_writer(arrays))
        if rng_state is not None:
            put(RNG_FILE, pack_state(rng_state, {"format": CHECKPOINT_FORMAT}))
        info = {
            "format": CHECKPOINT_FORMAT,
            "format_version": FORMAT_VERSION,
            "versions": versions(),
            "obs_dim": agent.obs_dim,
            "act_dim": agent.act_dim,
            "seed": config.seed,
            "updates": agent.updates,
            "actor_updates": agent.actor_updates,
            "meta": json.loads(meta_text),
            "files": files,
        }
        _put(tmp / META_FILE, json.dumps(info, indent=2, sort_keys=True).encode())
        _fsync_dir(tmp)
        os.replace(tmp, final)
        _fsync_dir(run)
        _put(run / LATEST_FILE, f"{final.name}\n".encode())
    except BaseException as exc:
        shutil.rmtree(tmp, ignore_errors=True)
        with contextlib.suppress(CheckpointError, OSError):
            if final.exists() and latest_checkpoint(run) != final:  # complete, never pointed to
                shutil.rmtree(final, ignore_errors=True)
        if isinstance(exc, CheckpointError) or not isinstance(exc, Exception):
            raise
        raise CheckpointError(run, f"save failed, previous checkpoint kept: {exc!r}") from exc

    if keep is not None:
        old = sorted(i for i in _existing_indices(run) if (run / f"ckpt-{i:06d}").is_dir())
        for i in old[:-keep]:
            shutil.rmtree(run / f"ckpt-{i:06d}", ignore_errors=True)
    return final


# --- load ---------------------------------------------------------------------------------------


def latest_checkpoint(directory: str | os.PathLike[str]) -> Path | None:
    """The checkpoint folder that the run folder's ``latest`` names, or None if there is none."""
    pointer = Path(directory) / LATEST_FILE
    if not pointer.is_file():
        return None
    name = pointer.read_text(encoding="utf-8", errors="replace").strip()
    if not _CKPT_NAME.fullmatch(name):
        raise CheckpointError(pointer, f"does not name a checkpoint folder: {name[:60]!r}")
    return Path(directory) / name


def checkpoint_folders(directory: str | os.PathLike[str]) -> list[Path]:
    """The run folder's checkpoint folders ``ckpt-<n>`` (no unfinished ``.tmp``), newest first."""
    run = Path(directory)
    if not run.is_dir():
        return []
    found = [(int(m.group(1)), c) for c in run.iterdir() if (m := _CKPT_NAME.fullmatch(c.name))]
    return [c for _, c in sorted(found, reverse=True) if c.is_dir()]


def load_checkpoint(path: str | os.PathLike[str], device: str = "cpu") -> Checkpoint:
    """Load a run folder (its ``latest``), a checkpoint folder, or a policy ``.safetensors`` file.

    A policy file gives an agent whose actor and actor target hold the policy and whose critics
    are freshly initialised from the config's seed. Any failure raises :class:`CheckpointError`;
    nothing on disk is modified.
    """
    path = Path(path)
    try:
        if path.is_file():
            return _checkpoint_from_policy(path, device)
        if not path.is_dir():
            raise CheckpointError(path, "does not exist")
        if (path / LATEST_FILE).exists():
            target = latest_checkpoint(path)
            if target is None:
                raise CheckpointError(path / LATEST_FILE, "is not a file")
            if not target.is_dir():
                raise CheckpointError(path, f"'latest' names {target.name}, which does not exist")
            return _load_folder(target, device)
        if (path / META_FILE).exists():
            return _load_folder(path, device)
        raise CheckpointError(
            path, "neither a run folder (no 'latest') nor a checkpoint folder (no meta.json)"
        )
    except CheckpointError:
        raise
    except Exception as exc:  # anything unforeseen still gets one clear line
        raise CheckpointError(path, f"unreadable: {type(exc).__name__}: {exc}") from None


def _load_folder(folder: Path, device: str) -> Checkpoint:
    meta_path = folder / META_FILE
    info = json_loads(meta_path, read_bytes(meta_path))
    if not isinstance(info, dict) or info.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(meta_path, "not a twinnav checkpoint (wrong or no format key)")
    if info.get("format_version") != FORMAT_VERSION:
        raise CheckpointError(meta_path, f"format_version {info.get('format_version')!r} unknown")
    files = info.get("files")
    if not isinstance(files, dict):
        raise CheckpointError(meta_path, "has no 'files' table")
    for name in _REQUIRED:
        if name not in files:
            raise CheckpointError(meta_path, f"does not list {name}")

    def read_verified(name: str) -> bytes:
        file = folder / name
        data = read_bytes(file)
        expected = files[name]
        if len(data) != expected.get("bytes"):
            raise CheckpointError(
                file, f"truncated or changed: {len(data)} bytes, meta.json says {expected['bytes']}"
            )
        if hashlib.sha256(data).hexdigest() != expected.get("sha256"):
            raise CheckpointError(file, "sha256 mismatch with meta.json (corrupt or tampered)")
        return data

    config_path = folder / CONFIG_FILE
    config_dict = json_loads(config_path, read_verified(CONFIG_FILE))
    config = parse_config(config_path, config_dict, device)
    obs_dim, act_dim = parse_dims(meta_path, info.get("obs_dim"), info.get("act_dim"))

    model_path = folder / MODEL_FILE
    try:
        tensors, _ = parse_safetensors(read_verified(MODEL_FILE))
    except ValueError as exc:
        raise CheckpointError(model_path, str(exc)) from None
    agent = _new_agent(model_path, obs_dim, act_dim, config)
    state = agent.state_dict()
    expected = {f"{m}.{k}": v for m in _MODULES for k, v in state[m].items()}
    check_tensors(model_path, tensors, expected)
    for m in _MODULES:
        state[m] = {k: tensors[f"{m}.{k}"] for k in state[m]}

    optim_path = folder / OPTIM_FILE
    try:
        state.update(unpack_state(read_verified(OPTIM_FILE)))
        agent.load_state_dict(state)
    except CheckpointError:
        raise
    except Exception as exc:
        raise CheckpointError(optim_path, f"training state does not fit the agent: {exc}") from None

    arrays: dict[str, np.ndarray] = {}
    if BUFFERS_FILE in files:
        arrays = _load_npz(folder / BUFFERS_FILE, files[BUFFERS_FILE])
    rng_state = None
    if RNG_FILE in files:
        try:
            rng_state = unpack_state(read_verified(RNG_FILE))
        except ValueError as exc:
            raise CheckpointError(folder / RNG_FILE, str(exc)) from None
    return Checkpoint(folder, agent, config, info.get("meta") or {}, arrays, rng_state, info)


def _new_agent(path: Path, obs_dim: int, act_dim: int, config: TD3Config) -> TD3:
    try:
        return TD3(obs_dim, act_dim, config)
    except (RuntimeError, ValueError) as exc:  # e.g. a CUDA device that is not there
        raise CheckpointError(path, f"cannot build the agent: {exc}") from None


def _load_npz(path: Path, expected: dict[str, Any]) -> dict[str, np.ndarray]:
    try:
        size = path.stat().st_size
        if size != expected.get("bytes"):
            raise CheckpointError(
                path, f"truncated or changed: {size} bytes, meta.json says {expected.get('bytes')}"
            )
        if sha256_file(path) != expected.get("sha256"):
            raise CheckpointError(path, "sha256 mismatch with meta.json (corrupt or tampered)")
        with np.load(path, allow_pickle=False) as npz:
            return {name: npz[name] for name in npz.files}
    except CheckpointError:
        raise
    except FileNotFoundError:
        raise CheckpointError(path, "file is missing") from None
    except Exception as exc:
        raise CheckpointError(path, f"unreadable arrays: {exc}") from None


def _checkpoint_from_policy(path: Path, device: str) -> Checkpoint:
    policy = load_policy(path, device)
    agent = _new_agent(path, policy.obs_dim, policy.act_dim, policy.config)
    agent.actor.load_state_dict(policy.actor.state_dict())
    agent.actor_target.load_state_dict(policy.actor.state_dict())
    info = {"format": POLICY_FORMAT, "obs_dim": policy.obs_dim, "act_dim": policy.act_dim}
    return Checkpoint(path, agent, policy.config, policy.meta, {}, None, info)
