"""import-sb3: a real SB3 TD3 archive becomes a twinnav policy that acts like SB3's predict."""

import io
import json
import re
import zipfile
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")

from stable_baselines3 import TD3  # noqa: E402

from twinnav.agent.checkpoint import load_policy  # noqa: E402
from twinnav.agent.sb3_import import import_sb3_td3  # noqa: E402
from twinnav.cli import main  # noqa: E402
from twinnav.envs import ENV_ID  # noqa: E402
from twinnav.errors import CheckpointError  # noqa: E402


@pytest.fixture(scope="module")
def sb3_model(tmp_path_factory):
    """A tiny TD3 (hidden 32/16, not ours) trained 300 steps on the twinnav env, saved."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # tiny matmuls: extra threads only spin on a busy machine
    env = gym.make(ENV_ID, scenario="train")
    model = TD3(
        "MlpPolicy", env, policy_kwargs={"net_arch": [32, 16]}, learning_starts=100,
        batch_size=32, buffer_size=2000, seed=0, device="cpu",
    )  # fmt: skip
    model.learn(300)
    torch.set_num_threads(threads)
    path = tmp_path_factory.mktemp("sb3") / "model.zip"
    model.save(path)
    return model, path


def _rollout_obs(n=64):
    env = gym.make(ENV_ID, scenario="test-dynamic")
    obs, _ = env.reset(seed=5)
    rng = np.random.default_rng(5)
    out = []
    for _ in range(n):
        out.append(obs)
        obs, _, term, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if term or trunc:
            obs, _ = env.reset()
    return np.stack(out)


def test_imported_actor_acts_exactly_like_sb3_predict(sb3_model, tmp_path):
    model, path = sb3_model
    out = import_sb3_td3(path, tmp_path / "p.safetensors")
    policy = load_policy(out)
    assert policy.actor.hidden == (32, 16) and policy.meta["source"] == "stable-baselines3"
    obs = _rollout_obs()
    theirs, _ = model.predict(obs, deterministic=True)
    np.testing.assert_allclose(policy.act(obs), theirs, rtol=0, atol=1e-6)
    assert np.ptp(theirs, axis=0).min() > 1e-3  # the observations give different actions


def test_imported_file_drives_eval_and_export(sb3_model, tmp_path, capsys):
    _, path = sb3_model
    pol = tmp_path / "p.safetensors"
    assert main(["import-sb3", str(path), "--out", str(pol)]) == 0
    report = tmp_path / "r.json"
    args = ["eval", "--model", str(pol), "--episodes", "1", "--scenario", "test-static"]
    assert main([*args, "--json", str(report)]) == 0
    data = json.loads(report.read_text(), parse_constant=lambda c: pytest.fail(f"non-JSON {c}"))
    assert data
    pytest.importorskip("onnx")
    assert main(["export", "--model", str(pol), "--onnx", str(tmp_path / "p.onnx")]) == 0
    assert (tmp_path / "p.onnx").stat().st_size > 1000


def _rezip(src: Path, dst: Path, replace: dict[str, bytes | None]) -> Path:
    """A copy of the archive ``src`` with members replaced (None: dropped)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for name in zin.namelist():
            if name in replace:
                if replace[name] is not None:
                    zout.writestr(name, replace[name])
            else:
                zout.writestr(name, zin.read(name))
        for name, data in replace.items():
            if name not in zin.namelist() and data is not None:
                zout.writestr(name, data)
    return dst


def _data(path: Path) -> dict:
    with zipfile.ZipFile(path) as z:
        return json.loads(z.read("data"))


class _Bomb:
    """Unpickling this would create the file ``marker``."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _bad_archives(path: Path, tmp: Path, marker: Path) -> dict[str, tuple[Path, str]]:
    sac = _data(path)
    sac["policy_class"]["__module__"] = "stable_baselines3.sac.policies"
    wrong_obs = _data(path)
    wrong_obs["observation_space"]["_shape"] = [30]
    bomb = io.BytesIO()
    torch.save({"actor.mu.0.weight": _Bomb(marker)}, bomb)
    deep = io.BytesIO()
    torch.save({f"actor.mu.{i}.{k}": torch.zeros(24, 24) if k == "weight" else torch.zeros(24)
                for i in (0, 2, 4, 6) for k in ("weight", "bias")}, deep)  # fmt: skip
    (tmp / "plain.zip").write_bytes(b"this is not a zip archive")
    return {
        "not a zip": (tmp / "plain.zip", "not a zip archive"),
        "no policy": (_rezip(path, tmp / "np.zip", {"policy.pth": None}), "no 'policy.pth'"),
        "not TD3": (_rezip(path, tmp / "sac.zip", {"data": json.dumps(sac)}), "not a TD3 model"),
        "wrong obs": (
            _rezip(path, tmp / "obs.zip", {"data": json.dumps(wrong_obs)}),
            "observation shape [30]",
        ),
        "pickle bomb": (
            _rezip(path, tmp / "bomb.zip", {"policy.pth": bomb.getvalue()}),
            "not a weights-only torch file",
        ),
        "three hidden": (
            _rezip(path, tmp / "deep.zip", {"policy.pth": deep.getvalue()}),
            "3 hidden layers",
        ),
    }


def test_wrong_archives_get_one_line_and_nothing_runs_or_is_written(sb3_model, tmp_path, capsys):
    _, path = sb3_model
    marker = tmp_path / "pwned"
    out = tmp_path / "p.safetensors"
    for what, (bad, needle) in _bad_archives(path, tmp_path, marker).items():
        with pytest.raises(CheckpointError, match=re.escape(needle)):
            import_sb3_td3(bad, out)
        capsys.readouterr()
        assert main(["import-sb3", str(bad), "--out", str(out)]) == 2, what
        err = capsys.readouterr().err.strip()
        assert err.startswith("twinnav: error: ") and "\n" not in err, what
        assert not out.exists() and not marker.exists(), what
