"""The recipe that trained the shipped model (``src/twinnav/models/td3-husky``).

The paper's Table I is :class:`~twinnav.agent.config.TD3Config`'s default. The shipped model
changes what had to change for learning to work within minutes on a 2-core CPU; docs/TRAINING.md
gives the measurement behind each change:

* hidden (256, 256) instead of (800, 600), batch 64, 0.5 updates per env step: about 3x the
  gradient updates per second and more samples per update on a CPU;
* exploration noise decaying over 50,000 steps instead of 500,000 (the run is ~10x shorter);
* discount 0.99 instead of 0.99999: with gamma so close to 1 and time-outs bootstrapped, driving
  in circles at +v/2 a step is worth far more than the +100 goal, and the policies we trained
  collapsed into circling time-outs (docs/TRAINING.md);
* a potential-based progress reward, 2 per metre of goal distance gained (Ng et al. 1999: it
  leaves the optimal policy unchanged), which cut the spinning-in-place time-outs;
* a cost of 0.25 per step and of 0.1 |a_t - a_(t-1)|^2: the remaining time-outs were the robot
  standing still or dithering on the spot, which cost nothing while time-outs are bootstrapped
  (71 % -> 88-94 % on fresh 100-episode sets);
* evaluation on 100 episodes, and the agent of the best one kept in ``best/`` (what is shipped).
"""

from __future__ import annotations

import dataclasses

from twinnav.agent.config import TD3Config
from twinnav.agent.train import TrainSettings
from twinnav.envs.config import HUSKY_DRIVE_TRAIN

SHIPPED_SETTINGS = TrainSettings(
    scenario="train",
    episodes=100_000,
    envs=16,
    seed=0,
    utd=0.5,
    eval_every=100,
    eval_episodes=100,
    checkpoint_every=100,
    max_minutes=30.0,
    target_success=0.9,
    nav={"progress_reward": 2.0, "time_penalty": 0.25, "smoothness_penalty": 0.1},
)


# ``--recipe husky``: the shipped recipe on the Husky's drive train (envs.config). A policy
# trained on the paper's robot, whose wheels follow every command at once, flips its turn rate
# from step to step and, on the real robot's ramps, swings into the walls of a corridor.
HUSKY_SETTINGS = dataclasses.replace(
    SHIPPED_SETTINGS, nav={**SHIPPED_SETTINGS.nav, **HUSKY_DRIVE_TRAIN}
)


def shipped_td3_config() -> TD3Config:
    return TD3Config(
        discount=0.99,
        expl_decay_steps=50_000,
        hidden=(256, 256),
        batch_size=64,
        replay_size=300_000,
        priority_size=300_000,
        seed=0,
        torch_threads=1,  # one intra-op thread: the simulator and the OS share the 2 cores
    )


def husky_td3_config() -> TD3Config:
    """``--recipe husky``: the shipped hyperparameters, started from the shipped networks
    (``--init``), so exploration starts low: the policy already drives."""
    return dataclasses.replace(shipped_td3_config(), expl_noise_start=0.3, expl_decay_steps=30_000)
