"""Real missions on suite worlds with the shipped model: the twin with the planner gets out of a
U-trap and round a long wall where the same seed without it is stuck; the options --planner and
--suite parse, reach the runtime and run ``eval`` in process."""

import json

import pytest

from twinnav.cli import main
from twinnav.cli.parsers import add_commands
from twinnav.experiments.missions import run_mission
from twinnav.experiments.pretrained import load_pretrained
from twinnav.sim.suite import suite_world
from twinnav.twin.retrain import RetrainSettings
from twinnav.twin.runtime import TwinRuntime, TwinSettings


def _short(planner: str) -> TwinSettings:
    # one short retraining at most: what the policy does by itself, not what 60 s of learning do
    return TwinSettings(planner=planner, max_retrainings=1,
                        retrain=RetrainSettings(max_seconds=2.0))  # fmt: skip


@pytest.mark.shipped_model
@pytest.mark.parametrize("family", ["u-trap", "long-wall"])
def test_the_planner_gets_out_where_the_same_seed_without_it_is_stuck(shipped_model, family):
    pre = load_pretrained(str(shipped_model))
    world = suite_world(family, 0, seed=0)
    with_planner = run_mission(world, "td3dt", pre, seed=0, settings=_short("astar"))
    without = run_mission(world, "td3dt", pre, seed=0, settings=_short("none"))
    assert with_planner.outcome == "success", with_planner.summary()
    assert with_planner.physical_collisions == 0
    assert with_planner.method == "td3dt+astar" and without.method == "td3dt"
    assert without.outcome != "success", without.summary()


def _parse(argv):
    import argparse

    p = argparse.ArgumentParser()
    add_commands(p)
    return p.parse_args(argv)


def test_planner_and_suite_options_parse():
    for cmd in (["twin"], ["demo"], ["eval"], ["reproduce", "--out", "x"]):
        args = _parse(cmd + ["--planner", "astar"])
        assert args.planner == "astar"
    assert _parse(["reproduce", "--out", "x"]).planner == "astar"  # beside the paper's methods
    for cmd in (["twin"], ["demo"], ["eval"]):  # the product's default: the measured best
        assert _parse(cmd).planner == "astar"
    args = _parse(["eval", "--suite", "u-trap", "--worlds", "3"])
    assert (args.suite, args.worlds) == ("u-trap", 3)
    with pytest.raises(SystemExit):
        _parse(["twin", "--planner", "rrt"])
    with pytest.raises(SystemExit):
        _parse(["eval", "--worlds", "0"])


def test_the_planner_option_reaches_the_runtime(tiny_model, tmp_path):
    seen = []
    original = TwinRuntime.__init__

    def spy(self, *a, **k):
        original(self, *a, **k)
        seen.append((self.settings.planner, self.navigator is not None))

    TwinRuntime.__init__ = spy
    try:
        rc = main(["twin", "--scenario", "test-close", "--method", "td3dt", "--planner", "astar",
                   "--model", str(tiny_model), "--retrain-seconds", "1",
                   "--json", str(tmp_path / "m.json")])  # fmt: skip
    finally:
        TwinRuntime.__init__ = original
    assert rc == 0 and seen == [("astar", True)]
    assert json.loads((tmp_path / "m.json").read_text())["method"] == "td3dt+astar"


def test_eval_suite_runs_in_process_with_per_family_figures(tiny_model, tmp_path, capsys):
    out = tmp_path / "eval.json"
    rc = main(["eval", "--method", "td3dt", "--planner", "astar", "--suite", "u-trap",
               "--worlds", "1", "--model", str(tiny_model), "--retrain-seconds", "1",
               "--json", str(out)])  # fmt: skip
    assert rc == 0
    report = json.loads(out.read_text())
    assert report["method"] == "td3dt+astar" and report["episodes"] == 1
    assert list(report["per_family"]) == ["u-trap"]
    assert report["missions"][0]["scenario"] == "suite-u-trap-0-000"
    captured = capsys.readouterr()
    assert "u-trap" in captured.out
    # the status line names the world, not the Scenario object's repr
    assert "Scenario(" not in captured.err
    assert "suite-u-trap-0-000:0" in captured.err


def test_eval_unknown_suite_is_one_line(tiny_model, capsys):
    rc = main(["eval", "--suite", "mazes", "--model", str(tiny_model)])
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "mazes" in err[0] and "u-trap" in err[0]
