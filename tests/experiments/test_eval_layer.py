"""``twinnav eval --workers N``: the evaluation's episodes and missions as execution-layer tasks on
a real local process pool, with the same seeded results as the in-process path."""

import json

from twinnav.cli import main
from twinnav.experiments.eval_layer import layer_episodes
from twinnav.experiments.evaluate import run_episodes
from twinnav.experiments.execution import PoolBackend
from twinnav.experiments.missions import load_pretrained


def _rows(eps):
    return [(e.scenario, e.seed, e.outcome, e.steps) for e in eps]


def test_td3_episodes_on_two_workers_equal_the_in_process_ones(tiny_model):
    scenarios, pre = ["test-static", "test-close"], load_pretrained(str(tiny_model))
    here = run_episodes(pre.agent.act, scenarios, 2, 5, pre.nav)
    pool = layer_episodes(PoolBackend(2), str(tiny_model), scenarios, 2, 5)
    assert _rows(pool) == _rows(here)
    assert [e.seed for e in pool] == [5, 6, 5, 6]


def _eval(tiny_model, out, *extra):
    argv = ["eval", "--method", "td3", "--reality", "ideal", "--scenario", "test-static",
            "--episodes", "2", "--model", str(tiny_model), "--quiet"]  # fmt: skip
    argv += ["--json", str(out)]
    assert main(argv + list(extra)) == 0
    return json.loads(out.read_text())


def test_eval_missions_on_two_workers_give_the_in_process_outcomes_and_steps(tiny_model, tmp_path):
    here = _eval(tiny_model, tmp_path / "here.json")
    pool = _eval(tiny_model, tmp_path / "pool.json", "--workers", "2")
    keys = ("scenario", "seed", "outcome", "steps", "travel_time_s", "min_clearance_m")
    assert [[m[k] for k in keys] for m in pool["missions"]] == [
        [m[k] for k in keys] for m in here["missions"]
    ]
    assert [m["seed"] for m in pool["missions"]] == [0, 1]
    assert pool["success_rate"] == here["success_rate"]


def test_what_runs_only_in_process_is_refused_on_the_layer(tiny_model, tmp_path, capsys):
    argv = ["eval", "--method", "td3dt", "--scenario", "test-static", "--workers", "2",
            "--model", str(tiny_model), "--log", str(tmp_path / "x.mcap")]  # fmt: skip
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].endswith("--log runs in this process only; drop --workers/--ray")
    assert not (tmp_path / "x.mcap").exists()
