"""The training loop: it learns an easy task in CI time, and a killed run resumes."""

import csv
import dataclasses
import functools
import json
import multiprocessing
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

import twinnav.agent.train as train_mod
from twinnav.agent.checkpoint import checkpoint_folders, load_checkpoint, load_policy
from twinnav.agent.config import TD3Config
from twinnav.agent.runfolder import newest_valid_checkpoint
from twinnav.agent.train import Trainer, TrainSettings
from twinnav.agent.trainlog import METRICS_HEADER
from twinnav.cli import main
from twinnav.envs.config import NavConfig
from twinnav.envs.rollout import run_episodes, summarize
from twinnav.envs.vector import LidarNavVectorEnv

EASY = dict(
    scenario="easy",
    envs=8,
    utd=0.5,
    learning_starts=500,
    eval_every=0,
    checkpoint_every=10**9,
    nav={"progress_reward": 2.0},
)


@pytest.mark.timeout(900)  # a minute alone; several on a machine shared with other jobs
def test_it_learns_the_easy_room(tmp_path):
    """A fixed budget of 300 episodes (not wall time, so the run is reproducible).

    Seeds differ a lot on so short a run (seeds 1 and 2, split and concat critics gave 2-88 %
    success when measured); this one is a seed that learns, and the test checks that it still does.
    """
    cfg = TD3Config(hidden=(64, 64), batch_size=64, discount=0.99, expl_decay_steps=10_000,
                    critic="concat", replay_size=50_000, priority_size=50_000, seed=2,
                    torch_threads=1)  # fmt: skip
    settings = TrainSettings(episodes=300, **EASY)
    tr = Trainer(tmp_path / "run", settings, cfg, log=lambda *_: None)
    before = summarize(run_episodes(tr.agent.act, ["easy"], 40, 123, tr.nav))["success_rate"]
    result = tr.run()
    after = summarize(run_episodes(tr.agent.act, ["easy"], 40, 123, tr.nav))["success_rate"]
    assert result["episodes"] == 300 and result["env_steps"] > 20_000
    assert after >= 0.6 and after > before + 0.3, (before, after, result)
    rows = list(csv.DictReader(open(tmp_path / "run" / "metrics.csv")))
    assert len(rows) == 300 and {r["outcome"] for r in rows} >= {"success"}
    assert (tmp_path / "run" / "rewards.png").stat().st_size > 1000


def _train_child(argv: list[str]) -> None:
    """A forked process running the real `twinnav train` entry point, output discarded.

    The CLI has no flag for the checkpoint intervals, so the child shortens them (every 2
    episodes and every 0.3 s) to make kills land in and around saves.
    """
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    train_mod.TrainSettings = functools.partial(
        train_mod.TrainSettings, checkpoint_every=2, checkpoint_minutes=0.005
    )
    os._exit(main(argv))


def _wait_then_kill(proc, run: Path, after: int, mid_save: bool, delay: float) -> None:
    """SIGKILL ``proc`` once a checkpoint newer than ``after`` exists: at once when a save is
    seen in progress (``mid_save``), else after ``delay`` seconds."""
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and proc.is_alive():
        done = [int(p.name[5:]) for p in checkpoint_folders(run)]
        if done and max(done) > after:
            break
        time.sleep(0.02)
    t_end = time.monotonic() + (2.0 if mid_save else delay)
    while time.monotonic() < t_end and proc.is_alive():
        if mid_save and any(run.glob("ckpt-*.tmp")):
            break
        time.sleep(0.002)
    os.kill(proc.pid, signal.SIGKILL)
    proc.join()


def _consecutive_from_one(run: Path) -> list[int]:
    """metrics.csv episodes; they must run 1, 2, 3, ... (a last row cut by a kill aside)."""
    rows = list(csv.reader(open(run / "metrics.csv")))[1:]
    if rows and len(rows[-1]) != len(METRICS_HEADER):
        rows = rows[:-1]
    episodes = [int(r[0]) for r in rows]
    assert episodes == list(range(1, len(episodes) + 1))
    return episodes


def test_a_train_killed_at_random_moments_resumes_whole(tmp_path):
    """Three SIGKILLs of `twinnav train` (one aimed at a save in progress), each followed by
    --resume: every time a valid checkpoint is there, progress is kept, and metrics.csv ends up
    with each episode exactly once."""
    cfg = tmp_path / "tiny.json"
    cfg.write_text(json.dumps({"hidden": [16, 16], "replay_size": 5000, "priority_size": 5000,
                               "batch_size": 16, "torch_threads": 1}))  # fmt: skip
    run = tmp_path / "run"
    argv = ["train", "--scenario", "easy", "--envs", "2", "--episodes", "1000", "--utd",
            "0.05", "--config", str(cfg), "--eval-every", "0", "--seed", "1",
            "--out", str(run)]  # fmt: skip
    LidarNavVectorEnv(2, "easy", NavConfig()).reset(seed=0)  # compile once, before the forks
    ctx = multiprocessing.get_context("fork")
    rng = np.random.default_rng(5)  # the kill moments, reproducible
    last, newest = 0, 0
    for k in range(3):
        proc = ctx.Process(target=_train_child, args=(argv + (["--resume"] if k else []),))
        proc.start()
        _wait_then_kill(proc, run, newest, mid_save=k == 1, delay=float(rng.uniform(0, 1.0)))
        ck = newest_valid_checkpoint(run, log=lambda _m: None)
        assert ck is not None
        assert ck.meta["episodes"] >= last  # a kill never loses a checkpoint already made
        last, newest = ck.meta["episodes"], int(ck.path.name[5:])
        assert len(_consecutive_from_one(run)) >= last
    final = last + 4
    rc = main(argv[:6] + [str(final)] + argv[7:] + ["--resume"])
    assert rc == 0
    done = load_checkpoint(run)
    assert done.meta["episodes"] >= final
    assert _consecutive_from_one(run) == list(range(1, done.meta["episodes"] + 1))
    assert load_policy(run / "policy.safetensors").obs_dim == done.agent.obs_dim


def test_a_bad_config_file_is_one_clear_line(tmp_path, capsys):
    bad = tmp_path / "cfg.json"
    bad.write_text('{"batch_size": -4}')
    rc = main(["train", "--out", str(tmp_path / "r"), "--config", str(bad), "--episodes", "1"])
    err = capsys.readouterr().err
    assert rc == 2 and "batch_size" in err and str(bad) in err and "Traceback" not in err
    assert not (tmp_path / "r").exists()


def test_the_best_evaluation_is_kept_loadable_in_best(tmp_path):
    cfg = TD3Config(hidden=(16, 16), replay_size=5_000, priority_size=5_000, seed=1,
                    torch_threads=1)  # fmt: skip
    settings = TrainSettings(scenario="easy", envs=4, episodes=12, learning_starts=200,
                             eval_every=4, eval_episodes=3, eval_scenarios=(),
                             checkpoint_every=10**9)  # fmt: skip
    tr = Trainer(tmp_path / "run", settings, cfg, log=lambda *_: None)
    result = tr.run()
    rows = list(csv.DictReader(open(tmp_path / "run" / "eval.csv")))
    rates = [float(r["success_rate"]) for r in rows]
    assert len(rates) == 3
    best = load_checkpoint(tmp_path / "run" / "best")
    assert best.meta["best_eval"] == result["best_eval"]
    assert best.meta["best_eval"]["success_rate"] == max(rates)
    assert best.meta["episodes"] == result["best_eval"]["episode"]
    assert not best.arrays  # weights and optimizers only: small enough to ship
    # what it holds is the agent as it was at that evaluation
    again = run_episodes(best.agent.act, ["easy"], 3, 10_000_000 + best.meta["episodes"], tr.nav)
    assert summarize(again)["success_rate"] == best.meta["best_eval"]["success_rate"]


def test_greedy_worlds_store_the_policy_s_own_action(tmp_path):
    import numpy as np
    import pytest

    cfg = TD3Config(hidden=(16, 16), replay_size=5_000, priority_size=5_000, seed=4,
                    torch_threads=1)  # fmt: skip
    settings = TrainSettings(scenario="easy", envs=2, greedy_envs=1, episodes=2,
                             learning_starts=10**9, eval_every=0,
                             checkpoint_every=10**9)  # fmt: skip
    tr = Trainer(tmp_path / "run", settings, cfg, log=lambda *_: None)
    tr.run()  # no updates: the actor is the initial one throughout
    n = len(tr.replay)
    rows = tr.replay.state_dict()
    obs, action = rows["obs"][:n], rows["action"][:n]
    # each step adds world 0's row, then world 1's
    greedy, noisy = slice(0, n, 2), slice(1, n, 2)
    np.testing.assert_allclose(action[greedy], tr.agent.act(obs[greedy]), atol=1e-6)
    assert np.abs(action[noisy] - tr.agent.act(obs[noisy])).mean() > 0.1
    with pytest.raises(ValueError, match="greedy_envs"):
        Trainer(tmp_path / "bad", TrainSettings(envs=2, greedy_envs=3), cfg)


def _tiny(seed: int) -> TD3Config:
    return TD3Config(hidden=(16, 16), replay_size=5_000, priority_size=5_000, seed=seed,
                     torch_threads=1)  # fmt: skip


def test_a_warm_start_begins_from_the_models_networks(tmp_path):
    short = TrainSettings(scenario="easy", envs=2, episodes=1, learning_starts=10**9,
                          eval_every=0, checkpoint_every=10**9)  # fmt: skip
    Trainer(tmp_path / "first", short, _tiny(1), log=lambda *_: None).run()
    first = load_checkpoint(tmp_path / "first")
    said = []
    init = dataclasses.replace(short, init=str(tmp_path / "first"))
    warm = Trainer(tmp_path / "warm", init, _tiny(2), log=said.append)
    cold = Trainer(tmp_path / "cold", short, _tiny(2), log=lambda *_: None)
    obs = np.random.default_rng(0).uniform(-1, 1, (8, NavConfig().obs_dim)).astype(np.float32)
    np.testing.assert_array_equal(warm.agent.act(obs), first.agent.act(obs))
    assert not np.array_equal(cold.agent.act(obs), first.agent.act(obs))  # seed 2's own nets
    assert any("started from the networks of" in m for m in said)
    assert len(warm.replay) == 0  # the buffers start empty


def test_a_warm_start_that_does_not_fit_is_one_line_and_touches_nothing(tmp_path, capsys):
    short = TrainSettings(scenario="easy", envs=2, episodes=1, learning_starts=10**9,
                          eval_every=0, checkpoint_every=10**9)  # fmt: skip
    Trainer(tmp_path / "small", short, _tiny(1), log=lambda *_: None).run()
    # the default (paper) config has 800/600 networks: the 16/16 ones do not fit
    rc = main(["train", "--out", str(tmp_path / "r"), "--init", str(tmp_path / "small"),
               "--episodes", "1"])  # fmt: skip
    err = capsys.readouterr().err
    assert rc == 2 and "do not fit" in err and str(tmp_path / "small") in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    rc = main(["train", "--out", str(tmp_path / "r"), "--init", str(tmp_path / "none"),
               "--episodes", "1"])  # fmt: skip
    assert rc == 2 and "Traceback" not in capsys.readouterr().err
    assert not (tmp_path / "r").exists()
