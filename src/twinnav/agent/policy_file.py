"""The shipped policy: ONE safetensors file holding the actor's tensors, with config, meta and a
sha256 of the tensor data in the header's metadata. Written atomically, read without pickle."""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import safetensors.torch
import torch

from twinnav.agent.config import TD3Config
from twinnav.agent.networks import Actor
from twinnav.agent.td3 import TD3, actor_act
from twinnav.agent.tensorfiles import (
    CHECKPOINT_FORMAT,
    FORMAT_VERSION,
    POLICY_FORMAT,
    check_tensors,
    json_loads,
    parse_config,
    parse_dims,
    parse_safetensors,
    read_bytes,
    tensors_digest,
    versions,
)
from twinnav.errors import CheckpointError
from twinnav.io import atomic_write

__all__ = ["Policy", "load_policy", "save_policy"]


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
            "versions": json.dumps(versions()),
            "tensors_sha256": tensors_digest(tensors),
        }
    except (TypeError, ValueError) as exc:
        raise CheckpointError(path, f"meta is not JSON-serialisable ({exc})") from None
    try:
        data = safetensors.torch.save(tensors, metadata=metadata)
        with atomic_write(path) as f:
            f.write(data)
    except OSError as exc:
        raise CheckpointError(path, f"cannot write: {exc}") from None
    return path


def _read_policy(path: Path) -> tuple[dict[str, torch.Tensor], dict[str, str]]:
    data = read_bytes(path)
    try:
        tensors, metadata = parse_safetensors(data)
    except ValueError as exc:
        raise CheckpointError(path, str(exc)) from None
    fmt = metadata.get("format")
    if fmt == CHECKPOINT_FORMAT:
        raise CheckpointError(path, "is one file of a checkpoint folder; load the folder instead")
    if fmt != POLICY_FORMAT:
        raise CheckpointError(path, f"not a twinnav policy file (format {fmt!r})")
    if metadata.get("tensors_sha256") != tensors_digest(tensors):
        raise CheckpointError(path, "tensor data sha256 mismatch (corrupt or tampered)")
    return tensors, metadata


def load_policy(path: str | os.PathLike[str], device: str = "cpu") -> Policy:
    """Read a file written by :func:`save_policy`; failures raise :class:`CheckpointError`."""
    path = Path(path)
    try:
        tensors, metadata = _read_policy(path)
        config = parse_config(path, json_loads(path, metadata.get("config", "").encode()), device)
        obs_dim, act_dim = parse_dims(path, metadata.get("obs_dim"), metadata.get("act_dim"))
        meta = json_loads(path, metadata.get("meta", "{}").encode())
        actor = Actor(obs_dim, act_dim, config.hidden)
        check_tensors(path, tensors, actor.state_dict())
        actor.load_state_dict(tensors)
        actor.requires_grad_(False).to(config.device)
        return Policy(path, actor, config, meta, obs_dim, act_dim)
    except CheckpointError:
        raise
    except Exception as exc:
        raise CheckpointError(path, f"unreadable: {type(exc).__name__}: {exc}") from None
