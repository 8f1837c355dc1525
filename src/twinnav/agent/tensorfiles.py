"""Pickle-free tensor files shared by checkpoints and policy files.

Nested state (dicts, lists, tuples, numbers, tensors, numpy arrays) is stored as safetensors
bytes whose JSON skeleton sits in the header metadata; reading checks the bytes before trusting
them and never unpickles. Also: the checks a loaded config, tensor table and dims must pass, each
failure one :class:`~twinnav.errors.CheckpointError` (or ``ValueError`` for raw bytes).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import platform
from pathlib import Path
from typing import Any

import numpy as np
import safetensors
import safetensors.torch
import torch

import twinnav
from twinnav.agent.config import ConfigError, TD3Config
from twinnav.errors import CheckpointError

CHECKPOINT_FORMAT = "twinnav-td3-checkpoint"
POLICY_FORMAT = "twinnav-td3-policy"
FORMAT_VERSION = 1


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


# --- nested state <-> (JSON skeleton, flat tensors) -----------------------------------------------


def flatten_state(obj: Any, tensors: dict[str, torch.Tensor]) -> Any:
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
            items.append([k, flatten_state(v, tensors)])
        return {"__dict__": items}
    if isinstance(obj, list | tuple):
        tag = "__tuple__" if isinstance(obj, tuple) else "__list__"
        return {tag: [flatten_state(v, tensors) for v in obj]}
    if isinstance(obj, np.generic):
        return obj.item()
    if obj is None or isinstance(obj, bool | int | float | str):
        return obj
    raise TypeError(f"cannot store a {type(obj).__name__} without pickle")


def unflatten_state(node: Any, tensors: dict[str, torch.Tensor]) -> Any:
    if isinstance(node, dict):
        if "__tensor__" in node:
            return tensors[node["__tensor__"]]
        if "__ndarray__" in node:
            raw = tensors[node["__ndarray__"]].numpy().tobytes()
            return np.frombuffer(raw, dtype=np.dtype(node["dtype"])).reshape(node["shape"]).copy()
        if "__dict__" in node:
            return {k: unflatten_state(v, tensors) for k, v in node["__dict__"]}
        if "__tuple__" in node:
            return tuple(unflatten_state(v, tensors) for v in node["__tuple__"])
        if "__list__" in node:
            return [unflatten_state(v, tensors) for v in node["__list__"]]
        raise ValueError(f"unknown node {sorted(node)}")
    return node


def pack_state(obj: Any, metadata: dict[str, str] | None = None) -> bytes:
    """Nested state as safetensors bytes, its skeleton in the header metadata under 'index'."""
    tensors: dict[str, torch.Tensor] = {}
    index = flatten_state(obj, tensors)
    metadata = {**(metadata or {}), "index": json.dumps(index)}
    return safetensors.torch.save(tensors, metadata=metadata)


def unpack_state(data: bytes) -> Any:
    tensors, metadata = parse_safetensors(data)
    return unflatten_state(json.loads(metadata["index"]), tensors)


# --- reading safetensors without trusting them --------------------------------------------------

PICKLE_REASON = (
    "is a pickle or torch.save file, not safetensors; refusing to load it "
    "(unpickling can run arbitrary code)"
)


def parse_safetensors(data: bytes) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    """(tensors, header metadata) of safetensors bytes; ValueError with a reason otherwise."""
    if data[:1] == b"\x80" or data[:4] == b"PK\x03\x04":
        raise ValueError(PICKLE_REASON)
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


def read_bytes(path: Path) -> bytes:
    try:
        return path.read_bytes()
    except FileNotFoundError:
        raise CheckpointError(path, "file is missing") from None
    except OSError as exc:
        raise CheckpointError(path, f"cannot read: {exc.strerror or exc}") from None


def json_loads(path: Path, data: bytes) -> Any:
    try:
        return json.loads(data)
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(path, f"not valid JSON ({exc})") from None


def versions() -> dict[str, str]:
    return {
        "twinnav": twinnav.__version__,
        "torch": torch.__version__,
        "numpy": np.__version__,
        "safetensors": getattr(safetensors, "__version__", "unknown"),
        "python": platform.python_version(),
    }


def parse_config(path: Path, data: Any, device: str) -> TD3Config:
    try:
        config = TD3Config.from_dict(data)
        return dataclasses.replace(config, device=device)
    except ConfigError as exc:
        raise CheckpointError(path, f"invalid config: {exc}") from None


def parse_dims(path: Path, obs_dim: Any, act_dim: Any) -> tuple[int, int]:
    try:
        o, a = int(obs_dim), int(act_dim)
    except (TypeError, ValueError):
        raise CheckpointError(path, f"bad obs_dim/act_dim {obs_dim!r}/{act_dim!r}") from None
    if o < 1 or a < 1:
        raise CheckpointError(path, f"bad obs_dim/act_dim {o}/{a}")
    return o, a


def check_tensors(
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


def tensors_digest(tensors: dict[str, torch.Tensor]) -> str:
    """sha256 over names, dtypes, shapes and bytes of ``tensors`` in name order."""
    h = hashlib.sha256()
    for name in sorted(tensors):
        t = tensors[name].contiguous()
        h.update(f"{name}|{t.dtype}|{list(t.shape)}|".encode())
        h.update(t.view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()
