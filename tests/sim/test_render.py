"""Pictures: a large world is drawn smaller, never as an image too big to hold."""

from __future__ import annotations

from twinnav.sim.render import MAX_IMAGE_SIDE, Frame, draw
from twinnav.sim.shapes import Circle


def test_a_small_world_keeps_thirty_pixels_per_metre():
    img = draw(Frame(20.0, 15.0, circles=[Circle(5, 5, 0.5)], pose=(2, 2, 0)), margin=10)
    assert img.shape == (15 * 30 + 20, 20 * 30 + 20, 3)


def test_a_kilometre_world_is_scaled_down_to_the_image_bound():
    img = draw(Frame(1000.0, 400.0, pose=(500, 200, 0), goal=(900, 300), caption="big"))
    assert max(img.shape[:2]) <= MAX_IMAGE_SIDE
    # drawn at the bound, not shrunk further than needed
    assert img.shape[1] >= MAX_IMAGE_SIDE - 40
