"""The shipped model through the commands: it loads by default and drives the scene it passes."""

import json

import pytest

from twinnav.cli import main
from twinnav.experiments.pretrained import can_retrain, load_pretrained

pytestmark = pytest.mark.shipped_model


def test_the_default_model_is_the_shipped_one_and_can_retrain(shipped_model):
    pre = load_pretrained()
    assert pre.source == str(shipped_model) and can_retrain(pre)
    assert pre.nav.obs_dim == 24


def test_shipped_policy_passes_test_close_on_the_simulated_robot(shipped_model, tmp_path):
    out = tmp_path / "td3.json"
    argv = ["eval", "--method", "td3", "--reality", "default", "--scenario", "test-close"]
    assert main(argv + ["--episodes", "1", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["model"] == str(shipped_model) and report["episodes"] == 1
    # docs/PERFORMANCE.md (across processes against in-process): seed 0 of test-close succeeds
    (mission,) = report["missions"]
    assert mission["outcome"] == "success" and mission["physical_collisions"] == 0, mission
