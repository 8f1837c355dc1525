"""Episode layouts: the vectorised spawn search draws what a one-at-a-time search would."""

from __future__ import annotations

import math

import numpy as np
import pytest

from twinnav.errors import ScenarioError
from twinnav.sim import layout
from twinnav.sim.geometry import clearance
from twinnav.sim.layout import find_spawn, sample_layout
from twinnav.sim.scenario import load_scenario, parse_scenario
from twinnav.sim.shapes import RandomSpec, Scenario


def _reference_spawn(sc: Scenario, obstacles, rng, tries=layout.SPAWN_TRIES):
    """The spawn search drawn and tested one candidate at a time (the specification)."""
    spec = sc.random
    everything = list(obstacles) + list(sc.dynamic)
    m, gm = spec.robot_clearance, spec.goal_clearance
    robot = None
    for _ in range(tries):
        x, y = rng.uniform(m, sc.width - m), rng.uniform(m, sc.height - m)
        if float(clearance(x, y, sc.width, sc.height, everything)) >= m:
            robot = (float(x), float(y), float(rng.uniform(-math.pi, math.pi)))
            break
    if robot is None:
        return None
    for _ in range(tries):
        gx, gy = rng.uniform(gm, sc.width - gm), rng.uniform(gm, sc.height - gm)
        if math.hypot(gx - robot[0], gy - robot[1]) < spec.goal_distance:
            continue
        if float(clearance(gx, gy, sc.width, sc.height, obstacles)) >= gm:
            return robot, (float(gx), float(gy))
    return None


@pytest.mark.parametrize("seed", range(6))
def test_vectorised_spawn_matches_one_at_a_time_draws(seed):
    sc = load_scenario("train")
    obstacles = list(sc.obstacles) + layout.random_obstacles(
        sc, 30, np.random.default_rng(100 + seed)
    )
    rng_a, rng_b = np.random.default_rng(seed), np.random.default_rng(seed)
    got = find_spawn(sc, obstacles, rng_a)
    want = _reference_spawn(sc, obstacles, rng_b)
    assert got is not None and got == want
    # the generator is left where the one-at-a-time search leaves it
    assert rng_a.random() == rng_b.random()


def test_an_impossible_spawn_leaves_the_generator_past_every_try():
    sc = Scenario("t", 20.0, 15.0, (2, 2, 0), (18, 13), random=RandomSpec(0, 1.0, 100.0))
    rng_a, rng_b = np.random.default_rng(3), np.random.default_rng(3)
    assert find_spawn(sc, sc.obstacles, rng_a, tries=100) is None
    assert _reference_spawn(sc, sc.obstacles, rng_b, tries=100) is None
    assert rng_a.random() == rng_b.random()


def test_a_layout_that_cannot_be_placed_is_a_scenario_error():
    sc = load_scenario("train")
    crowded = Scenario(
        sc.name, sc.width, sc.height, sc.robot, sc.goal, sc.obstacles,
        random=RandomSpec(150, 2.0, 3.0), source="crowded.yaml",
    )  # fmt: skip
    with pytest.raises(ScenarioError, match="crowded.yaml: random: no random episode"):
        sample_layout(crowded, np.random.default_rng(0), tries=2)


def _random_doc(obstacles: int, clearance_m: float = 2.0) -> dict:
    return {
        "name": "r", "arena": {"width": 20, "height": 15}, "robot": {"x": 2, "y": 7.5},
        "goal": {"x": 17, "y": 7.5},
        "random": {"obstacles": obstacles, "robot_clearance": clearance_m, "goal_distance": 3},
    }  # fmt: skip


def test_too_many_random_obstacles_for_the_floor_are_refused_by_their_cover():
    with pytest.raises(ScenarioError, match=r"random.obstacles: 300 random obstacles would cover"):
        parse_scenario(_random_doc(300), "f.yaml")


def test_random_obstacles_under_the_cover_bound_that_leave_no_spawn_are_refused():
    # 100 obstacles cover a third of the floor, but leave no 2.9 m-clear start
    with pytest.raises(ScenarioError, match=r"f.yaml: random: no episode with 100 random"):
        parse_scenario(_random_doc(100, 2.9), "f.yaml")
