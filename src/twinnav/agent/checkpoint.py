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

The shipped policy (:func:`save_policy` / :func:`load_policy`) is ONE safetensors file: the actor's
tensors, with config, meta and a sha256 of the tensor data in the header's metadata.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import os
import platform
import re
import shutil
import tempfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import numpy as np
import safetensors.torch
import torch

import twinnav
from twinnav.agent.config import ConfigError, TD3Config
from twinnav.agent.networks import Actor
from twinnav.agent.td3 import TD3, actor_act
from twinnav.errors import CheckpointError

__all__ = [
    "Checkpoint",
    "CheckpointError",
    "Policy",
    "atomic_write",
    "latest_checkpoint",
    "load_checkpoint",
    "load_policy",
    "save_checkpoint",
    "save_policy",
]

CHECKPOINT_FORMAT = "twinnav-td3-checkpoint"
POLICY_FORMAT = "twinnav-td3-policy"
FORMAT_VERSION = 1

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


@dataclass
class Policy:
    """A shipped actor: what :func:`load_policy` returns."""

    path: Path
    actor: Actor
    config: TD3Config
    meta: dict[str, Any]
    obs_dim: int
    act_dim: int

    def act(self, obs: np.ndarray) -> np.ndarray:
        """Deterministic action(s) in [-1, 1] for ``(obs_dim,)`` or ``(B, obs_dim)``."""
        return actor_act(self.actor, obs, next(self.actor.parameters()).device)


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


def atomic_write(path: str | os.PathLike[str], payload: bytes | Callable[[IO[bytes]], None]) -> str:
    """Write ``payload`` (bytes, or a function writing to a binary file) to ``path`` atomically.

    The data goes to a temporary file in the same folder, is fsynced, then ``os.replace``-d over
    ``path``; readers see the old file or the new one, never a part. Returns the sha256 (hex).
    """
    path = Path(path)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    tmp = Path(tmp_name)
    try:
        with os.fdopen(fd, "wb") as f:
            if isinstance(payload, bytes | bytearray | memoryview):
                f.write(payload)
            else:
                payload(f)
            f.flush()
            os.fsync(f.fileno())
        digest = hashlib.sha256(payload).hexdigest() if not callable(payload) else _sha256(tmp)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    _fsync_dir(path.parent)
    return digest


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# --- nested state <-> (JSON skeleton, flat tensors) -----------------------------------------------


def _flatten(obj: Any, tensors: dict[str, torch.Tensor]) -> Any:
    """A JSON skeleton of ``obj`` whose tensors/arrays move into ``tensors`` under ``t<i>`` keys."""
    if isinstance(obj, torch.Tensor):
        key = f"t{len(tensors)}"
        tensors[key] = obj.detach().to("cpu", copy=True).contiguous()
        return {"__tensor__": key}
    if isinstance(obj, np.ndarray):
        if obj.dtype.hasobject:
            raise TypeError("numpy arrays of Python objects cannot be stored without pickle")
        key = f"t{len(tensors)}"
        raw = np.ascontiguousarray(obj)
        tensors[key] = torch.frombuffer(bytearray(raw.tobytes()), dtype=torch.uint8)
        return {"__ndarray__": key, "dtype": raw.dtype.str, "shape": list(raw.shape)}
    if isinstance(obj, dict):
        items = []
        for k, v in obj.items():
            if not isinstance(k, str | int) or isinstance(k, bool):
                raise TypeError(f"dict key {k!r} is neither str nor int")
            items.append([k, _flatten(v, tensors)])
        return {"__dict__": items}
    if isinstance(obj, list | tuple):
        tag = "__tuple__" if isinstance(obj, tuple) else "__list__"
        return {tag: [_flatten(v, tensors) for v in obj]}
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    raise TypeError(f"cannot store a {type(obj).__name__} without pickle")


def _unflatten(node: Any, tensors: dict[str, torch.Tensor]) -> Any:
    if isinstance(node, dict):
        if "__tensor__" in node:
            return tensors[node["__tensor__"]]
        if "__ndarray__" in node:
            raw = tensors[node["__ndarray__"]].numpy().tobytes()
            return np.frombuffer(raw, dtype=np.dtype(node["dtype"])).reshape(node["shape"]).copy()
        if "__dict__" in node:
            return {k: _unflatten(v, tensors) for k, v in node["__dict__"]}
        if "__tuple__" in node:
            return tuple(_unflatten(v, tensors) for v in node["__tuple__"])
        if "__list__" in node:
            return [_unflatten(v, tensors) for v in node["__list__"]]
        raise ValueError(f"unknown node {sorted(node)}")
    return node


def _pack(obj: Any, metadata: dict[str, str] | None = None) -> bytes:
    """Nested state as safetensors bytes, its skeleton in the header metadata under 'index'."""
    tensors: dict[str, torch.Tensor] = {}
    index = _flatten(obj, tensors)
    metadata = {**(metadata or {}), "index": json.dumps(index)}
    return safetensors.torch.save(tensors, metadata=metadata)


def _unpack(data: bytes) -> Any:
    tensors, metadata = _parse_safetensors(data)
    return _unflatten(json.loads(metadata["index"]), tensors)


# --- reading safetensors without trusting them --------------------------------------------------

_PICKLE_REASON = (
    "is a pickle or torch.save file, not safetensors; refusing to load it "
    "(unpickling can run arbitrary code)"
)


def _parse_safetensors(data: bytes) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """(tensors, header metadata) of safetensors bytes; ValueError with a reason otherwise."""
    if data[:1] == b"\x80" or data[:4] == b"PK\x03\x04":
        raise ValueError(_PICKLE_REASON)
    if len(data) < 8:
        raise ValueError(f"truncated or not a safetensors file ({len(data)} bytes)")
    n = int.from_bytes(data[:8], "little")
    if n > len(data) - 8 or data[8:9] != b"{":
        raise ValueError("not a safetensors file or truncated header (bad header length)")
    try:
        header = json.loads(data[8 : 8 + n])
    except (UnicodeDecodeError, json.JSONDecodeError):
        raise ValueError("not a safetensors file (header is not JSON)") from None
    if not isinstance(header, dict):
        raise ValueError("not a safetensors file (header is not a JSON object)")
    try:
        tensors = safetensors.torch.load(data)
    except Exception as exc:  # safetensors raises its own error type on any damage
        raise ValueError(f"truncated or corrupt safetensors data ({exc})") from None
    metadata = header.get("__metadata__") or {}
    return tensors, metadata


def _read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(path, "file is missing") from None
    except OSError as exc:
        raise CheckpointError(path, f"cannot read: {exc.strerror or exc}") from None


def _json_loads(path: Path, data: bytes) -> Any:
    try:
        return json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(path, f"not valid JSON ({exc})") from None


# --- save ---------------------------------------------------------------------------------------


def _versions() -> dict[str, str]:
    return {
        "twinnav": twinnav.__version__,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "safetensors": getattr(safetensors, "__version__", "unknown"),
        "python": platform.python_version(),
    }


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
            digest = atomic_write(tmp / name, payload)
            files[name] = {"sha256": digest, "bytes": (tmp / name).stat().st_size}

        model_meta = {
            "format": CHECKPOINT_FORMAT,
            "obs_dim": str(agent.obs_dim),
            "act_dim": str(agent.act_dim),
        }
        put(MODEL_FILE, safetensors.torch.save(_model_tensors(agent), metadata=model_meta))
        put(OPTIM_FILE, _pack(_training_state(agent), {"format": CHECKPOINT_FORMAT}))
        put(CONFIG_FILE, json.dumps(config.to_dict(), indent=2, sort_keys=True).encode())
        if arrays:
            put(BUFFERS_FILE, _npz_writer(arrays))
        if rng_state is not None:
            put(RNG_FILE, _pack(rng_state, {"format": CHECKPOINT_FORMAT}))
        info = {
            "format": CHECKPOINT_FORMAT,
            "format_version": FORMAT_VERSION,
            "versions": _versions(),
            "obs_dim": agent.obs_dim,
            "act_dim": agent.act_dim,
            "seed": config.seed,
            "updates": agent.updates,
            "actor_updates": agent.actor_updates,
            "meta": json.loads(meta_text),
            "files": files,
        }
        atomic_write(tmp / META_FILE, json.dumps(info, indent=2, sort_keys=True).encode())
        _fsync_dir(tmp)
        os.replace(tmp, final)
        _fsync_dir(run)
        atomic_write(run / LATEST_FILE, f"{final.name}\n".encode())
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


def save_policy(
    path: str | os.PathLike[str], agent: TD3 | Actor, config: TD3Config, meta: dict[str, Any]
) -> Path:
    """Write the actor alone, with config and meta, as one small safetensors file (atomic)."""
    path = Path(path)
    actor = agent.actor if isinstance(agent, TD3) else agent
    if not isinstance(config, TD3Config):
        raise CheckpointError(path, f"config must be a TD3Config, got {type(config).__name__}")
    if tuple(config.hidden) != tuple(actor.hidden):
        raise CheckpointError(path, f"config hidden={config.hidden} but actor has {actor.hidden}")
    tensors = {k: v.detach().to("cpu").contiguous() for k, v in actor.state_dict().items()}
    try:
        metadata = {
            "format": POLICY_FORMAT,
            "format_version": str(FORMAT_VERSION),
            "obs_dim": str(actor.obs_dim),
            "act_dim": str(actor.act_dim),
            "config": json.dumps(config.to_dict(), sort_keys=True),
            "meta": json.dumps(meta),
            "versions": json.dumps(_versions()),
            "tensors_sha256": _tensors_digest(tensors),
        }
    except (TypeError, ValueError) as exc:
        raise CheckpointError(path, f"meta is not JSON-serialisable ({exc})") from None
    try:
        atomic_write(path, safetensors.torch.save(tensors, metadata=metadata))
    except OSError as exc:
        raise CheckpointError(path, f"cannot write: {exc}") from None
    return path


def _tensors_digest(tensors: dict[str, torch.Tensor]) -> str:
    """sha256 over names, dtypes, shapes and bytes of ``tensors`` in name order."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name].contiguous()
        h.update(f"{name}|{t.dtype}|{list(t.shape)}|".encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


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
    info = _json_loads(meta_path, _read_bytes(meta_path))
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
        data = _read_bytes(file)
        expected = files[name]
        if len(data) != expected.get("bytes"):
            raise CheckpointError(
                file, f"truncated or changed: {len(data)} bytes, meta.json says {expected['bytes']}"
            )
        if hashlib.sha256(data).hexdigest() != expected.get("sha256"):
            raise CheckpointError(file, "sha256 mismatch with meta.json (corrupt or tampered)")
        return data

    config_path = folder / CONFIG_FILE
    config_dict = _json_loads(config_path, read_verified(CONFIG_FILE))
    config = _parse_config(config_path, config_dict, device)
    obs_dim, act_dim = _dims(meta_path, info.get("obs_dim"), info.get("act_dim"))

    model_path = folder / MODEL_FILE
    try:
        tensors, _ = _parse_safetensors(read_verified(MODEL_FILE))
    except ValueError as exc:
        raise CheckpointError(model_path, str(exc)) from None
    agent = _new_agent(model_path, obs_dim, act_dim, config)
    state = agent.state_dict()
    expected = {f"{m}.{k}": v for m in _MODULES for k, v in state[m].items()}
    _check_tensors(model_path, tensors, expected)
    for m in _MODULES:
        state[m] = {k: tensors[f"{m}.{k}"] for k in state[m]}

    optim_path = folder / OPTIM_FILE
    try:
        state.update(_unpack(read_verified(OPTIM_FILE)))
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
            rng_state = _unpack(read_verified(RNG_FILE))
        except ValueError as exc:
            raise CheckpointError(folder / RNG_FILE, str(exc)) from None
    return Checkpoint(folder, agent, config, info.get("meta") or {}, arrays, rng_state, info)


def _parse_config(path: Path, data: Any, device: str) -> TD3Config:
    try:
        config = TD3Config.from_dict(data)
        return dataclasses.replace(config, device=device)
    except ConfigError as exc:
        raise CheckpointError(path, f"invalid config: {exc}") from None


def _dims(path: Path, obs_dim: Any, act_dim: Any) -> tuple[int, int]:
    try:
        o, a = int(obs_dim), int(act_dim)
    except (TypeError, ValueError):
        raise CheckpointError(path, f"bad obs_dim/act_dim {obs_dim!r}/{act_dim!r}") from None
    if o < 1 or a < 1:
        raise CheckpointError(path, f"bad obs_dim/act_dim {o}/{a}")
    return o, a


def _new_agent(path: Path, obs_dim: int, act_dim: int, config: TD3Config) -> TD3:
    try:
        return TD3(obs_dim, act_dim, config)
    except (RuntimeError, ValueError) as exc:  # e.g. a CUDA device that is not there
        raise CheckpointError(path, f"cannot build the agent: {exc}") from None


def _check_tensors(
    path: Path, found: dict[str, torch.Tensor], expected: dict[str, torch.Tensor]
) -> None:
    missing = sorted(set(expected) - set(found))
    if missing:
        raise CheckpointError(path, f"missing tensors {missing[:4]} (does the config match?)")
    extra = sorted(set(found) - set(expected))
    if extra:
        raise CheckpointError(path, f"unexpected tensors {extra[:4]} (does the config match?)")
    for name, want in expected.items():
        got = found[name]
        if got.dtype != want.dtype:
            raise CheckpointError(path, f"tensor {name} is {got.dtype}, expected {want.dtype}")
        if got.shape != want.shape:
            raise CheckpointError(
                path,
                f"tensor {name} has shape {list(got.shape)}, the config expects "
                f"{list(want.shape)} (config does not match the model)",
            )


def _load_npz(path: Path, expected: dict[str, Any]) -> dict[str, np.ndarray]:
    try:
        size = path.stat().st_size
        if size != expected.get("bytes"):
            raise CheckpointError(
                path, f"truncated or changed: {size} bytes, meta.json says {expected.get('bytes')}"
            )
        if _sha256(path) != expected.get("sha256"):
            raise CheckpointError(path, "sha256 mismatch with meta.json (corrupt or tampered)")
        with np.load(path, allow_pickle=False) as npz:
            return {name: npz[name] for name in npz.files}
    except CheckpointError:
        raise
    except FileNotFoundError:
        raise CheckpointError(path, "file is missing") from None
    except Exception as exc:
        raise CheckpointError(path, f"unreadable arrays: {exc}") from None


def _read_policy(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    data = _read_bytes(path)
    try:
        tensors, metadata = _parse_safetensors(data)
    except ValueError as exc:
        raise CheckpointError(path, str(exc)) from None
    fmt = metadata.get("format")
    if fmt == CHECKPOINT_FORMAT:
        raise CheckpointError(path, "is one file of a checkpoint folder; load the folder instead")
    if fmt != POLICY_FORMAT:
        raise CheckpointError(path, f"not a twinnav policy file (format {fmt!r})")
    if metadata.get("tensors_sha256") != _tensors_digest(tensors):
        raise CheckpointError(path, "tensor data sha256 mismatch (corrupt or tampered)")
    return tensors, metadata


def load_policy(path: str | os.PathLike[str], device: str = "cpu") -> Policy:
    """Read a file written by :func:`save_policy`; failures raise :class:`CheckpointError`."""
    path = Path(path)
    try:
        tensors, metadata = _read_policy(path)
        config = _parse_config(path, _json_loads(path, metadata.get("config", "").encode()), device)
        obs_dim, act_dim = _dims(path, metadata.get("obs_dim"), metadata.get("act_dim"))
        meta = _json_loads(path, metadata.get("meta", "{}").encode())
        actor = Actor(obs_dim, act_dim, config.hidden)
        _check_tensors(path, tensors, actor.state_dict())
        actor.load_state_dict(tensors)
        actor.requires_grad_(False).to(config.device)
        return Policy(path, actor, config, meta, obs_dim, act_dim)
    except CheckpointError:
        raise
    except Exception as exc:
        raise CheckpointError(path, f"unreadable: {type(exc).__name__}: {exc}") from None


def _checkpoint_from_policy(path: Path, device: str) -> Checkpoint:
    policy = load_policy(path, device)
    agent = _new_agent(path, policy.obs_dim, policy.act_dim, policy.config)
    agent.actor.load_state_dict(policy.actor.state_dict())
    agent.actor_target.load_state_dict(policy.actor.state_dict())
    info = {"format": POLICY_FORMAT, "obs_dim": policy.obs_dim, "act_dim": policy.act_dim}
    return Checkpoint(path, agent, policy.config, policy.meta, {}, None, info)
