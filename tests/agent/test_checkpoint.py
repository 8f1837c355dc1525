"""Checkpoints: exact round trips, crash safety, and a clear error for every kind of damage."""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import json
import pickle
import random
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import safetensors.torch
import torch

from twinnav.agent import checkpoint as ckpt_mod
from twinnav.agent.checkpoint import (
    CheckpointError,
    latest_checkpoint,
    load_checkpoint,
    load_policy,
    save_checkpoint,
    save_policy,
)
from twinnav.agent.config import TD3Config
from twinnav.agent.td3 import TD3

OBS, ACT = 6, 2
CFG = TD3Config(hidden=(16, 8), seed=3)


def make_batch(seed: int, n: int = 8):
    rng = np.random.default_rng(seed)
    return SimpleNamespace(
        obs=rng.standard_normal((n, OBS), dtype=np.float32),
        action=rng.uniform(-1, 1, (n, ACT)).astype(np.float32),
        reward=rng.standard_normal(n).astype(np.float32),
        next_obs=rng.standard_normal((n, OBS), dtype=np.float32),
        done=(rng.random(n) < 0.2).astype(np.float32),
        weights=rng.uniform(0.5, 1.5, n).astype(np.float32),
        is_demo=np.zeros(n, bool),
    )


def trained_agent(updates: int = 3) -> TD3:
    agent = TD3(OBS, ACT, CFG)
    for i in range(updates):
        agent.update(make_batch(i))
    return agent


def snapshot(root: Path) -> dict[str, bytes]:
    files = sorted(p for p in root.rglob("*") if p.is_file())
    return {str(p.relative_to(root)): p.read_bytes() for p in files}


def rewrite(folder: Path, name: str, data: bytes) -> None:
    """Replace a file AND fix its hash in meta.json: damage the integrity check cannot see."""
    (folder / name).write_bytes(data)
    meta = json.loads((folder / "meta.json").read_text())
    meta["files"][name] = {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}
    (folder / "meta.json").write_text(json.dumps(meta))


# --- round trips --------------------------------------------------------------------------------


def test_round_trip_is_bit_identical_including_the_next_update(tmp_path):
    agent = trained_agent()
    np_rng = np.random.default_rng(42)
    py_rng = random.Random(7)
    rng_state = {
        "numpy": np_rng.bit_generator.state,
        "python": py_rng.getstate(),
        "torch": torch.get_rng_state(),
        "legacy": np.random.RandomState(1).get_state(),
    }
    arrays = {
        "replay/obs": np.arange(12, dtype=np.float32).reshape(2, 6),
        "priority/tree": np.arange(3),
        "flags": np.array([True, False]),
    }
    path = save_checkpoint(tmp_path, agent, CFG, {"env_steps": 123}, arrays, rng_state)
    assert path == tmp_path / "ckpt-000001"
    assert sorted(p.name for p in path.iterdir()) == [
        "buffers.npz",
        "config.json",
        "meta.json",
        "model.safetensors",
        "optim.safetensors",
        "rng.safetensors",
    ]

    loaded = load_checkpoint(tmp_path)
    assert loaded.path == path and loaded.config == CFG and loaded.meta == {"env_steps": 123}
    assert loaded.info["updates"] == 3 and loaded.info["versions"]["torch"] == torch.__version__
    for name, value in arrays.items():
        np.testing.assert_array_equal(loaded.arrays[name], value)
        assert loaded.arrays[name].dtype == value.dtype

    obs = np.random.default_rng(0).standard_normal((32, OBS)).astype(np.float32)
    np.testing.assert_array_equal(loaded.agent.act(obs), agent.act(obs))
    for i in (10, 11):  # a critic-only and an actor step, smoothing noise included
        out_a, out_b = agent.update(make_batch(i)), loaded.agent.update(make_batch(i))
        assert {k: v for k, v in out_a.items() if k != "td_errors"} == {
            k: v for k, v in out_b.items() if k != "td_errors"
        }
    for module in ("actor", "critic", "actor_target", "critic_target"):
        mine, theirs = agent.state_dict()[module], loaded.agent.state_dict()[module]
        for name, value in mine.items():
            assert torch.equal(value, theirs[name]), f"{module}.{name}"

    restored = np.random.default_rng()
    restored.bit_generator.state = loaded.rng_state["numpy"]
    assert restored.random() == np_rng.random()
    py_back = random.Random()
    py_back.setstate(loaded.rng_state["python"])
    assert py_back.random() == py_rng.random()
    assert torch.equal(loaded.rng_state["torch"], rng_state["torch"])
    np.random.RandomState().set_state(loaded.rng_state["legacy"])


def test_load_accepts_run_folder_and_checkpoint_folder(tmp_path):
    agent = trained_agent()
    first = save_checkpoint(tmp_path, agent, CFG, {"n": 1})
    agent.update(make_batch(5))
    second = save_checkpoint(tmp_path, agent, CFG, {"n": 2})
    assert latest_checkpoint(tmp_path) == second
    assert load_checkpoint(tmp_path).meta == {"n": 2}
    assert load_checkpoint(first).meta == {"n": 1}
    assert load_checkpoint(first).agent.updates == 3 and load_checkpoint(second).agent.updates == 4
    assert not (second / "buffers.npz").exists() and load_checkpoint(second).arrays == {}


def test_keep_prunes_old_checkpoints_only_after_the_new_one(tmp_path):
    agent = trained_agent(0)
    for i in range(4):
        save_checkpoint(tmp_path, agent, CFG, {"i": i}, keep=2)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt-000003", "ckpt-000004", "latest"]
    all_kept = tmp_path / "all"
    for i in range(3):
        save_checkpoint(all_kept, agent, CFG, {"i": i}, keep=None)
    assert len(list(all_kept.glob("ckpt-*"))) == 3


def test_policy_file_is_small_single_and_exact(tmp_path):
    agent = trained_agent()
    path = save_policy(tmp_path / "policy.safetensors", agent, CFG, {"trained_steps": 3})
    assert [p.name for p in tmp_path.iterdir()] == ["policy.safetensors"]
    assert path.stat().st_size < 5_000
    policy = load_policy(path)
    assert policy.config == CFG and policy.meta == {"trained_steps": 3}
    obs = np.random.default_rng(1).standard_normal((16, OBS)).astype(np.float32)
    np.testing.assert_array_equal(policy.act(obs), agent.act(obs))
    from_ckpt = load_checkpoint(path)  # a policy file also gives an agent (fresh critics)
    np.testing.assert_array_equal(from_ckpt.agent.act(obs), agent.act(obs))
    assert torch.equal(from_ckpt.agent.actor_target.l1.weight, agent.actor.l1.weight)


def test_loading_never_unpickles(tmp_path, monkeypatch):
    agent = trained_agent()
    save_checkpoint(tmp_path, agent, CFG, {}, {"a": np.zeros(3)}, {"s": (1, 2)})
    save_policy(tmp_path / "p.safetensors", agent, CFG, {})

    def refuse(*args, **kwargs):
        raise AssertionError("pickle used")

    for target, name in ((torch, "load"), (pickle, "load"), (pickle, "loads")):
        monkeypatch.setattr(target, name, refuse)
    monkeypatch.setattr(pickle, "Unpickler", refuse)
    load_checkpoint(tmp_path)
    load_policy(tmp_path / "p.safetensors")


# --- crash safety -------------------------------------------------------------------------------


class Crash(Exception):
    pass


def crash_on(monkeypatch, should_crash):
    real = ckpt_mod.atomic_write

    @contextlib.contextmanager
    def flaky(path, mode="wb"):
        if should_crash(Path(path)):
            raise Crash(f"killed while writing {Path(path).name}")
        with real(path, mode) as f:
            yield f

    monkeypatch.setattr(ckpt_mod, "atomic_write", flaky)


@pytest.mark.parametrize("victim", ["optim.safetensors", "meta.json", "latest"])
def test_crash_mid_save_keeps_the_previous_checkpoint(tmp_path, monkeypatch, victim):
    agent = trained_agent()
    first = save_checkpoint(tmp_path, agent, CFG, {"n": 1}, {"buf": np.ones(4)})
    agent.update(make_batch(9))
    crash_on(monkeypatch, lambda p: p.name == victim)
    with pytest.raises(CheckpointError, match="previous checkpoint kept"):
        save_checkpoint(tmp_path, agent, CFG, {"n": 2}, {"buf": np.zeros(4)})
    assert latest_checkpoint(tmp_path) == first
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ckpt-000001", "latest"]
    loaded = load_checkpoint(tmp_path)
    assert loaded.meta == {"n": 1} and loaded.agent.updates == 3
    np.testing.assert_array_equal(loaded.arrays["buf"], np.ones(4))


def test_hard_kill_leftovers_are_ignored_then_cleaned(tmp_path):
    agent = trained_agent()
    save_checkpoint(tmp_path, agent, CFG, {"n": 1})
    partial = tmp_path / "ckpt-000002.tmp"  # a save killed part way: no rename, no pointer
    partial.mkdir()
    (partial / "model.safetensors").write_bytes(b"\x10\x00\x00\x00")
    (tmp_path / ".latest.abc.part").write_bytes(b"ckpt-0000")
    assert load_checkpoint(tmp_path).meta == {"n": 1}
    newer = save_checkpoint(tmp_path, agent, CFG, {"n": 2})
    assert not partial.exists() and load_checkpoint(tmp_path).path == newer


def test_save_refuses_what_it_cannot_store_safely(tmp_path):
    agent = trained_agent(0)
    with pytest.raises(CheckpointError, match="does not describe the agent"):
        save_checkpoint(tmp_path, agent, dataclasses.replace(CFG, hidden=(8, 8)), {})
    with pytest.raises(CheckpointError, match="Python objects"):
        save_checkpoint(tmp_path, agent, CFG, {}, {"bad": np.array([{}, 1], dtype=object)})
    with pytest.raises(CheckpointError, match="plain name"):
        save_checkpoint(tmp_path, agent, CFG, {}, {"../escape": np.zeros(2)})
    with pytest.raises(CheckpointError, match="JSON"):
        save_checkpoint(tmp_path, agent, CFG, {"bad": object()})
    with pytest.raises(CheckpointError, match="without pickle"):
        save_checkpoint(tmp_path, agent, CFG, {}, rng_state={"bad": object()})
    assert latest_checkpoint(tmp_path) is None


# --- damage -------------------------------------------------------------------------------------


def _missing(folder):
    (folder / "optim.safetensors").unlink()
    return "file is missing"


def _truncated(folder):
    data = (folder / "model.safetensors").read_bytes()
    (folder / "model.safetensors").write_bytes(data[: len(data) // 2])
    return "truncated"


def _tampered(folder):
    data = bytearray((folder / "model.safetensors").read_bytes())
    data[-5] ^= 0x01
    (folder / "model.safetensors").write_bytes(bytes(data))
    return "sha256 mismatch"


def _tampered_buffers(folder):
    data = bytearray((folder / "buffers.npz").read_bytes())
    data[len(data) // 2] ^= 0xFF
    (folder / "buffers.npz").write_bytes(bytes(data))
    return "sha256 mismatch"


def _config_mismatch(folder):
    config = json.loads((folder / "config.json").read_text())
    config["hidden"] = [32, 8]
    rewrite(folder, "config.json", json.dumps(config).encode())
    return "config does not match the model"


def _config_invalid(folder):
    config = json.loads((folder / "config.json").read_text())
    config["learning_rate"] = 0.1
    rewrite(folder, "config.json", json.dumps(config).encode())
    return "unknown key"


def _not_safetensors(folder):
    rewrite(folder, "model.safetensors", b"this is not a tensor file at all" * 10)
    return "not a safetensors file"


def _pickle_inside(folder):
    rewrite(folder, "model.safetensors", pickle.dumps({"weights": [1, 2, 3]}))
    return "pickle"


def _torch_save_inside(folder):
    torch.save({"w": torch.zeros(2)}, folder / "x.pt")
    rewrite(folder, "model.safetensors", (folder / "x.pt").read_bytes())
    (folder / "x.pt").unlink()
    return "pickle"


def _meta_garbage(folder):
    (folder / "meta.json").write_text("{ not json")
    return "not valid JSON"


def _meta_foreign(folder):
    (folder / "meta.json").write_text(json.dumps({"format": "something-else"}))
    return "not a twinnav checkpoint"


def _bad_pointer(folder):
    (folder.parent / "latest").write_text("ckpt-000099\n")
    return "does not exist"


def _evil_pointer(folder):
    (folder.parent / "latest").write_text("../../etc\n")
    return "does not name a checkpoint folder"


DAMAGE = [
    _missing,
    _truncated,
    _tampered,
    _tampered_buffers,
    _config_mismatch,
    _config_invalid,
    _not_safetensors,
    _pickle_inside,
    _torch_save_inside,
    _meta_garbage,
    _meta_foreign,
    _bad_pointer,
    _evil_pointer,
]


@pytest.mark.parametrize("damage", DAMAGE, ids=[d.__name__.strip("_") for d in DAMAGE])
def test_each_damage_gives_one_clear_error_and_touches_nothing(tmp_path, damage):
    folder = save_checkpoint(tmp_path, trained_agent(1), CFG, {}, {"buf": np.arange(1000.0)})
    reason = damage(folder)
    before = snapshot(tmp_path)
    for target in (tmp_path, folder):
        if damage in (_bad_pointer, _evil_pointer) and target == folder:
            continue
        with pytest.raises(CheckpointError) as info:
            load_checkpoint(target)
        message = str(info.value)
        assert reason in message, message
        assert str(tmp_path) in message and "\n" not in message
        assert info.value.path.startswith(str(tmp_path))
    assert snapshot(tmp_path) == before


def test_bad_paths_and_foreign_files(tmp_path):
    cases = {
        tmp_path / "nope": "does not exist",
        tmp_path: "neither a run folder",
    }
    torch.save({"w": torch.zeros(3)}, tmp_path / "model.pt")
    cases[tmp_path / "model.pt"] = "pickle"
    (tmp_path / "legacy.pkl").write_bytes(pickle.dumps([1, 2], protocol=2))
    cases[tmp_path / "legacy.pkl"] = "pickle"
    (tmp_path / "empty.safetensors").write_bytes(b"")
    cases[tmp_path / "empty.safetensors"] = "truncated or not a safetensors file"
    before = snapshot(tmp_path)
    for path, reason in cases.items():
        with pytest.raises(CheckpointError, match=reason) as info:
            load_checkpoint(path)
        assert str(path) in str(info.value)
    assert snapshot(tmp_path) == before


def test_damaged_policy_files(tmp_path):
    agent = trained_agent()
    path = save_policy(tmp_path / "p.safetensors", agent, CFG, {})
    good = path.read_bytes()
    model_file = save_checkpoint(tmp_path / "run", agent, CFG, {}) / "model.safetensors"
    plain = tmp_path / "plain.safetensors"
    safetensors.torch.save_file({"w": torch.zeros(2)}, plain)
    checks = {
        "tensor data sha256 mismatch": good[:-3] + bytes([good[-3] ^ 1]) + good[-2:],
        "truncated": good[: len(good) - 40],
        "load the folder instead": model_file.read_bytes(),
        "not a twinnav policy file": plain.read_bytes(),
    }
    for reason, data in checks.items():
        path.write_bytes(data)
        for load in (load_policy, load_checkpoint):
            with pytest.raises(CheckpointError) as info:
                load(path)
            assert reason in str(info.value) and str(path) in str(info.value)
        assert path.read_bytes() == data
