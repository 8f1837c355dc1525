"""The user-facing flows end to end: eval (JSON keys), twin, demo, reproduce --quick."""

import json

import numpy as np
import pytest
from PIL import Image

from twinnav.cli import main


def test_eval_td3_in_simulation_writes_the_documented_keys(tiny_model, tmp_path, capsys):
    out = tmp_path / "td3.json"
    rc = main(
        [
            "eval",
            "--method",
            "td3",
            "--scenario",
            "test-static",
            "--scenario",
            "easy",
            "--episodes",
            "3",
            "--model",
            str(tiny_model),
            "--json",
            str(out),
        ]
    )
    assert rc == 0
    r = json.loads(out.read_text())
    for key in (
        "method",
        "episodes",
        "success_rate",
        "collision_rate",
        "timeout_rate",
        "mean_travel_time_s",
        "per_scenario",
    ):
        assert key in r
    assert r["episodes"] == 6 and set(r["per_scenario"]) == {"test-static", "easy"}
    assert r["success_rate"] + r["collision_rate"] + r["timeout_rate"] == pytest.approx(1.0)
    assert "success" in capsys.readouterr().out


def test_eval_td3dt_mission_keys(tiny_model, tmp_path):
    out = tmp_path / "dt.json"
    rc = main(
        [
            "eval",
            "--method",
            "td3dt",
            "--reality",
            "ideal",
            "--scenario",
            "test-close",
            "--episodes",
            "1",
            "--model",
            str(tiny_model),
            "--retrain-seconds",
            "3",
            "--json",
            str(out),
        ]
    )
    assert rc == 0
    r = json.loads(out.read_text())
    for key in (
        "mean_mission_time_s",
        "retrainings",
        "mean_retrain_time_s",
        "physical_collisions",
        "min_clearance_m",
    ):
        assert key in r
    assert r["physical_collisions"] == 0  # the twin halts an untrained policy before contact
    assert r["retrainings"] >= 1


def test_bad_model_path_is_one_clear_line(tmp_path, capsys):
    rc = main(["eval", "--method", "td3", "--model", str(tmp_path / "nothing-here")])
    err = capsys.readouterr().err
    assert rc == 2 and "nothing-here" in err and len(err.strip().splitlines()) == 1


def test_twin_command_writes_a_gif(tiny_model, tmp_path, capsys):
    gif = tmp_path / "twin.gif"
    rc = main(
        [
            "twin",
            "--scenario",
            "test-close",
            "--method",
            "hitl",
            "--reality",
            "default",
            "--model",
            str(tiny_model),
            "--retrain-seconds",
            "3",
            "--gif",
            str(gif),
        ]
    )
    assert rc == 0
    img = Image.open(gif)
    assert img.n_frames > 5
    text = capsys.readouterr().out
    assert "retraining 1" in text and "test-close / hitl" in text


def test_demo_end_to_end_over_an_earlier_demo_with_force(tiny_model, tmp_path):
    from twinnav.experiments.demo import run
    from twinnav.twin.retrain import RetrainSettings

    out = tmp_path / "demo"
    out.mkdir()
    (out / "summary.json").write_text("{}")  # an earlier demo: --force overwrites it
    # bounded by episodes, not by the wall clock: the operator steers however loaded the machine
    retrain = RetrainSettings(max_episodes=2, max_seconds=300, worlds=2, episode_steps=30)
    summary = run(
        out=out, scenario="test-close", model=str(tiny_model), retrain=retrain, force=True
    )
    assert json.loads((out / "summary.json").read_text())["method"] == "hitl"
    assert (out / "twin.gif").stat().st_size > 0 and (out / "summary.md").exists()
    assert summary["method"] == "hitl" and summary["retrainings"]
    modes = [t["to"] for t in summary["transitions"]]
    assert "HALTED" in modes and ("RETRAINING" in modes or "HUMAN" in modes)
    assert summary["human_steps"] > 0  # the scripted operator steered


def test_reproduce_quick_writes_every_section_and_figure(tiny_model, tmp_path):
    from twinnav.experiments.reproduce import run

    out = tmp_path / "repro"
    res = run(
        out,
        quick=True,
        seeds=1,
        model=str(tiny_model),
        workers=1,
        retrain_seconds=2,
        scenarios=("test-close", "easy"),
        log=lambda *_: None,
    )
    readme = (out / "README.md").read_text()
    for section in ("Table III", "Mission time", "Success per scenario", "Figures"):
        assert section in readme
    rows = [line for line in readme.splitlines() if line.startswith("| Success rate")]
    assert len(rows) == 1 and rows[0].count("%") >= 6
    assert set(res["methods"]) == {"td3", "td3dt", "hitl"}
    for m in res["methods"].values():
        assert 0.0 <= m["success_rate"] <= 1.0 and m["success_ci"][0] <= m["success_rate"]
        assert m["success_rate"] + m["collision_rate"] + m["timeout_rate"] == pytest.approx(1.0)
    for f in res["figures"].values():
        img = np.asarray(Image.open(out / f))
        assert img.ndim == 3 and img.shape[0] > 50 and img.std() > 0
    data = json.loads((out / "results.json").read_text())
    assert len(data["missions"]) == 6


def test_twin_and_eval_log_mcap_that_an_independent_reader_decodes(tiny_model, tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    for cmd in (
        ["twin", "--scenario", "test-close", "--method", "td3dt", "--reality", "default"],
        [
            "eval",
            "--method",
            "td3dt",
            "--reality",
            "default",
            "--scenario",
            "test-close",
            "--episodes",
            "1",
        ],
    ):
        log = tmp_path / f"{cmd[0]}.mcap"
        rc = main(cmd + ["--model", str(tiny_model), "--retrain-seconds", "2", "--log", str(log)])
        assert rc == 0
        seen = {}
        with open(log, "rb") as f:
            reader = make_reader(f, decoder_factories=[DecoderFactory()])
            for schema, channel, _msg, decoded in reader.iter_decoded_messages():
                seen.setdefault(channel.topic, (schema.name, decoded))
        assert seen["/scan"][0] == "sensor_msgs/msg/LaserScan"
        assert len(seen["/scan"][1].ranges) == 180
        assert seen["/odom"][0] == "nav_msgs/msg/Odometry"
        assert seen["/cmd_vel"][0] == "geometry_msgs/msg/TwistStamped"
        assert seen["/twin/mode"][1].data in ("AUTONOMOUS", "HALTED", "RETRAINING", "HUMAN")
        assert "/twin/obstacles" in seen and "/twin/events" in seen
