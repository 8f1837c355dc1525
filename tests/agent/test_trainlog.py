"""What a training run logs: TensorBoard tags and metrics.csv columns, the progress line."""

import csv
import io

import pytest

from twinnav.agent.config import TD3Config
from twinnav.agent.progress import TrainProgress
from twinnav.agent.train import Trainer, TrainSettings
from twinnav.agent.trainlog import LEARNING_COLUMNS, METRICS_HEADER, CsvLog

TAGS = {
    "losses/critic",
    "losses/actor",
    "values/qf1",
    "values/qf2",
    "values/target",
    "td/mean",
    "td/max",
    "priority/mean",
    "priority/max",
    "charts/noise_sigma",
    "charts/sps",
    "charts/ups",
    "charts/episode_return",
    "charts/success",
    "eval/easy/success",
}


def _short_run(out):
    cfg = TD3Config(hidden=(32, 32), batch_size=32, replay_size=5000, priority_size=5000,
                    seed=1, torch_threads=1)  # fmt: skip
    settings = TrainSettings(scenario="easy", episodes=16, envs=8, learning_starts=100, utd=0.25,
                             eval_every=8, eval_episodes=1, eval_scenarios=(),
                             checkpoint_every=10**6, nav={"max_steps": 40})  # fmt: skip
    return Trainer(out, settings, cfg, log=lambda *_: None).run()


def test_a_short_run_writes_the_learning_statistics_to_tensorboard_and_csv(tmp_path):
    pytest.importorskip("tensorboard")
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    run = tmp_path / "run"
    _short_run(run)
    acc = EventAccumulator(str(run / "tb"))
    acc.Reload()
    tags = set(acc.Tags()["scalars"])
    assert TAGS <= tags, TAGS - tags
    td_max = [e.value for e in acc.Scalars("td/max")]
    td_mean = [e.value for e in acc.Scalars("td/mean")]
    assert all(m >= a for m, a in zip(td_max, td_mean, strict=True))
    assert all(v > 0 for v in (e.value for e in acc.Scalars("priority/max")))

    rows = list(csv.DictReader(open(run / "metrics.csv")))
    assert list(rows[0]) == METRICS_HEADER and len(rows) >= 16
    learned = [r for r in rows if r["critic_loss"]]
    assert learned, "no row after the first update"
    for r in learned:
        for col in LEARNING_COLUMNS:
            float(r[col])  # every learning column is a number once updates ran
        assert float(r["td_max"]) >= float(r["td_mean"]) >= 0
        assert float(r["priority_max"]) >= float(r["priority_mean"]) > 0
        assert float(r["ups"]) >= 0 and float(r["sps"]) >= 0


def test_a_log_with_an_older_header_is_rewritten_keeping_its_rows(tmp_path):
    path = tmp_path / "metrics.csv"
    path.write_text("episode,return\n1,2.5\n2,3.5\n3")  # the last row was cut by a kill
    log = CsvLog(path, ["episode", "return", "td_max"])
    log.write_dict({"episode": 3, "return": 1.0, "td_max": 0.5})
    log.close()
    rows = list(csv.reader(open(path)))
    assert rows == [["episode", "return", "td_max"], ["1", "2.5", ""], ["2", "3.5", ""],
                    ["3", "1.0", "0.5"]]  # fmt: skip


def test_the_progress_fills_by_time_when_the_minutes_end_the_run_first():
    p = TrainProgress(episodes=1000, max_minutes=2.0, stream=io.StringIO())
    assert p.fraction(50, 60.0) == pytest.approx(0.5)  # half the time, 1/20 of the episodes
    assert p.fraction(900, 60.0) == pytest.approx(0.9)  # the episodes end it first
    assert TrainProgress(episodes=100).fraction(25, 1e6) == pytest.approx(0.25)


def test_without_a_terminal_the_progress_is_plain_lines_with_an_eta():
    out = io.StringIO()
    p = TrainProgress(episodes=100, target_success=0.9, stream=out, plain_every=0.0)
    assert p.bar is None  # StringIO is no terminal: no carriage returns
    p.last_eval = 0.45
    p.update(40, 12.0, "success 30%")
    p.write("eval at episode 40")
    p.close(finished=True)
    text = out.getvalue()
    assert "\r" not in text
    line = text.splitlines()[0]
    assert line.startswith("train  40%") and "ETA" in line
    assert "target 90% (last eval 45%)" in line and "success 30%" in line
    assert text.splitlines()[1] == "eval at episode 40"
