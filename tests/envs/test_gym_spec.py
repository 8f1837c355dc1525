"""Registration by ``import twinnav``, the spec's time limit, truncation as Gymnasium defines it."""

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import twinnav
from twinnav.envs import ENV_ID, MAX_EPISODE_STEPS
from twinnav.envs.config import NavConfig

STILL = NavConfig().twist_to_action(0.0, 0.0)  # stands still: never collides in test-static


def test_import_twinnav_alone_registers_the_id_and_stays_light():
    code = (
        "import sys, twinnav, gymnasium as gym\n"
        f"spec = gym.spec({ENV_ID!r})\n"
        "heavy = [m for m in ('torch', 'numba', 'twinnav.sim', 'twinnav.agent')\n"
        "         if m in sys.modules]\n"
        "env = gym.make(spec.id)\n"
        "print(spec.max_episode_steps, env.spec.max_episode_steps, heavy)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=240, check=True
    ).stdout.split()
    assert out == ["500", "500", "[]"]
    assert twinnav.__version__


def test_check_env_passes_without_warnings():
    env = gym.make(ENV_ID, scenario="train")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped)


def _steps_to_end(env, limit):
    env.reset(seed=1)
    for t in range(1, limit + 1):
        _, _, term, trunc, _ = env.step(STILL)
        assert not term
        if trunc:
            return t
    return None


def test_wrapped_and_bare_env_truncate_at_the_same_step_without_warnings():
    wrapped = gym.make(ENV_ID, scenario="test-static")
    bare = gym.make(ENV_ID, scenario="test-static", max_episode_steps=-1)  # no TimeLimit
    assert wrapped.spec.max_episode_steps == MAX_EPISODE_STEPS
    assert bare.unwrapped.max_episode_steps == MAX_EPISODE_STEPS
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _steps_to_end(wrapped, 600) == MAX_EPISODE_STEPS
        assert _steps_to_end(bare, 600) == MAX_EPISODE_STEPS
        # a second episode counts from zero again in both
        assert _steps_to_end(wrapped, 600) == MAX_EPISODE_STEPS


def test_a_config_limit_passed_to_make_agrees_with_the_spec():
    env = gym.make(ENV_ID, scenario="test-static", config={"max_steps": 40}, max_episode_steps=40)
    assert env.spec.max_episode_steps == 40 and env.unwrapped.max_episode_steps == 40
    assert _steps_to_end(env, 100) == 40


@pytest.mark.parametrize("limit", [None, 30])
def test_make_vec_passes_the_spec_limit_to_the_batched_env(limit):
    kw = {} if limit is None else {"max_episode_steps": limit}
    vec = gym.make_vec(
        ENV_ID, num_envs=2, vectorization_mode="vector_entry_point", scenario="test-static", **kw
    )
    want = MAX_EPISODE_STEPS if limit is None else limit
    np.testing.assert_array_equal(vec.unwrapped.max_episode_steps, [want, want])
    vec.reset(seed=0)
    actions = np.tile(STILL, (2, 1))
    for t in range(1, want + 1):
        _, _, term, trunc, info = vec.step(actions)
        assert not term.any()
        assert trunc.all() == (t == want) and trunc.any() == (t == want)
    assert info["_final_obs"].all()
