"""A tiny untrained agent saved as a checkpoint: the command flows do not care how good it is."""

import pytest


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory):
    from twinnav.agent.checkpoint import save_checkpoint
    from twinnav.agent.config import TD3Config
    from twinnav.agent.td3 import TD3
    from twinnav.envs.config import NavConfig

    cfg = TD3Config(hidden=(32, 32), replay_size=5000, priority_size=5000, seed=3)
    agent = TD3(24, 2, cfg)
    run = tmp_path_factory.mktemp("tiny-model")
    save_checkpoint(run, agent, cfg, {"nav": NavConfig().to_dict()})
    return run
