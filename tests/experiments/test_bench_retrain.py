"""The retraining bench compares both methods from one captured halt, each on its own copy."""

import numpy as np
import torch

from twinnav.experiments.bench_retrain import capture_halt, retrain_from
from twinnav.experiments.missions import load_pretrained
from twinnav.twin.retrain import RetrainSettings


def test_a_captured_halt_retrains_both_ways_from_the_same_state(tiny_model):
    pre = load_pretrained(tiny_model)
    halt = capture_halt("test-close", pre, seed=0)
    assert halt is not None  # an untrained policy cannot solve its first halt
    agent = halt["state"][0]
    before = {k: v.clone() for k, v in agent.actor.state_dict().items()}
    replay_size = len(halt["state"][2])
    pose = halt["snapshot"]["poses"].copy()
    assert 0 < pose[0] < 20 and 0 < pose[1] < 15  # the twin pose at the halt, in the arena
    settings = RetrainSettings(max_episodes=8, max_seconds=10, worlds=2, episode_steps=30)
    results = {m: retrain_from(halt, m, seed=0, settings=settings) for m in ("td3dt", "hitl")}
    assert results["td3dt"].human_steps == 0 and results["hitl"].human_steps > 0
    assert all(r.updates > 0 for r in results.values())
    # the captured halt itself is untouched: the second method started where the first did
    for k, v in agent.actor.state_dict().items():
        assert torch.equal(v, before[k]), k
    assert len(halt["state"][2]) == replay_size
    np.testing.assert_array_equal(halt["snapshot"]["poses"], pose)


def test_the_bench_on_two_worker_processes_gives_the_in_process_rows(tiny_model):
    """Each halt is one execution-layer task; the retrainings count updates, not seconds, so the
    same seeds give the same rows in worker processes as here."""
    from twinnav.experiments.bench_retrain import run
    from twinnav.experiments.execution import PoolBackend

    settings = RetrainSettings(max_episodes=4, max_updates=40, worlds=2, episode_steps=20)
    kw = dict(seeds=2, scenarios=("test-close",), model=tiny_model, repeats=1, log=lambda m: None)
    here = run(settings=settings, **kw)
    assert here["retrainings"] == 2  # both seeds halted and retrained both ways: it ran
    along = [r["hitl"]["human_way_steps"] for r in here["pairs"]]
    assert here["hitl_along_human_way"] == sum(1 for k in along if k > 0)
    assert all(r["td3dt"]["human_way_steps"] == 0 for r in here["pairs"])  # no human, no way

    def strip(out):
        return [(r["scenario"], r["seed"], {m: r[m]["updates"] for m in ("td3dt", "hitl")})
                for r in out["pairs"]]  # fmt: skip

    apart = run(settings=settings, backend=PoolBackend(2), **kw)
    assert strip(apart) == strip(here)
