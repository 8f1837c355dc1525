"""One Gymnasium id per family of the suite of unseen worlds: seeded worlds, the spec's limit."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from twinnav.envs import SUITE_ENV_IDS, SUITE_FAMILIES, SUITE_MAX_EPISODE_STEPS
from twinnav.envs.config import NavConfig
from twinnav.sim.suite import family_names, suite_world

STILL = NavConfig().twist_to_action(0.0, 0.0)


def test_the_copied_family_list_is_the_suites_and_the_ids_are_distinct():
    assert list(SUITE_FAMILIES) == family_names()
    assert SUITE_ENV_IDS["u-trap"] == "twinnav/LidarNav-UTrap-v0"
    assert SUITE_ENV_IDS["cul-de-sac"] == "twinnav/LidarNav-CulDeSac-v0"
    assert len(set(SUITE_ENV_IDS.values())) == len(SUITE_FAMILIES)


def test_import_twinnav_registers_every_family_id_without_loading_the_simulator():
    code = (
        "import sys, twinnav, gymnasium as gym\n"
        "from twinnav.envs import SUITE_ENV_IDS\n"
        "limits = {gym.spec(i).max_episode_steps for i in SUITE_ENV_IDS.values()}\n"
        "heavy = [m for m in ('torch', 'numba', 'twinnav.sim') if m in sys.modules]\n"
        "print(sorted(limits), heavy)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=240, check=True
    ).stdout.split()
    assert out == [f"[{SUITE_MAX_EPISODE_STEPS}]", "[]"]


@pytest.mark.parametrize("family", SUITE_FAMILIES)
def test_a_seed_draws_the_familys_world_reproducibly_and_the_env_steps(family):
    env = gym.make(SUITE_ENV_IDS[family])
    obs_a, info_a = env.reset(seed=2)
    assert info_a["world"] == suite_world(family, 2, 0).name
    obs_b, info_b = env.reset(seed=2)
    assert info_b["world"] == info_a["world"]
    np.testing.assert_array_equal(obs_a, obs_b)
    _, info_c = env.reset(seed=3)
    assert info_c["world"] == suite_world(family, 3, 0).name
    assert env.observation_space.contains(obs_a)
    for _ in range(3):
        obs, reward, term, trunc, _ = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs) and np.isfinite(reward)
        if term or trunc:
            break


def test_resets_without_a_seed_play_the_following_worlds_and_suite_seed_picks_the_suite():
    env = gym.make(SUITE_ENV_IDS["doorway"], suite_seed=1)
    env.reset(seed=5)
    _, info = env.reset()
    assert info["world"] == suite_world("doorway", 6, 1).name
    assert env.unwrapped.world_index == 6


def test_check_env_passes_without_warnings_on_a_family():
    env = gym.make(SUITE_ENV_IDS["room-exit"])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def _steps_to_end(env, limit, seed):
    env.reset(seed=seed)
    for t in range(1, limit + 1):
        _, _, term, trunc, _ = env.step(STILL)
        assert not term
        if trunc:
            return t
    return None


def test_the_family_env_truncates_at_the_specs_limit_and_at_a_passed_one():
    env = gym.make(SUITE_ENV_IDS["u-trap"])
    assert env.spec.max_episode_steps == SUITE_MAX_EPISODE_STEPS
    assert env.unwrapped.max_episode_steps == SUITE_MAX_EPISODE_STEPS
    assert env.unwrapped.scenario.max_steps < SUITE_MAX_EPISODE_STEPS  # the world's own is lower
    assert _steps_to_end(env, 1200, seed=0) == SUITE_MAX_EPISODE_STEPS
    short = gym.make(SUITE_ENV_IDS["u-trap"], config={"max_steps": 30}, max_episode_steps=30)
    assert _steps_to_end(short, 100, seed=1) == 30
    assert _steps_to_end(short, 100, seed=1) == 30  # the count restarts at reset
