"""The pre-trained model every mission starts from: the shipped one, a run folder or a policy file.

``load_pretrained`` returns the agent, its observation settings, its meta data and, when the
checkpoint carries them, its replay and priority buffers (needed to retrain without a rehearsal).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from twinnav.agent.buffers import MixedSampler, PrioritizedBuffer, ReplayBuffer
from twinnav.agent.checkpoint import load_checkpoint, load_policy
from twinnav.envs.config import NavConfig
from twinnav.errors import UserError

DEFAULT_MODEL = Path(__file__).resolve().parent.parent / "models" / "td3-husky"


@dataclass
class Pretrained:
    agent: object
    nav: NavConfig
    meta: dict
    source: str
    buffers: tuple | None = None  # (sampler, replay, priority) when the model came with them


def load_pretrained(model: str | Path | None = None) -> Pretrained:
    """The shipped model (default), a training run folder or checkpoint, or a policy file.

    A policy file (``policy.safetensors``) holds the actor alone: enough for ``td3``; retraining
    (``td3dt``, ``hitl``) needs the critics too, so give it a run folder or checkpoint.
    """
    path = Path(model) if model else DEFAULT_MODEL
    if path.is_file():
        pol = load_policy(path)
        nav = NavConfig.from_dict(pol.meta.get("nav", {}))
        return Pretrained(ActorOnly(pol), nav, pol.meta, str(path))
    ck = load_checkpoint(path)
    nav = NavConfig.from_dict(ck.meta.get("nav", {}))
    buffers = None
    if ck.arrays:
        cfg = ck.config
        replay = ReplayBuffer(cfg.replay_size, nav.obs_dim, 2)
        priority = PrioritizedBuffer(cfg.priority_size, nav.obs_dim, 2, alpha=cfg.priority_alpha)
        replay.load_state_dict({k[7:]: v for k, v in ck.arrays.items() if k.startswith("replay/")})
        priority.load_state_dict(
            {k[9:]: v for k, v in ck.arrays.items() if k.startswith("priority/")}
        )
        buffers = (MixedSampler(replay, priority, cfg.priority_fraction), replay, priority)
    return Pretrained(ck.agent, nav, ck.meta, str(path), buffers)


def can_retrain(pre: Pretrained) -> bool:
    """Whether the model has critics (a run folder or checkpoint, not a bare policy file)."""
    return not isinstance(pre.agent, ActorOnly)


class ActorOnly:
    """A shipped actor behind the agent's ``act``; it cannot learn (no critics)."""

    def __init__(self, policy):
        self.policy = policy
        self.config = policy.config

    def act(self, obs, noise_sigma: float = 0.0, rng=None):
        out = self.policy.act(obs)
        if noise_sigma > 0:
            out = np.clip(
                out + (rng or np.random.default_rng()).normal(0, noise_sigma, out.shape), -1, 1
            ).astype(np.float32)
        return out

    def update(self, batch):
        raise UserError(
            f"{self.policy.path}: a policy file has no critics and cannot retrain; "
            "give a training run folder or checkpoint with --model"
        )
