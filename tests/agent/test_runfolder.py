"""A run folder is never lost to a new `train`, and resumes from its newest valid checkpoint."""

from __future__ import annotations

import csv
import hashlib
import io
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from twinnav.agent.checkpoint import checkpoint_folders, load_checkpoint
from twinnav.agent.config import TD3Config
from twinnav.agent.train import Trainer, TrainSettings
from twinnav.cli import main
from twinnav.errors import CheckpointError, UserError

CFG = TD3Config(hidden=(16, 16), replay_size=4_000, priority_size=4_000, seed=3, torch_threads=1)
SETTINGS = TrainSettings(scenario="easy", envs=2, episodes=6, learning_starts=50, utd=0.1,
                         eval_every=0, checkpoint_every=2)  # fmt: skip


def quiet(*_):
    pass


@pytest.fixture(scope="module")
def trained(tmp_path_factory) -> Path:
    """A real short run: two checkpoint folders kept, metrics.csv, settings.json."""
    run = tmp_path_factory.mktemp("trained") / "run"
    Trainer(run, SETTINGS, CFG, log=quiet).run()
    assert len(checkpoint_folders(run)) == 2
    return run


@pytest.fixture
def run(trained, tmp_path) -> Path:
    copy = tmp_path / "run"
    shutil.copytree(trained, copy)
    return copy


def snapshot(root: Path) -> dict[str, bytes]:
    return {str(p.relative_to(root)): p.read_bytes() for p in root.rglob("*") if p.is_file()}


def metrics_episodes(run: Path) -> list[int]:
    return [int(r["episode"]) for r in csv.DictReader(open(run / "metrics.csv"))]


def test_train_into_an_existing_run_refuses_and_touches_nothing(run, capsys):
    before = snapshot(run)
    rc = main(["train", "--scenario", "easy", "--episodes", "2", "--out", str(run)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "Traceback" not in err and len(err.splitlines()) == 1
    assert "already holds a training run" in err and "--resume" in err and "--restart" in err
    assert snapshot(run) == before


def test_out_naming_a_file_is_one_line(tmp_path, capsys):
    target = tmp_path / "notes.txt"
    target.write_text("keep me")
    rc = main(["train", "--scenario", "easy", "--episodes", "2", "--out", str(target)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "names a file" in err
    assert target.read_text() == "keep me"


def test_restart_moves_the_old_run_aside_intact(run):
    before = snapshot(run)
    messages = []
    tr = Trainer(run, SETTINGS, CFG, restart=True, log=messages.append)
    siblings = [p for p in run.parent.iterdir() if p.name.startswith("run.old-")]
    assert len(siblings) == 1 and snapshot(siblings[0]) == before
    assert not run.exists() and str(siblings[0]) in messages[0]
    assert tr.episodes == 0
    with pytest.raises(UserError, match="exclude each other"):
        Trainer(run, SETTINGS, CFG, resume=True, restart=True, log=quiet)


def newest_two(run: Path) -> tuple[Path, Path]:
    newest, older = checkpoint_folders(run)
    return newest, older


@pytest.mark.parametrize("damage", ["no latest", "garbage latest", "newest corrupt"])
def test_resume_takes_the_newest_valid_checkpoint(run, damage):
    newest, older = newest_two(run)
    if damage == "no latest":
        (run / "latest").unlink()
        want = newest
    elif damage == "garbage latest":
        (run / "latest").write_text("../../etc\n")
        want = newest
    else:
        model = newest / "model.safetensors"
        data = bytearray(model.read_bytes())
        data[-1] ^= 0xFF
        model.write_bytes(bytes(data))
        want = older
    messages = []
    tr = Trainer(run, SETTINGS, CFG, resume=True, log=messages.append)
    expected = load_checkpoint(want)
    assert tr.episodes == expected.meta["episodes"] > 0
    assert tr.env_steps == expected.meta["env_steps"]
    assert len(tr.replay) == int(expected.arrays["replay/size"])
    assert f"from {want.name}" in messages[-1] or any(f"from {want.name}" in m for m in messages)
    assert metrics_episodes(run) == list(range(1, tr.episodes + 1))


def test_resumed_metrics_have_no_duplicated_rows(run):
    newest, _ = newest_two(run)
    episodes = load_checkpoint(newest).meta["episodes"]
    rows = (run / "metrics.csv").read_text().splitlines()
    # rows a killed run wrote after its checkpoint, and a row cut by the kill
    extra = [f"{episodes + 1},99,0,1.0,5,timeout,0.1,1.0", f"{episodes + 2},10"]
    (run / "metrics.csv").write_text("\n".join(rows + extra) + "\n")
    tr = Trainer(run, dataclass_replace(SETTINGS, episodes=episodes + 3), CFG, resume=True,
                 log=quiet)  # fmt: skip
    assert metrics_episodes(run) == list(range(1, episodes + 1))
    tr.run()
    got = metrics_episodes(run)
    assert got == list(range(1, len(got) + 1)) and len(got) == tr.episodes >= episodes + 3


def dataclass_replace(s, **kw):
    import dataclasses

    return dataclasses.replace(s, **kw)


def set_meta(folder: Path, **fields) -> None:
    info = json.loads((folder / "meta.json").read_text())
    info["meta"].update(fields)
    (folder / "meta.json").write_text(json.dumps(info))


def reshape_buffer(folder: Path) -> None:
    """A reshaped replay buffer, with its hash and size in meta.json updated to match."""
    with np.load(folder / "buffers.npz", allow_pickle=False) as npz:
        arrays = {k: npz[k] for k in npz.files}
    arrays["replay/obs"] = arrays["replay/obs"].reshape(-1, 2, arrays["replay/obs"].shape[1] // 2)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    data = buf.getvalue()
    (folder / "buffers.npz").write_bytes(data)
    info = json.loads((folder / "meta.json").read_text())
    info["files"]["buffers.npz"] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
    (folder / "meta.json").write_text(json.dumps(info))


META_DAMAGE = {
    "env_steps text": (lambda f: set_meta(f, env_steps="abc"), "meta.env_steps"),
    "negative episodes": (lambda f: set_meta(f, episodes=-50), "meta.episodes"),
    "episodes above steps": (lambda f: set_meta(f, episodes=10**9), "meta.episodes"),
    "garbage rng": (lambda f: set_meta(f, rng={"bit_generator": "PCG64", "state": 7}), "meta.rng"),
    "rng text": (lambda f: set_meta(f, rng="xyz"), "meta.rng"),
    "nav unknown key": (lambda f: set_meta(f, nav={"warp_drive": 1}), "meta.nav"),
    "nav not an object": (lambda f: set_meta(f, nav=[1, 2]), "meta.nav"),
    "elapsed nan": (lambda f: set_meta(f, elapsed_s=float("nan")), "meta.elapsed_s"),
    "best_eval text": (lambda f: set_meta(f, best_eval="great"), "meta.best_eval"),
    "reshaped buffer": (reshape_buffer, "buffers.npz"),
}


@pytest.mark.parametrize("damage", sorted(META_DAMAGE))
def test_a_bad_checkpoint_meta_field_is_one_error_and_nothing_is_lost(run, damage):
    newest, older = newest_two(run)
    shutil.rmtree(older)  # the only checkpoint: nothing to fall back to
    make, key = META_DAMAGE[damage]
    make(newest)
    before = snapshot(run)
    with pytest.raises(CheckpointError) as info:
        Trainer(run, SETTINGS, CFG, resume=True, log=quiet)
    message = str(info.value)
    assert key in message and "\n" not in message and str(newest) in message
    assert snapshot(run) == before


def test_a_bad_meta_field_through_the_cli_is_one_line(run, capsys):
    newest, older = newest_two(run)
    shutil.rmtree(older)
    set_meta(newest, env_steps="abc")
    before = snapshot(run)
    rc = main(["train", "--scenario", "easy", "--episodes", "8", "--resume", "--out", str(run)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "Traceback" not in err and "meta.env_steps" in err.splitlines()[-1]
    assert snapshot(run) == before
