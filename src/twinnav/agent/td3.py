"""TD3 (Fujimoto et al., 2018) for the navigation agent, readable top to bottom.

One gradient step, :meth:`TD3.update`, does:

1. Target policy smoothing:
   a' = clip(pi_target(s') + clip(N(0, policy_noise), -noise_clip, noise_clip), -1, 1).
2. Clipped double-Q target: y = r + discount * (1 - done) * min(Q1_targ(s', a'), Q2_targ(s', a')).
3. Critic step on the importance-weighted squared TD errors of both critics:
   L = mean_i w_i * ((Q1(s_i, a_i) - y_i)^2 + (Q2(s_i, a_i) - y_i)^2).
4. Every ``policy_delay``-th call: actor step on -mean Q1(s, pi(s)) (the paper's eq. 2), plus,
   while it is switched on, the behaviour-cloning term
   ``bc_weight * mean|Q1(s, pi(s))| * mean over kept demo rows of ||pi(s) - a_demo||^2``: scaled
   by the critic's magnitude as TD3+BC does (Fujimoto & Gu 2021), so the weight is unit-free, and
   with ``bc_q_filter`` a demo row is kept only where Q1(s, a_demo) > Q1(s, pi(s)) (Nair et al.
   2018); then soft target updates, target <- target + tau * (online - target), for actor and
   both critics.

The batch is duck-typed: any object with ``obs (B, O)``, ``action (B, A)``, ``reward (B,)``,
``next_obs (B, O)``, ``done (B,)`` (1 = terminal, not a time-out) and optionally ``weights (B,)``
(importance weights; missing or None = all ones) and ``is_demo (B,)`` (bool; rows whose action is a
human demonstration). Arrays may be numpy or torch.

Speed on CPU (the update is matmul-bound: ~0.5 GFLOP at batch 40 with 800/600 layers): Adam runs
its fused kernel; the actor step back-propagates only into the actor's weights
(``backward(inputs=...)``), so the critic's weight gradients -- not needed there -- are never
computed; targets move by one ``torch._foreach_lerp_`` over all tensors; metrics leave the
graph in one ``tolist()``.
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np
import torch

from twinnav.agent.config import TD3Config, check_fits_machine
from twinnav.agent.networks import Actor, TwinCritic

__all__ = ["TD3", "actor_act"]


def actor_act(actor: Actor, obs: np.ndarray, device: torch.device) -> np.ndarray:
    """``actor(obs)`` as float32 numpy, for ``(obs_dim,)`` or ``(B, obs_dim)``; no autograd.

    On CPU the observation is wrapped without a copy and the result is the actor's own output
    buffer, so one call allocates only what the forward pass itself needs.
    """
    x = np.asarray(obs, dtype=np.float32)
    if not x.flags.writeable:  # torch.from_numpy warns on read-only memory
        x = x.copy()
    with torch.inference_mode():
        t = torch.from_numpy(x)
        if device.type != "cpu":
            t = t.to(device)
        return actor(t).cpu().numpy()


class TD3:
    """The TD3 agent: actor, twin critics, their target copies and two Adam optimizers.

    Construction is deterministic given ``config.seed`` and does not disturb torch's global
    random state. The target smoothing noise comes from the agent's own ``torch.Generator``
    (``self.generator``) and the exploration noise of :meth:`act`, when no ``rng`` is passed,
    from its own ``numpy.random.Generator`` (``self.np_random``); both travel in the state dict.
    """

    def __init__(self, obs_dim: int, act_dim: int, config: TD3Config | None = None) -> None:
        self.config = config = config if config is not None else TD3Config()
        self.obs_dim, self.act_dim = int(obs_dim), int(act_dim)
        check_fits_machine(config, self.obs_dim, self.act_dim)
        if config.torch_threads is not None:
            torch.set_num_threads(config.torch_threads)  # process-wide, by request
        self.device = torch.device(config.device)

        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            actor = Actor(self.obs_dim, self.act_dim, config.hidden)
            critic = TwinCritic(self.obs_dim, self.act_dim, config.hidden, kind=config.critic)
        self.actor = actor.to(self.device)
        self.critic = critic.to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)

        fused = self.device.type in ("cpu", "cuda")
        self.actor_optim = torch.optim.Adam(
            self.actor.parameters(), lr=config.actor_lr, fused=fused
        )
        self.critic_optim = torch.optim.Adam(
            self.critic.parameters(), lr=config.critic_lr, fused=fused
        )

        self.generator = torch.Generator(device=self.device)
        self.generator.manual_seed(config.seed)
        self.np_random = np.random.default_rng(config.seed)

        self.updates = 0
        """Critic updates done (one per :meth:`update` call)."""
        self.actor_updates = 0
        """Actor (and target) updates done."""
        self.bc_start = 0
        """Value of ``updates`` at which the behaviour-cloning schedule (re)started."""
        self.bc_weight_start = config.bc_weight_start
        """Behaviour-cloning weight at ``bc_start``; it falls linearly to 0."""
        self.bc_decay_updates = config.bc_decay_updates
        """Updates over which it falls (``config.bc_decay_updates`` unless a schedule said)."""
        self.bc_q_filter = config.bc_q_filter
        """Whether cloning keeps only demo rows the critic rates above the policy's action
        (``config.bc_q_filter`` unless a schedule said)."""

        self._actor_params = list(self.actor.parameters())
        self._online_params = self._actor_params + list(self.critic.parameters())
        self._target_params = list(self.actor_target.parameters()) + list(
            self.critic_target.parameters()
        )

    # --- acting ---------------------------------------------------------------------------------

    def act(
        self,
        obs: np.ndarray,
        noise_sigma: float = 0.0,
        rng: np.random.Generator | None = None,
    ) -> np.ndarray:
        """Action(s) for ``obs`` ``(obs_dim,)`` or ``(B, obs_dim)``, clipped to [-1, 1], float32.

        With ``noise_sigma > 0`` Gaussian exploration noise N(0, noise_sigma) is added before the
        clip, drawn from ``rng`` (default: the agent's own ``np_random``).
        """
        out = actor_act(self.actor, obs, self.device)
        if noise_sigma > 0.0:
            gen = rng if rng is not None else self.np_random
            out += gen.normal(0.0, noise_sigma, size=out.shape)
            np.clip(out, -1.0, 1.0, out=out)
        return out

    # --- the TD3 target -------------------------------------------------------------------------

    @torch.no_grad()
    def target_action(self, next_obs: torch.Tensor) -> torch.Tensor:
        """Smoothed target action: clip(pi_target(s') + clip(eps, +-noise_clip), -1, 1)."""
        cfg = self.config
        a = self.actor_target(next_obs)
        if cfg.policy_noise > 0.0:
            noise = torch.randn(a.shape, generator=self.generator, device=a.device, dtype=a.dtype)
            a.add_(noise.mul_(cfg.policy_noise).clamp_(-cfg.noise_clip, cfg.noise_clip))
        return a.clamp_(-1.0, 1.0)

    @torch.no_grad()
    def td_target(
        self, reward: torch.Tensor, next_obs: torch.Tensor, done: torch.Tensor
    ) -> torch.Tensor:
        """y = r + discount * (1 - done) * min(Q1'(s', a'), Q2'(s', a')), shape (B,)."""
        q1_next, q2_next = self.critic_target(next_obs, self.target_action(next_obs))
        return reward + self.config.discount * (1.0 - done) * torch.minimum(q1_next, q2_next)

    # --- one gradient step ----------------------------------------------------------------------

    def bc_weight(self) -> float:
        """Current behaviour-cloning weight: linear from ``bc_weight_start`` to 0."""
        done = (self.updates - self.bc_start) / self.bc_decay_updates
        return self.bc_weight_start * max(0.0, 1.0 - done)

    def start_bc_schedule(
        self,
        weight: float | None = None,
        decay_updates: int | None = None,
        q_filter: bool | None = None,
    ) -> None:
        """Restart the behaviour-cloning decay from now (e.g. when human retraining begins).

        ``weight`` overrides ``config.bc_weight_start`` as the starting weight,
        ``decay_updates`` ``config.bc_decay_updates`` as the length of the decay and
        ``q_filter`` ``config.bc_q_filter``.
        """
        if weight is not None and not weight >= 0.0:
            raise ValueError(f"behaviour-cloning weight must be >= 0, got {weight!r}")
        if decay_updates is not None and not decay_updates >= 1:
            raise ValueError(f"behaviour-cloning decay must be >= 1 update, got {decay_updates!r}")
        self.bc_start = self.updates
        self.bc_weight_start = self.config.bc_weight_start if weight is None else float(weight)
        self.bc_decay_updates = (
            self.config.bc_decay_updates if decay_updates is None else int(decay_updates)
        )
        self.bc_q_filter = self.config.bc_q_filter if q_filter is None else bool(q_filter)

    def update(self, batch: Any) -> dict[str, Any]:
        """One TD3 gradient step on ``batch``; returns metrics and per-sample TD errors.

        Returned keys: ``losses/critic`` (weighted loss of both critics, summed),
        ``values/q1_mean``, ``values/q2_mean``, ``values/target_mean``, ``td/abs_mean``,
        ``charts/updates``, ``charts/bc_weight`` (floats); on actor steps also ``losses/actor``
        (the whole actor loss) and, while behaviour cloning is on, ``losses/bc`` (the unweighted
        BC term). ``td_errors`` is a numpy float32 array ``(B,)``: per sample, the larger of
        |Q1 - y| and |Q2 - y| before the step -- a sample either critic fits badly keeps a high
        priority.
        """
        cfg = self.config
        obs = self._as_tensor(batch.obs)
        action = self._as_tensor(batch.action)
        n = obs.shape[0]
        reward = self._as_column(batch.reward, n, "reward")
        next_obs = self._as_tensor(batch.next_obs)
        done = self._as_column(batch.done, n, "done")
        weights = getattr(batch, "weights", None)
        weights = None if weights is None else self._as_column(weights, n, "weights")

        # Critic step.
        y = self.td_target(reward, next_obs, done)
        q1, q2 = self.critic(obs, action)
        err1, err2 = q1 - y, q2 - y
        sq = err1.square() + err2.square()
        critic_loss = (sq * weights).mean() if weights is not None else sq.mean()
        self.critic_optim.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optim.step()
        self.updates += 1

        with torch.no_grad():
            td = torch.maximum(err1.abs(), err2.abs())
        names = ["losses/critic", "values/q1_mean", "values/q2_mean", "values/target_mean"]
        values = [critic_loss.detach(), q1.detach().mean(), q2.detach().mean(), y.mean()]
        names.append("td/abs_mean")
        values.append(td.mean())

        # Delayed actor step, then the targets follow.
        bc_w = self.bc_weight()
        if self.updates % cfg.policy_delay == 0:
            pi = self.actor(obs)
            q_pi = self.critic.q1_only(obs, pi)
            actor_loss = -q_pi.mean()
            is_demo = getattr(batch, "is_demo", None)
            if bc_w > 0.0 and is_demo is not None:
                demo = self._as_column(is_demo, n, "is_demo")
                if self.bc_q_filter:  # the human's action only where the critic rates it higher
                    with torch.no_grad():
                        better = self.critic.q1_only(obs, action) > q_pi
                    demo = demo * better.to(demo.dtype)
                per_row = (pi - action).square().sum(dim=-1)
                bc = (per_row * demo).sum() / demo.sum().clamp_min(1.0)
                scale = q_pi.detach().abs().mean()
                actor_loss = actor_loss + bc_w * scale * bc
                names += ["losses/bc", "charts/bc_rows"]
                values += [bc.detach(), demo.sum()]
            self.actor_optim.zero_grad(set_to_none=True)
            actor_loss.backward(inputs=self._actor_params)
            self.actor_optim.step()
            self.actor_updates += 1
            with torch.no_grad():
                torch._foreach_lerp_(self._target_params, self._online_params, cfg.tau)
            names.append("losses/actor")
            values.append(actor_loss.detach())

        metrics: dict[str, Any] = dict(zip(names, torch.stack(values).tolist(), strict=True))
        metrics["charts/updates"] = float(self.updates)
        metrics["charts/bc_weight"] = bc_w
        metrics["td_errors"] = td.cpu().numpy()
        return metrics

    def _as_tensor(self, x: Any) -> torch.Tensor:
        return torch.as_tensor(x, dtype=torch.float32, device=self.device)

    def _as_column(self, x: Any, n: int, name: str) -> torch.Tensor:
        t = self._as_tensor(x).reshape(-1)
        if t.shape[0] != n:
            raise ValueError(f"batch.{name} has {t.shape[0]} values for {n} rows")
        return t

    # --- state ----------------------------------------------------------------------------------

    def state_dict(self) -> dict[str, Any]:
        """Everything an identical next update depends on (tensors are references, as in torch)."""
        return {
            "actor": self.actor.state_dict(),
            "critic": self.critic.state_dict(),
            "actor_target": self.actor_target.state_dict(),
            "critic_target": self.critic_target.state_dict(),
            "actor_optim": self.actor_optim.state_dict(),
            "critic_optim": self.critic_optim.state_dict(),
            "counters": {
                "updates": self.updates,
                "actor_updates": self.actor_updates,
                "bc_start": self.bc_start,
                "bc_decay_updates": self.bc_decay_updates,
            },
            "bc_weight_start": self.bc_weight_start,
            "bc_q_filter": self.bc_q_filter,
            "generator": self.generator.get_state(),
            "np_random": self.np_random.bit_generator.state,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Restore from :meth:`state_dict` output (strict: every key must be present)."""
        self.actor.load_state_dict(state["actor"])
        self.critic.load_state_dict(state["critic"])
        self.actor_target.load_state_dict(state["actor_target"])
        self.critic_target.load_state_dict(state["critic_target"])
        for optim, key in ((self.actor_optim, "actor_optim"), (self.critic_optim, "critic_optim")):
            # torch keeps (does not copy) state tensors already on the right device: clone
            # them, or this agent and the one the state came from would share Adam moments.
            optim.load_state_dict(copy.deepcopy(state[key]))
            for group in optim.param_groups:
                for p in group["params"]:
                    for name, value in optim.state.get(p, {}).items():
                        if name != "step" and value.shape != p.shape:
                            raise ValueError(
                                f"{key} state {name!r} has shape {list(value.shape)}, "
                                f"its parameter {list(p.shape)}"
                            )
        counters = state["counters"]
        self.updates = int(counters["updates"])
        self.actor_updates = int(counters["actor_updates"])
        self.bc_start = int(counters["bc_start"])
        # checkpoints written before the decay length was kept: the config's
        self.bc_decay_updates = int(counters.get("bc_decay_updates", self.config.bc_decay_updates))
        self.bc_weight_start = float(state["bc_weight_start"])
        # checkpoints written before the filter was part of the schedule: the config's
        self.bc_q_filter = bool(state.get("bc_q_filter", self.config.bc_q_filter))
        self.generator.set_state(state["generator"])
        self.np_random.bit_generator.state = state["np_random"]
