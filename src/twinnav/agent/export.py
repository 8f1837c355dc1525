"""ONNX export of the actor, for running the policy outside PyTorch (ONNX Runtime, robots).

The graph has one input ``obs`` of shape ``(batch, obs_dim)`` float32 and one output ``action``
of shape ``(batch, act_dim)`` in [-1, 1]; ``batch`` is dynamic. It is written with the
TorchScript-based exporter (``dynamo=False``), which needs only torch: the newer dynamo exporter
would need the ``onnxscript`` package, which twinnav does not depend on.
"""

from __future__ import annotations

import copy
import io
import os
import warnings
from pathlib import Path

import torch

from twinnav.agent.networks import Actor
from twinnav.agent.td3 import TD3
from twinnav.io import atomic_write

__all__ = ["ONNX_OPSET", "export_onnx"]

ONNX_OPSET = 17
"""Opset 17: supported by every ONNX Runtime since 1.13; the actor needs nothing newer."""


def export_onnx(
    actor_or_agent: Actor | TD3, path: str | os.PathLike[str], obs_dim: int | None = None
) -> Path:
    """Write the actor as an ONNX model to ``path`` (atomically) and return the path.

    ``obs_dim`` defaults to the actor's own; if given it must match.
    """
    actor = actor_or_agent.actor if isinstance(actor_or_agent, TD3) else actor_or_agent
    if obs_dim is None:
        obs_dim = actor.obs_dim
    if obs_dim != actor.obs_dim:
        raise ValueError(f"obs_dim={obs_dim} but the actor takes {actor.obs_dim} inputs")
    # A CPU float32 copy, so exporting neither moves nor retraces the live network.
    model = copy.deepcopy(actor).to("cpu", torch.float32).eval().requires_grad_(False)
    buffer = io.BytesIO()
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", category=DeprecationWarning)  # legacy exporter notice
        torch.onnx.export(
            model,
            (torch.zeros(1, obs_dim),),
            buffer,
            input_names=["obs"],
            output_names=["action"],
            dynamic_axes={"obs": {0: "batch"}, "action": {0: "batch"}},
            opset_version=ONNX_OPSET,
            dynamo=False,
        )
    path = Path(path)
    with atomic_write(path) as f:
        f.write(buffer.getvalue())
    return path
