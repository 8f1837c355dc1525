"""Phase 1, pre-training (the paper's Algorithm 1) over N batched worlds.

Each iteration steps all N worlds with the actor's action plus Gaussian exploration noise, stores
every transition in both the replay buffer and the prioritized buffer, and performs ``utd``
gradient updates per environment step, each on a batch drawn from both buffers (half and half by
default). The baseline performs as many updates after an episode as the episode had steps; with
``utd = 1`` the count is the same, interleaved with collection instead of after it.

A run folder holds ``metrics.csv`` (one row per finished episode, with the learning statistics
of :mod:`twinnav.agent.trainlog`), ``eval.csv`` (periodic deterministic evaluation on the test
scenarios), ``tb/`` (the same as TensorBoard scalars, with the ``tb`` extra), ``rewards.png``
(the paper's training figure) and checkpoints (see :mod:`twinnav.agent.checkpoint`), written
every ``checkpoint_every`` episodes and every ``checkpoint_minutes`` of wall time. A folder that
already holds a run is refused unless ``resume=True`` (continue from the newest valid
checkpoint, logs cut back to it) or ``restart=True`` (the old run is moved aside); see
:mod:`twinnav.agent.runfolder`.
``best/`` holds the agent (no buffers) at its best periodic evaluation on the training scenario.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from twinnav.agent.buffers import MixedSampler, PrioritizedBuffer, ReplayBuffer
from twinnav.agent.checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from twinnav.agent.config import TD3Config, check_fits_machine
from twinnav.agent.progress import TrainProgress
from twinnav.agent.runfolder import newest_valid_checkpoint, prepare_run_folder, truncate_log
from twinnav.agent.td3 import TD3
from twinnav.agent.trainlog import EVAL_HEADER, METRICS_HEADER, TrainLog, plot_rewards
from twinnav.envs.config import NavConfig
from twinnav.envs.rollout import run_episodes, summarize
from twinnav.envs.vector import LidarNavVectorEnv
from twinnav.errors import CheckpointError, ConfigError
from twinnav.io import write_json

TEST_SCENARIOS = ("test-static", "test-close", "test-dense", "test-dynamic")


@dataclass
class TrainSettings:
    """What a training run does (the agent's hyperparameters are in :class:`TD3Config`)."""

    scenario: str = "train"
    """Training scenario: a built-in name or a YAML path."""
    episodes: int = 1000
    """Stop after this many finished episodes (summed over the worlds)."""
    envs: int = 8
    """Worlds stepped in parallel."""
    seed: int = 0
    """Seeds the worlds (seed + i), the agent and every noise generator."""
    utd: float = 1.0
    """Gradient updates per environment step (the baseline: 1)."""
    greedy_envs: int = 0
    """Worlds that act without exploration noise, as the policy is evaluated and deployed. Noise
    breaks the deterministic policy out of the states where it stands or dithers, so those
    states are rare in the data and the actor never learns to leave them; greedy worlds put them
    in the buffers."""
    learning_starts: int = 1000
    """Environment steps collected before the first update."""
    eval_every: int = 100
    """Evaluate every this many episodes (0: never)."""
    eval_episodes: int = 20
    """Episodes per evaluation on the training scenario (fresh seeds)."""
    eval_scenarios: tuple[str, ...] = TEST_SCENARIOS
    """Test scenarios also evaluated (one deterministic episode each)."""
    checkpoint_every: int = 100
    """Checkpoint every this many episodes (and at the end, and on Ctrl-C)."""
    checkpoint_minutes: float = 5.0
    """Also checkpoint after this much wall time since the last one (a kill loses at most it)."""
    max_minutes: float | None = None
    """Stop after this much wall-clock time."""
    target_success: float | None = None
    """Stop once an evaluation on the training scenario reaches this success rate."""
    nav: dict = field(default_factory=dict)
    """Overrides of :class:`~twinnav.envs.config.NavConfig`."""
    init: str | None = None
    """A model (run folder, checkpoint) whose networks and optimizer state start the run in
    place of fresh ones: fine-tuning, e.g. the shipped policy on the Husky's drive train. Its
    networks must have this config's sizes; the buffers start empty."""


MAX_ENVS = 4096
"""Most worlds stepped in parallel (each costs memory and a share of every step)."""


def check_settings(s: TrainSettings) -> None:
    """Raise :class:`ConfigError` naming the field for a value training cannot run with."""

    def count(name: str, lo: int, hi: int = 2**62) -> None:
        v = getattr(s, name)
        if isinstance(v, bool) or not isinstance(v, int) or not lo <= v <= hi:
            raise ConfigError(
                f"TrainSettings.{name}: must be an integer in [{lo}, {hi}], got {v!r}"
            )

    def number(name: str, lo: float, hi: float = math.inf, optional: bool = False) -> None:
        v = getattr(s, name)
        if optional and v is None:
            return
        ok = isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
        if not ok or not lo <= v <= hi:
            raise ConfigError(
                f"TrainSettings.{name}: must be a finite number in [{lo}, {hi}], got {v!r}"
            )

    count("episodes", 0)
    count("envs", 1, MAX_ENVS)
    count("seed", 0, 2**32 - 1)
    count("greedy_envs", 0, s.envs)
    count("learning_starts", 0)
    count("eval_every", 0)
    count("eval_episodes", 1, 10_000)
    count("checkpoint_every", 1)
    number("utd", 0.0, 1000.0)
    number("checkpoint_minutes", 0.0)
    number("max_minutes", 0.0, optional=True)
    number("target_success", 0.0, 1.0, optional=True)
    if not isinstance(s.nav, dict):
        raise ConfigError(f"TrainSettings.nav: must be a dict of NavConfig fields, got {s.nav!r}")
    if s.init is not None and not isinstance(s.init, str):
        raise ConfigError(f"TrainSettings.init: must be a model path, got {s.init!r}")


class Trainer:
    """One training run in folder ``out``: builds worlds, agent and buffers; :meth:`run` trains.

    Bad settings, a config this machine cannot hold, or a folder that already holds a run (unless
    ``resume`` or ``restart``) are refused before anything is built or written.
    """

    def __init__(
        self,
        out: str | Path,
        settings: TrainSettings,
        config: TD3Config,
        resume: bool = False,
        log=None,
        restart: bool = False,
    ):
        self.out = Path(out)
        self.s = settings
        self.cfg = config
        self.log = log or self._say
        self.bar: TrainProgress | None = None
        check_settings(settings)
        try:
            self.nav = NavConfig.from_dict(settings.nav)
        except (TypeError, ValueError) as exc:
            raise ConfigError(f"TrainSettings.nav: {exc}") from None
        obs_dim = self.nav.obs_dim
        check_fits_machine(config, obs_dim, 2, buffers=True)
        # a warm start's model is read before the run folder is touched: a bad one changes nothing
        init = load_checkpoint(settings.init) if settings.init is not None else None
        moved = prepare_run_folder(self.out, resume, restart)
        if moved is not None:
            self.log(f"moved the old run {self.out} aside to {moved}")
        self.vec = LidarNavVectorEnv(settings.envs, settings.scenario, self.nav)
        torch.manual_seed(config.seed)
        self.agent = TD3(obs_dim, 2, config)
        self.replay = ReplayBuffer(config.replay_size, obs_dim, 2)
        self.priority = PrioritizedBuffer(
            config.priority_size, obs_dim, 2, alpha=config.priority_alpha
        )
        self.sampler = MixedSampler(self.replay, self.priority, config.priority_fraction)
        self.rng = np.random.default_rng(config.seed + 7919)
        self.env_steps = 0
        self.updates = 0
        self.episodes = 0
        self.elapsed = 0.0  # [s] wall-clock time trained, over resumes
        self.history = deque(maxlen=100)  # (success, return) of recent episodes
        self.best_eval = None
        self.obs = None
        self.tlog: TrainLog | None = None
        self._update_credit = 0.0
        if resume:
            self._resume()
        if init is not None and self.env_steps == 0:  # a resumed run has its own networks
            self._warm_start(settings.init, init)

    def _warm_start(self, model: str, ck: Checkpoint) -> None:
        """Start from ``ck``'s networks and optimizer state (CheckpointError if unfit)."""
        try:
            self.agent.load_state_dict(ck.agent.state_dict())
        except (RuntimeError, KeyError, ValueError) as exc:
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise CheckpointError(
                Path(model), f"its networks do not fit this run's config ({first})"
            ) from None
        self.log(f"started from the networks of {model}")

    def _say(self, msg: str) -> None:
        if self.bar is not None:
            self.bar.write(msg)
        else:
            print(msg, file=sys.stderr)

    # -- checkpoints ---------------------------------------------------------------------------

    def _restore_buffers(self, ck: Checkpoint) -> None:
        """Load a checkpoint's buffers; CheckpointError (naming buffers.npz) if they do not fit."""
        arrays = ck.arrays or {}
        try:
            self.replay.load_state_dict(_sub(arrays, "replay/"))
            self.priority.load_state_dict(_sub(arrays, "priority/"))
        except ValueError as exc:
            raise CheckpointError(ck.path / "buffers.npz", f"buffers do not fit: {exc}") from None

    def _resume(self) -> None:
        ck = newest_valid_checkpoint(self.out, accept=self._restore_buffers, log=self.log)
        if ck is None:
            self.log(f"no checkpoint in {self.out}; starting fresh")
        else:
            self.agent.load_state_dict(ck.agent.state_dict())
            meta = ck.meta
            self.env_steps = meta["env_steps"]
            self.updates = meta["updates"]
            self.episodes = meta["episodes"]
            self.elapsed = float(meta.get("elapsed_s", 0.0))
            if "rng" in meta:
                self.rng.bit_generator.state = meta["rng"]
            self.best_eval = meta.get("best_eval")  # so best/ is replaced only by a better one
            self.log(
                f"resumed {self.out} from {ck.path.name} at episode {self.episodes}, "
                f"{self.env_steps} env steps, {self.updates} updates"
            )
        for name in ("metrics.csv", "eval.csv"):
            dropped = truncate_log(self.out / name, self.episodes)
            if dropped:
                self.log(f"{name}: dropped {dropped} rows written after the checkpoint")

    def checkpoint(self) -> None:
        arrays = {f"replay/{k}": v for k, v in self.replay.state_dict().items()}
        arrays.update({f"priority/{k}": v for k, v in self.priority.state_dict().items()})
        meta = {
            "env_steps": self.env_steps,
            "updates": self.updates,
            "episodes": self.episodes,
            "elapsed_s": self.elapsed,
            "seed": self.s.seed,
            "settings": _jsonable(dataclasses.asdict(self.s)),
            "nav": self.nav.to_dict(),
            "rng": _jsonable(self.rng.bit_generator.state),
            "best_eval": self.best_eval,
        }
        save_checkpoint(self.out, self.agent, self.cfg, meta, extra_arrays=arrays)

    def _save_best(self) -> None:
        """The agent at its best evaluation so far, in ``best/`` (weights and optimizers, no
        buffers: what the shipped model is; a TD3 policy's evaluation swings by several points
        from one evaluation to the next, so the last one need not be the best)."""
        meta = {
            "env_steps": self.env_steps,
            "updates": self.updates,
            "episodes": self.episodes,
            "seed": self.s.seed,
            "nav": self.nav.to_dict(),
            "best_eval": self.best_eval,
        }
        save_checkpoint(self.out / "best", self.agent, self.cfg, meta, keep=1)

    # -- the loop ------------------------------------------------------------------------------

    def run(self) -> dict:
        """Train until the episode budget, the time limit or the target success; return a summary.

        Ctrl-C saves a checkpoint and re-raises ``KeyboardInterrupt``.
        """
        s = self.s
        self.out.mkdir(parents=True, exist_ok=True)
        write_json(self.out / "settings.json", _jsonable(dataclasses.asdict(s)))
        self.tlog = TrainLog(self.out)
        self.bar = TrainProgress(
            s.episodes, s.max_minutes, s.target_success,
            elapsed=self.elapsed, done_episodes=self.episodes,
        )  # fmt: skip
        self.obs, _ = self.vec.reset(seed=s.seed + 1000 * self.episodes)
        t0 = time.perf_counter() - self.elapsed
        clock = self.clock = _Clock(self, s)
        stop_reason = "episodes"
        try:
            while self.episodes < s.episodes:
                sigma = _sigma(self.cfg, self.env_steps)
                self._collect(sigma, t0)
                now = time.perf_counter()
                self.elapsed = now - t0
                clock.progress(now, sigma)
                if clock.due_eval() and self._evaluate(now - t0):
                    stop_reason = "target"
                    break
                if clock.due_checkpoint(now):
                    self.checkpoint()
                if s.max_minutes is not None and now - t0 > 60 * s.max_minutes:
                    stop_reason = "time"
                    break
        except KeyboardInterrupt:
            self.elapsed = time.perf_counter() - t0
            self.bar.close(finished=False)
            self.bar = None
            self.log("interrupted: saving a checkpoint (resume with --resume)")
            self.checkpoint()
            self.tlog.close()
            raise
        self.elapsed = time.perf_counter() - t0
        self.bar.close(finished=True)
        self.bar = None
        self.checkpoint()
        self.tlog.close()
        plot_rewards(self.out)
        return {
            "episodes": self.episodes,
            "env_steps": self.env_steps,
            "updates": self.updates,
            "wall_s": self.elapsed,
            "stop": stop_reason,
            "best_eval": self.best_eval,
        }

    def _collect(self, sigma: float, t0: float) -> None:
        """Step every world once, store the transitions, do the updates they pay for, and log
        each finished episode."""
        s = self.s
        if s.greedy_envs:
            noise = self.rng.normal(0.0, sigma, size=(s.envs, 2))
            noise[: s.greedy_envs] = 0.0
            actions = np.clip(self.agent.act(self.obs) + noise, -1.0, 1.0).astype(np.float32)
        else:
            actions = self.agent.act(self.obs, noise_sigma=sigma, rng=self.rng)
        next_obs, reward, term, trunc, info = self.vec.step(actions)
        real_next = next_obs
        done = term | trunc
        if done.any():
            real_next = next_obs.copy()
            real_next[done] = info["final_obs"][done]
        tr = (self.obs, actions, reward.astype(np.float32), real_next, term.astype(np.float32))
        self.replay.add(*tr)
        self.priority.add(*tr)
        self.env_steps += s.envs
        self.obs = next_obs
        if self.env_steps >= s.learning_starts:
            self._update_credit += s.utd * s.envs
            while self._update_credit >= 1.0:
                self._update()
                self._update_credit -= 1.0
        if done.any():
            pmean, pmax = self.priority.priority_stats()
            rates = {"sps": self.clock.sps, "ups": self.clock.ups}
            self.tlog.step_done(
                self.env_steps, {"priority_mean": pmean, "priority_max": pmax, **rates}
            )
        for i in np.flatnonzero(done):
            self.episodes += 1
            if info["goal_reached"][i]:
                outcome = "success"
            else:
                outcome = "collision" if info["collision"][i] else "timeout"
            ret = float(info["episode_return"][i])
            self.history.append((outcome == "success", ret))
            row = {
                "episode": self.episodes,
                "env_steps": self.env_steps,
                "updates": self.updates,
                "return": f"{ret:.3f}",
                "length": int(info["episode_length"][i]),
                "outcome": outcome,
                "wall_s": f"{time.perf_counter() - t0:.1f}",
            }
            self.tlog.episode(row, outcome == "success", sigma, self.env_steps)

    def _update(self) -> None:
        batch = self.sampler.sample(self.cfg.batch_size, self.rng)
        info = self.agent.update(batch)
        self.tlog.stats.add(info)
        self.sampler.update_priorities(batch, info["td_errors"])
        self.updates += 1

    def _progress(self, sps, ups, sigma, wall) -> None:
        h = self.history
        succ = 100 * np.mean([x[0] for x in h]) if h else 0.0
        ret = np.mean([x[1] for x in h]) if h else 0.0
        self.bar.update(
            self.episodes,
            wall,
            f"success {succ:.0f}% | return {ret:.0f} | {sps:.0f} steps/s | {ups:.0f} updates/s "
            f"| noise {sigma:.2f}",
        )

    def _evaluate(self, wall) -> bool:
        policy = self.agent.act
        seed = 10_000_000 + self.episodes
        res = summarize(
            run_episodes(policy, [self.s.scenario], self.s.eval_episodes, seed, self.nav)
        )
        rows = [(self.s.scenario, res)]
        if self.s.eval_scenarios:
            tests = summarize(run_episodes(policy, list(self.s.eval_scenarios), 1, seed, self.nav))
            rows += list(tests["per_scenario"].items())
        for name, r in rows:
            self.tlog.evaluation(
                [
                    self.episodes,
                    self.env_steps,
                    name,
                    r["success_rate"],
                    r["collision_rate"],
                    r["timeout_rate"],
                    f"{wall:.1f}",
                ],
                r["success_rate"],
                self.env_steps,
            )
        sr = res["success_rate"]
        tests_txt = " ".join(f"{n}:{r['success_rate']:.0%}" for n, r in rows[1:])
        if self.bar is not None:
            self.bar.last_eval = sr
        self.log(
            f"eval at episode {self.episodes}: {self.s.scenario} success {sr:.0%} "
            f"({self.s.eval_episodes} episodes) {tests_txt}"
        )
        if self.best_eval is None or sr >= self.best_eval["success_rate"]:
            self.best_eval = {
                "episode": self.episodes,
                "env_steps": self.env_steps,
                "wall_s": wall,
                "success_rate": sr,
            }
            self._save_best()
        return self.s.target_success is not None and sr >= self.s.target_success


class _Clock:
    """When the loop evaluates, checkpoints and prints progress (episode and wall-time marks)."""

    def __init__(self, trainer: Trainer, s: TrainSettings) -> None:
        self.t = trainer
        self.s = s
        ep = trainer.episodes
        self.next_eval = (ep // s.eval_every + 1) * s.eval_every if s.eval_every else None
        self.next_ckpt = (ep // s.checkpoint_every + 1) * s.checkpoint_every
        now = time.perf_counter()
        self.last_ckpt = self.last_print = now
        self.rate_t, self.rate_steps, self.rate_updates = now, trainer.env_steps, trainer.updates
        self.sps = self.ups = 0.0

    def due_eval(self) -> bool:
        if self.next_eval is None or self.t.episodes < self.next_eval:
            return False
        self.next_eval += self.s.eval_every
        return True

    def due_checkpoint(self, now: float) -> bool:
        by_time = now - self.last_ckpt >= 60 * self.s.checkpoint_minutes
        if self.t.episodes < self.next_ckpt and not by_time:
            return False
        while self.next_ckpt <= self.t.episodes:
            self.next_ckpt += self.s.checkpoint_every
        self.last_ckpt = now
        return True

    def progress(self, now: float, sigma: float) -> None:
        t = self.t
        if now - self.rate_t > 2.0:
            self.sps = (t.env_steps - self.rate_steps) / (now - self.rate_t)
            self.ups = (t.updates - self.rate_updates) / (now - self.rate_t)
            self.rate_t, self.rate_steps, self.rate_updates = now, t.env_steps, t.updates
        if now - self.last_print > 1.0:
            self.last_print = now
            t._progress(self.sps, self.ups, sigma, t.elapsed)


def _sigma(cfg: TD3Config, step: int) -> float:
    frac = min(1.0, step / max(1, cfg.expl_decay_steps))
    return cfg.expl_noise_start + frac * (cfg.expl_noise_end - cfg.expl_noise_start)


def _sub(arrays: dict, prefix: str) -> dict:
    return {k[len(prefix) :]: v for k, v in arrays.items() if k.startswith(prefix)}


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.floating):
        return float(x)
    return x


__all__ = [
    "EVAL_HEADER",
    "MAX_ENVS",
    "METRICS_HEADER",
    "TEST_SCENARIOS",
    "TrainSettings",
    "Trainer",
    "check_settings",
]
