"""The public suite: seeded, valid, solvable worlds of every family, none a training episode."""

import math

import numpy as np
import pytest

from twinnav.errors import UserError
from twinnav.sim.geometry import clearance
from twinnav.sim.scenario import builtin_names
from twinnav.sim.suite import (
    GOAL_CLEARANCE,
    START_CLEARANCE,
    WALKER_GAP,
    family_names,
    plan_static,
    suite_world,
    suite_worlds,
)
from twinnav.sim.worlds import load_scenario

FAMILIES = family_names()


@pytest.fixture(scope="module")
def worlds():
    return {seed: suite_worlds("all", 3, seed) for seed in (0, 1)}


def test_the_families_the_issue_asks_for_are_there():
    for name in ("u-trap", "cul-de-sac", "long-wall", "doorway", "corridor", "dense", "facing-wall",
                 "room-exit", "crossing", "head-on"):  # fmt: skip
        assert name in FAMILIES


def test_worlds_are_deterministic_per_seed_and_independent_of_the_count(worlds):
    again = suite_worlds("all", 3, 0)
    assert again == worlds[0]
    assert worlds[0] != worlds[1]
    assert suite_worlds("doorway", 5, 0)[2] == suite_world("doorway", 2, 0)
    assert len({w.name for w in worlds[0]}) == len(worlds[0]) == 3 * len(FAMILIES)


def test_every_world_is_valid_and_has_a_path(worlds):
    for sc in worlds[0] + worlds[1]:
        x, y, _ = sc.robot
        assert float(clearance(x, y, sc.width, sc.height, sc.obstacles)) >= START_CLEARANCE
        gx, gy = sc.goal
        assert float(clearance(gx, gy, sc.width, sc.height, sc.obstacles)) >= GOAL_CLEARANCE
        assert all(math.dist((m.x, m.y), (x, y)) >= WALKER_GAP for m in sc.dynamic)
        path = plan_static(sc.width, sc.height, sc.obstacles, (x, y), sc.goal)
        assert path is not None, sc.name
        pts = np.vstack([np.linspace(a, b, 40) for a, b in zip(path[:-1], path[1:], strict=True)])
        assert (
            clearance(pts[:, 0], pts[:, 1], sc.width, sc.height, sc.obstacles).min() >= 0.8 - 1e-6
        )
        assert sc.random is None and sc.max_steps >= 500


def test_the_traps_stand_in_the_straight_way(worlds):
    for sc in worlds[0] + worlds[1]:
        family = sc.name.split("-", 1)[1].rsplit("-", 2)[0]
        if family not in ("u-trap", "cul-de-sac", "long-wall", "facing-wall", "room-exit"):
            continue
        t = np.linspace(0.0, 1.0, 400)
        x = sc.robot[0] + t * (sc.goal[0] - sc.robot[0])
        y = sc.robot[1] + t * (sc.goal[1] - sc.robot[1])
        assert clearance(x, y, sc.width, sc.height, sc.obstacles).min() < 0.7, sc.name
    walkers = [sc for sc in worlds[0] if "crossing" in sc.name or "head-on" in sc.name]
    assert walkers and all(sc.dynamic for sc in walkers)


def test_no_world_is_the_training_arena_or_a_built_in_scene(worlds):
    builtins = [load_scenario(n) for n in builtin_names()]
    for sc in worlds[0]:
        for b in builtins:
            assert (sc.width, sc.height, sc.obstacles) != (b.width, b.height, b.obstacles)
        assert (sc.width, sc.height) != (20.0, 15.0)


def test_a_suite_world_loads_by_the_name_its_report_gives_it(tmp_path, monkeypatch):
    sc = load_scenario("suite-cul-de-sac-3-000")
    want = suite_world("cul-de-sac", 0, 3)
    assert sc.name == want.name == "suite-cul-de-sac-3-000"
    assert (sc.robot, sc.goal, sc.obstacles) == (want.robot, want.goal, want.obstacles)
    assert load_scenario("suite-head-on-1-7").dynamic == suite_world("head-on", 7, 1).dynamic
    with pytest.raises(UserError, match="unknown suite family 'maze'"):
        load_scenario("suite-maze-0-001")
    # a file of that name is the file
    monkeypatch.chdir(tmp_path)
    (tmp_path / "suite-dense-0-001").write_text(
        "name: mine\narena: {width: 10, height: 10}\nrobot: {x: 2, y: 2, yaw: 0}\n"
        "goal: {x: 8, y: 8}\n"
    )
    assert load_scenario("suite-dense-0-001").name == "mine"


def test_bad_requests_are_one_clear_error():
    with pytest.raises(UserError, match="unknown suite 'maze'"):
        suite_worlds("maze", 3)
    with pytest.raises(UserError, match="at least 1"):
        suite_worlds("dense", 0)
