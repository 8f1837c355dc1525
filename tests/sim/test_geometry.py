import math

import numpy as np
import pytest

from twinnav.sim.geometry import clearance, surface_distance, surface_distances
from twinnav.sim.scenario import Box, Circle


def test_surface_distance_of_circles_and_turned_boxes():
    assert surface_distance(Circle(3.0, 4.0, 1.0), 0.0, 0.0) == pytest.approx(4.0)
    assert surface_distance(Circle(0.0, 0.0, 1.0), 0.5, 0.0) == pytest.approx(-0.5)  # inside
    box = Box(0.0, 0.0, 4.0, 2.0, math.pi / 2)  # turned: 2 m along world x, 4 m along world y
    assert surface_distance(box, 3.0, 0.0) == pytest.approx(2.0)
    assert surface_distance(box, 0.0, 3.0) == pytest.approx(1.0)
    assert surface_distance(box, 4.0, 5.0) == pytest.approx(math.hypot(3.0, 3.0))
    assert surface_distance(box, 0.5, 0.0) == pytest.approx(-0.5)  # 0.5 m from its long side


def test_the_vectorised_distance_equals_the_scalar_one_everywhere():
    rng = np.random.default_rng(3)
    obstacles = [
        Circle(1.0, 2.0, 0.7),
        Box(-1.0, 0.5, 2.5, 0.8, 0.6),
        Box(2.0, -1.0, 1.0, 1.0, -2.0),
    ]
    xs, ys = rng.uniform(-4, 4, 500), rng.uniform(-4, 4, 500)
    for ob in obstacles:
        vec = surface_distances(ob, xs, ys)
        ref = [surface_distance(ob, x, y) for x, y in zip(xs, ys, strict=True)]
        np.testing.assert_allclose(vec, ref, atol=1e-12)


def test_clearance_takes_the_nearest_wall_or_obstacle():
    d = clearance(np.array([1.0, 5.0]), np.array([4.0, 4.0]), 10.0, 8.0, [Circle(5.0, 5.0, 0.5)])
    np.testing.assert_allclose(d, [1.0, 0.5])
    assert float(clearance(-1.0, 4.0, 10.0, 8.0)) == pytest.approx(-1.0)  # outside the arena
