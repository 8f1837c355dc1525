"""``twinnav sweep``: the file's validation, a tiny grid on the pool, resuming and skipping runs."""

import json

import pytest

from twinnav.cli import main
from twinnav.errors import SourcedError
from twinnav.experiments.execution import PoolBackend
from twinnav.experiments.sweep import SweepError, load_sweep, run_sweep

TINY = """
name: tiny
seeds: 1
config: {hidden: [16, 16], replay_size: 2000, priority_size: 2000}
grid:
  actor_lr: [0.0005]
train: {episodes: 4, envs: 2, learning_starts: 30, eval_every: 0, checkpoint_every: 2,
        nav: {max_steps: 20}}
eval: {scenarios: [test-static], episodes: 2}
"""


@pytest.mark.parametrize(
    "text, key, problem",
    [
        ("seeds: 0", "seeds", "must be >= 1"),
        ("seeds: [1, 1]", "seeds", "repeat"),
        ("recipe: fancy", "recipe", "paper or shipped"),
        ("grid: {actor_lr: 0.1}", "grid.actor_lr", "non-empty list"),
        ("grid: {actor_lr: [-1.0]}", "actor_lr", "must be > 0"),
        ("grid: {bogus: [1]}", "bogus", "unknown key"),
        ("train: {episodes: many}", "train.episodes", "expected a int"),
        ("train: {wheels: 4}", "train.wheels", "unknown TrainSettings field"),
        ("eval: {scenarios: [no-such-world]}", "eval.scenarios[0]", "no such built-in"),
        ("colour: red", "colour", "unknown key"),
        ("seeds: [1, 2", "line", "invalid YAML"),
    ],
)
def test_a_bad_sweep_file_fails_with_one_line_naming_the_key(file_error, text, key, problem):
    assert isinstance(file_error(load_sweep, SweepError, text, key, problem), SourcedError)


def test_the_cli_prints_a_bad_sweep_as_one_line(tmp_path, capsys):
    p = tmp_path / "bad.yaml"
    p.write_text("seeds: -2")
    assert main(["sweep", str(p), "--out", str(tmp_path / "o"), "--workers", "1"]) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0 and "seeds: must be >= 1" in err


def test_grid_runs_are_seeds_times_combinations(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("seeds: [3, 4, 5]\ngrid: {actor_lr: [0.001, 0.002], batch_size: [20, 40]}")
    runs = load_sweep(p).runs()
    assert len(runs) == 12 and len({r["key"] for r in runs}) == 12
    assert runs[0]["overrides"] == {"actor_lr": 0.001, "batch_size": 20} and runs[0]["seed"] == 3


def test_a_sweep_trains_evaluates_summarises_and_skips_finished_runs(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text(TINY)
    out = tmp_path / "out"
    summary = run_sweep(p, out, PoolBackend(1), log=lambda m: None)
    assert [r["status"] for r in summary["runs"]] == ["ok"]
    for r in summary["runs"]:
        run = out / "runs" / r["key"]
        assert (run / "train" / "policy.safetensors").is_file()
        assert json.loads((run / "eval.json").read_text())["episodes"] == 2
        assert r["episodes"] >= 4 and r["worker"].split(":")[1].isdigit()  # host:pid
    assert "actor_lr=0.0005" in (out / "summary.md").read_text()
    assert (out / "summary.csv").read_text().count("\n") == 2  # header + 1 run
    before = {q: q.stat().st_mtime_ns for q in out.rglob("run.json")}
    logs = []
    run_sweep(p, out, PoolBackend(1), log=logs.append)
    assert "0 to run" in logs[0]
    assert {q: q.stat().st_mtime_ns for q in out.rglob("run.json")} == before


def test_an_interrupted_run_resumes_from_its_checkpoint(tmp_path):
    from twinnav.agent.train import Trainer
    from twinnav.experiments.sweep import _td3_config, _train_settings

    p = tmp_path / "s.yaml"
    p.write_text(TINY)
    sw = load_sweep(p)
    run = sw.runs()[0]
    folder = tmp_path / "out" / "runs" / run["key"] / "train"
    half = _train_settings(sw.recipe, {**sw.train, "episodes": 2}, run["seed"])
    Trainer(folder, half, _td3_config(sw, run), log=lambda m: None).run()  # stopped at 2 of 4
    summary = run_sweep(p, tmp_path / "out", PoolBackend(1), log=lambda m: None)
    row = summary["runs"][0]
    assert row["resumed"] is True and row["episodes"] >= 4
    episodes = (folder / "metrics.csv").read_text().splitlines()[1:]
    assert int(episodes[-1].split(",")[0]) == row["episodes"]  # one metrics file, continued
