"""planning.plan_on_grid on an exact clearance grid finds the scripted operator's paths
(human/planner.py), so the operator can later plan with it on the twin's remembered map."""

import math

import pytest

from twinnav.human.planner import clearance_grid, plan_path
from twinnav.planning import GridSpec
from twinnav.planning.astar import plan_on_grid
from twinnav.sim.scenario import load_scenario


@pytest.mark.parametrize("name", ["test-u-trap", "test-gap", "test-slalom", "test-close"])
def test_the_same_path_as_the_operators_planner(name):
    sc = load_scenario(name)
    spec = GridSpec(sc.width, sc.height, 0.1)
    clear = clearance_grid(sc.width, sc.height, sc.obstacles, 0.1)
    need = 0.8 + 0.5 * math.sqrt(2.0) * 0.1
    for start in (sc.robot[:2], (sc.robot[0] + 0.3, sc.robot[1] + 0.2)):
        ours = plan_on_grid(clear, spec, start, sc.goal, need)
        assert ours is not None and len(ours) > 2
        assert ours == plan_path(sc.width, sc.height, sc.obstacles, start, sc.goal)
