"""``twinnav bench td3``: gradient updates/s of twinnav's TD3 against stable-baselines3's, one run.

Both with the baseline's 800/600 networks, batch 40, the paper's hyperparameters and the same
torch thread count, on CPU; replay buffers pre-filled with the same 5,000 random transitions of
``twinnav/LidarNav-v0``. twinnav's figure is a full training step: a mixed batch from the replay
and prioritized buffers, the TD3 update and the priority update. stable-baselines3's is
``model.train(gradient_steps=N)`` (sampling from its replay buffer included). SB3's critic
concatenates state and action, so twinnav is timed with its ``concat`` critic for the ratio, and
with the paper's ``split`` critic for information. Medians of 5 repeats.
"""

from __future__ import annotations

import time

import numpy as np
import torch

from twinnav.agent.buffers import MixedSampler, PrioritizedBuffer, ReplayBuffer
from twinnav.agent.config import TD3Config
from twinnav.agent.td3 import TD3
from twinnav.envs.lidar_nav import LidarNavEnv
from twinnav.errors import UserError
from twinnav.io import write_json
from twinnav.outputs import check_output_file

FILL = 5_000


def _ours(critic: str, steps: int, threads: int) -> float:
    torch.set_num_threads(threads)
    rng = np.random.default_rng(0)
    cfg = TD3Config(critic=critic, replay_size=FILL, priority_size=FILL)
    agent = TD3(24, 2, cfg)
    replay, prio = ReplayBuffer(FILL, 24, 2), PrioritizedBuffer(FILL, 24, 2)
    obs = rng.uniform(0, 1, (FILL, 24)).astype(np.float32)
    act = rng.uniform(-1, 1, (FILL, 2)).astype(np.float32)
    rew = rng.normal(0, 1, FILL).astype(np.float32)
    done = (rng.random(FILL) < 0.01).astype(np.float32)
    for b in (replay, prio):
        b.add(obs, act, rew, obs[::-1].copy(), done)
    sampler = MixedSampler(replay, prio, 0.5)

    def step():
        batch = sampler.sample(40, rng)
        sampler.update_priorities(batch, agent.update(batch)["td_errors"])

    for _ in range(20):
        step()
    rates = []
    for _ in range(5):
        t = time.perf_counter()
        for _ in range(steps):
            step()
        rates.append(steps / (time.perf_counter() - t))
    return float(np.median(rates))


def _sb3(steps: int, threads: int) -> float:
    from stable_baselines3 import TD3 as SB3TD3  # the bench extra
    from stable_baselines3.common.noise import NormalActionNoise

    torch.set_num_threads(threads)
    env = LidarNavEnv("train")
    model = SB3TD3(
        "MlpPolicy",
        env,
        policy_kwargs={"net_arch": [800, 600]},
        batch_size=40,
        gamma=0.99999,
        tau=0.005,
        policy_delay=2,
        target_policy_noise=0.2,
        target_noise_clip=0.5,
        learning_rate=1e-3,
        buffer_size=FILL,
        learning_starts=FILL,
        device="cpu",
        seed=0,
        action_noise=NormalActionNoise(np.zeros(2), np.ones(2)),
    )
    model.learn(total_timesteps=FILL)  # fills the buffer; no update before learning_starts
    model.train(gradient_steps=20, batch_size=40)
    rates = []
    for _ in range(5):
        t = time.perf_counter()
        model.train(gradient_steps=steps, batch_size=40)
        rates.append(steps / (time.perf_counter() - t))
    return float(np.median(rates))


def run(steps: int = 300, threads: int = 1, log=print) -> dict:
    try:
        import stable_baselines3  # noqa: F401
    except ImportError:
        raise UserError("bench td3 needs stable-baselines3: pip install 'twinnav[bench]'") from None
    sb3 = _sb3(steps, threads)
    concat = _ours("concat", steps, threads)
    split = _ours("split", steps, threads)
    out = {
        "network": [800, 600],
        "batch_size": 40,
        "torch_threads": threads,
        "updates_per_s": concat,
        "split_critic_updates_per_s": split,
        "sb3_updates_per_s": sb3,
        "ratio": concat / sb3,
    }
    log(
        f"TD3 800/600, batch 40, {threads} threads: twinnav {concat:.0f} updates/s (split critic "
        f"{split:.0f}), stable-baselines3 {sb3:.0f}: ratio {out['ratio']:.2f} (target 1.2)"
    )
    return out


def main(args) -> int:
    check_output_file(args.json, "--json")  # before the measurement, not after it
    out = run(steps=100 if args.quick else 300)
    if args.json:
        write_json(args.json, out)
    return 0
