"""SB3 on twinnav: SB3's env checker, the batched SB3 VecEnv against SB3's DummyVecEnv, a learn."""

import warnings

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from stable_baselines3 import TD3  # noqa: E402
from stable_baselines3.common.env_checker import check_env  # noqa: E402
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecMonitor  # noqa: E402

import twinnav.envs.sb3 as sb3mod  # noqa: E402
from twinnav.envs.lidar_nav import LidarNavEnv  # noqa: E402
from twinnav.envs.sb3 import make_sb3_vec_env  # noqa: E402
from twinnav.errors import UserError  # noqa: E402

SHORT = {"max_steps": 60}  # episodes end by the limit often, by collisions sometimes


def test_sb3_check_env_accepts_the_single_env_without_warnings():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(LidarNavEnv("train"), warn=True)


def test_batched_vec_env_equals_sb3_dummy_vec_env_step_for_step():
    n, steps = 3, 200
    ours = make_sb3_vec_env(n, "train", config=SHORT)
    theirs = DummyVecEnv([lambda: LidarNavEnv("train", SHORT) for _ in range(n)])
    assert isinstance(ours, VecEnv)
    ours.seed(7)
    theirs.seed(7)
    np.testing.assert_array_equal(ours.reset(), theirs.reset())
    rng = np.random.default_rng(0)
    truncations = terminations = 0
    for _ in range(steps):
        actions = rng.uniform([0.3, -1], [1, 1], (n, 2)).astype(np.float32)  # mostly ahead
        o1, r1, d1, i1 = ours.step(actions)
        o2, r2, d2, i2 = theirs.step(actions)
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)
        np.testing.assert_array_equal(d1, d2)
        for a, b in zip(i1, i2, strict=True):
            assert a["TimeLimit.truncated"] == b["TimeLimit.truncated"]
            assert ("terminal_observation" in a) == ("terminal_observation" in b)
            if "terminal_observation" in a:
                np.testing.assert_array_equal(a["terminal_observation"], b["terminal_observation"])
                assert a["episode"]["l"] <= SHORT["max_steps"]
                truncations += a["TimeLimit.truncated"]
                terminations += not a["TimeLimit.truncated"]
    assert truncations > 0 and terminations > 0


def test_seeding_reproduces_and_differs():
    def first_obs(seed):
        env = make_sb3_vec_env(2, "train", seed=seed)
        return env.reset()

    np.testing.assert_array_equal(first_obs(3), first_obs(3))
    assert not np.array_equal(first_obs(3), first_obs(4))


def test_attributes_reach_the_batched_env():
    env = make_sb3_vec_env(3, ["train", "test-static", "easy"], seed=0, config=SHORT)
    assert env.get_attr("max_episode_steps") == [60, 60, 60]
    assert [s.name for s in env.get_attr("scenario", [0, 2])] == ["train", "easy"]
    assert env.get_attr("config")[0].max_steps == 60
    assert env.render_mode is None and env.env_is_wrapped(VecMonitor) == [False] * 3
    env.set_attr("max_episode_steps", 5, indices=1)
    env.reset()
    still = np.tile(env.get_attr("config")[0].twist_to_action(0.0, 0.0), (3, 1))
    for _ in range(4):
        _, _, dones, _ = env.step(still)
        assert not dones[1]
    _, _, dones, infos = env.step(still)
    assert dones[1] and infos[1]["TimeLimit.truncated"] and infos[1]["episode"]["l"] == 5
    assert env.env_method("reset", seed=1)[0][0].shape == (3, 24)
    with pytest.raises(AttributeError):
        env.get_attr("no_such_attribute")
    with pytest.raises(AttributeError):
        env.env_method("reset", indices=[0])


def test_td3_learns_on_the_batched_vec_env():
    env = VecMonitor(make_sb3_vec_env(4, "train", seed=0))
    model = TD3(
        "MlpPolicy", env, policy_kwargs={"net_arch": [32, 32]}, learning_starts=100,
        batch_size=32, buffer_size=2000, seed=0, device="cpu",
    )  # fmt: skip
    before = [p.detach().clone() for p in model.actor.parameters()]
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny matmuls: extra threads only spin on a busy machine
    try:
        model.learn(500)
    finally:
        torch.set_num_threads(threads)
    assert model.num_timesteps >= 500
    assert any(not torch.equal(a, b) for a, b in zip(before, model.actor.parameters(), strict=True))


def test_without_sb3_one_line_error(monkeypatch):
    monkeypatch.setattr(sb3mod, "VecEnv", None)
    with pytest.raises(UserError, match="stable-baselines3 is not installed"):
        make_sb3_vec_env(2, "train")
