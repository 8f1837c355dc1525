"""Import the actor of a stable-baselines3 TD3 archive as a twinnav policy file, never unpickling.

An SB3 ``model.zip`` holds ``data`` (JSON; its pickled entries are ignored, only their readable
text is used), ``policy.pth`` (a ``torch.save`` file of the policy's state dict) and optimiser
files. :func:`import_sb3_td3` reads two members only:

* ``data``: parsed as JSON to check the algorithm (``policy_class`` from
  ``stable_baselines3.td3.policies``: TD3, or DDPG, which shares it), the observation and action
  spaces (``Box`` of ``(obs_dim,)`` and ``[-1, 1]^2``) and the activation (ReLU, the default);
* ``policy.pth``: loaded with ``torch.load(..., weights_only=True)`` from the member's bytes
  (torch's restricted unpickler: tensors and plain containers, no code); only ``actor.mu.*``
  is read.

SB3's MLP actor ``mu = Linear, ReLU, Linear, ReLU, Linear, Tanh`` is exactly twinnav's
:class:`~twinnav.agent.networks.Actor` (``l1``, ``l2``, ``l3``, tanh output) with SB3's hidden
sizes, so the weights are copied one to one and the file drives ``twin``, ``eval`` and
``export``. Any other shape (not two hidden layers, another activation, a feature extractor with
weights) and any broken archive raise one :class:`~twinnav.errors.CheckpointError`.
"""

from __future__ import annotations

import io
import json
import os
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from twinnav.agent.checkpoint import save_policy
from twinnav.agent.config import TD3Config
from twinnav.agent.networks import Actor
from twinnav.envs.config import NavConfig
from twinnav.errors import CheckpointError

__all__ = ["import_sb3_td3", "read_sb3_actor"]

MAX_MEMBER_BYTES = 512 << 20  # a TD3 policy of 800/600 layers is ~12 MB; refuse zip bombs
_TD3_MODULE = "stable_baselines3.td3.policies"
_MU_KEY = re.compile(r"actor\.mu\.(\d+)\.(weight|bias)")


def _member(path: Path, zf: zipfile.ZipFile, name: str) -> bytes:
    try:
        info = zf.getinfo(name)
    except KeyError:
        raise CheckpointError(
            path, f"no '{name}' in the archive: not a stable-baselines3 model"
        ) from None
    if info.file_size > MAX_MEMBER_BYTES:
        raise CheckpointError(path, f"'{name}' unpacks to {info.file_size} bytes, too large")
    try:
        return zf.read(info)
    except (zipfile.BadZipFile, OSError, RuntimeError, EOFError) as exc:
        raise CheckpointError(path, f"cannot read '{name}': {exc}") from None


def _box_bounds(path: Path, space: Any, what: str) -> tuple[list[int], np.ndarray, np.ndarray]:
    if not isinstance(space, dict) or "Box" not in str(space.get(":type:", "")):
        raise CheckpointError(path, f"{what} space is not a Box")
    try:
        shape = [int(s) for s in space["_shape"]]
        low = np.array(str(space["low"]).strip("[]").split(), dtype=np.float64)
        high = np.array(str(space["high"]).strip("[]").split(), dtype=np.float64)
    except (KeyError, TypeError, ValueError):
        raise CheckpointError(path, f"{what} space is unreadable in 'data'") from None
    return shape, low, high


def _check_data(path: Path, data: Any, obs_dim: int) -> None:
    """Check the archive's JSON ``data``: a TD3 policy over twinnav's spaces."""
    if not isinstance(data, dict):
        raise CheckpointError(path, "'data' is not a JSON object: not a stable-baselines3 model")
    pc = data.get("policy_class")
    module = pc.get("__module__") if isinstance(pc, dict) else None
    if module != _TD3_MODULE:
        raise CheckpointError(path, f"not a TD3 model (policy from {module or 'unknown'})")
    kwargs = data.get("policy_kwargs") or {}
    if isinstance(kwargs, dict):
        act = str(kwargs.get("activation_fn", "ReLU"))
        if "ReLU" not in act:
            raise CheckpointError(path, f"activation {act} is not ReLU, twinnav's actor is ReLU")
        fe = str(kwargs.get("features_extractor_class", "FlattenExtractor"))
        if "FlattenExtractor" not in fe:
            raise CheckpointError(path, f"features extractor {fe} is not supported (MLP only)")
    shape, _, _ = _box_bounds(path, data.get("observation_space"), "observation")
    if shape != [obs_dim]:
        raise CheckpointError(path, f"observation shape {shape}, twinnav's is [{obs_dim}]")
    shape, low, high = _box_bounds(path, data.get("action_space"), "action")
    if shape != [2] or not (np.all(low == -1.0) and np.all(high == 1.0)):
        raise CheckpointError(
            path, f"action space {shape} [{low}, {high}], twinnav's is Box(-1, 1, (2,))"
        )


def _mu_layers(path: Path, state: dict) -> list[tuple[torch.Tensor, torch.Tensor]]:
    """The ``actor.mu`` Linear layers in order, checked to form one MLP."""
    actor_keys = [k for k in state if k.startswith("actor.")]
    if not actor_keys:
        raise CheckpointError(path, "policy.pth has no 'actor.' tensors: not a TD3 policy")
    other = [k for k in actor_keys if not _MU_KEY.fullmatch(k)]
    if other:
        raise CheckpointError(path, f"actor has tensors outside its MLP ({other[0]}, ...)")
    idx = sorted({int(_MU_KEY.fullmatch(k).group(1)) for k in actor_keys})
    layers = []
    for i in idx:
        w, b = state.get(f"actor.mu.{i}.weight"), state.get(f"actor.mu.{i}.bias")
        if not isinstance(w, torch.Tensor) or not isinstance(b, torch.Tensor):
            raise CheckpointError(path, f"actor.mu.{i} lacks a weight or a bias tensor")
        if w.ndim != 2 or b.shape != (w.shape[0],):
            raise CheckpointError(path, f"actor.mu.{i} is not a Linear layer")
        layers.append((w, b))
    for (w0, _), (w1, _) in zip(layers, layers[1:], strict=False):
        if w1.shape[1] != w0.shape[0]:
            raise CheckpointError(path, "actor.mu layers do not chain (widths differ)")
    return layers


def read_sb3_actor(
    path: str | os.PathLike[str], nav: NavConfig | None = None
) -> tuple[Actor, dict]:
    """Actor and a meta dict from the SB3 TD3 archive at ``path`` (see the module docstring)."""
    path = Path(path)
    nav = nav or NavConfig()
    try:
        zf = zipfile.ZipFile(path)
    except FileNotFoundError:
        raise CheckpointError(path, "does not exist") from None
    except (zipfile.BadZipFile, OSError) as exc:
        raise CheckpointError(path, f"not a zip archive ({exc})") from None
    with zf:
        raw = _member(path, zf, "data")
        try:
            data = json.loads(raw.decode("utf-8"))
        except (UnicodeDecodeError, ValueError):
            raise CheckpointError(
                path, "'data' is not JSON: not a stable-baselines3 model"
            ) from None
        _check_data(path, data, nav.obs_dim)
        blob = _member(path, zf, "policy.pth")
        version = zf.read("_stable_baselines3_version").decode(errors="replace").strip()[:20] if (
            "_stable_baselines3_version" in zf.namelist()
        ) else "unknown"  # fmt: skip
    try:
        state = torch.load(io.BytesIO(blob), map_location="cpu", weights_only=True)
    except Exception as exc:  # the restricted unpickler refuses anything but tensors
        msg = " ".join(str(exc).split())[:160]
        raise CheckpointError(path, f"policy.pth is not a weights-only torch file: {msg}") from None
    if not isinstance(state, dict):
        raise CheckpointError(path, "policy.pth does not hold a state dict")
    layers = _mu_layers(path, state)
    if len(layers) != 3:
        raise CheckpointError(
            path,
            f"actor has {len(layers) - 1} hidden layers; twinnav's actor has 2 (net_arch=[a, b])",
        )
    (w1, b1), (w2, b2), (w3, b3) = layers
    if w1.shape[1] != nav.obs_dim or w3.shape[0] != 2:
        raise CheckpointError(
            path, f"actor maps {w1.shape[1]} -> {w3.shape[0]}, twinnav needs {nav.obs_dim} -> 2"
        )
    actor = Actor(nav.obs_dim, 2, (int(w1.shape[0]), int(w2.shape[0])))
    named = {"l1": (w1, b1), "l2": (w2, b2), "l3": (w3, b3)}
    with torch.no_grad():
        for name, (w, b) in named.items():
            layer = getattr(actor, name)
            layer.weight.copy_(w.to(torch.float32))
            layer.bias.copy_(b.to(torch.float32))
    meta = {
        "source": "stable-baselines3",
        "archive": path.name,
        "sb3_version": version,
        "sb3_algorithm": "DDPG" if data.get("policy_delay") == 1 else "TD3",
        "num_timesteps": data.get("num_timesteps"),
        "nav": nav.to_dict(),
    }
    return actor, meta


def import_sb3_td3(
    path: str | os.PathLike[str], out: str | os.PathLike[str], nav: NavConfig | None = None
) -> Path:
    """Write the actor of the SB3 TD3 archive ``path`` as a twinnav policy file ``out``."""
    actor, meta = read_sb3_actor(path, nav)
    config = TD3Config(hidden=actor.hidden)
    return save_policy(out, actor, config, meta)
