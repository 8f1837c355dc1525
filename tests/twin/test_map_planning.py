"""The remembered map and the global planner together: a point robot that only ever drives
straight at the planner's subgoal, seeing the world through exact synthetic scans, gets out of
the suite's dead ends (the loop the twin will run, without the policy)."""

import math

import numpy as np
import pytest
from twinnav_tests_twin_synth import cast, uniform_angles

from twinnav.planning import GlobalPlanner
from twinnav.sim.geometry import clearance
from twinnav.sim.scenario import Circle
from twinnav.sim.suite import suite_world
from twinnav.twin.occupancy import OccupancyMap

STEP = 0.25  # [m] per cycle: a fast robot, to keep the test short


def drive(sc, cycles=400):
    omap = OccupancyMap(sc.width, sc.height)
    planner = GlobalPlanner(omap.spec)
    angles = uniform_angles(360)
    x, y, yaw = sc.robot
    closest, replans = math.inf, []
    circles = [o for o in sc.obstacles if isinstance(o, Circle)]
    boxes = [o for o in sc.obstacles if not isinstance(o, Circle)]
    for k in range(cycles):
        r = cast((x, y, yaw), angles, circles, boxes, (sc.width, sc.height))
        r = np.where(r > 10.0, np.inf, r)
        if omap.update((x, y, yaw), angles, r, 10.0):
            planner.set_map(omap.occupied())
        step = planner.step((x, y), sc.goal, now=0.1 * k)
        if step.replanned:
            replans.append(step.replanned)
        if math.dist((x, y), sc.goal) < 0.5:
            return True, closest, replans
        assert step.subgoal is not None, f"{sc.name}: no path at cycle {k}"
        dx, dy = step.subgoal[0] - x, step.subgoal[1] - y
        d = math.hypot(dx, dy)
        yaw = math.atan2(dy, dx)
        x, y = x + dx * min(1.0, STEP / d), y + dy * min(1.0, STEP / d)
        closest = min(closest, float(clearance(x, y, sc.width, sc.height, sc.obstacles)))
    return False, closest, replans


@pytest.mark.parametrize(
    "family,index",
    [
        ("u-trap", 1),
        ("cul-de-sac", 0),
        ("cul-de-sac", 1),
        ("long-wall", 0),
        ("facing-wall", 0),
        ("room-exit", 2),
    ],
)
def test_a_subgoal_follower_gets_out_of_dead_ends_without_touching_anything(family, index):
    sc = suite_world(family, index, seed=0)
    reached, closest, replans = drive(sc)
    assert reached, f"{sc.name}: not reached; replans {replans}"
    assert closest >= 0.7, f"{sc.name}: came {closest:.2f} m close"
    assert replans[0] == "new"
