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


# -- pictures fit for a paper (#19) ----------------------------------------------------------

import os  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PIL import Image  # noqa: E402

from twinnav.sim.render import (  # noqa: E402
    GOAL,
    GREEN,
    METHOD_COLOURS,
    RED,
    PoseHistory,
    draw_pair,
    nice_length,
    save_gif,
    save_mp4,
    save_png,
    wall_distances,
)

SCALE, MARGIN = 30, 10


def _far_scan(n=72, r=30.0):
    return np.linspace(-np.pi, np.pi, n, endpoint=False), np.full(n, r)


def _margin_pixels(img):
    """The white margin around the arena (a ray drawn past a wall would colour it)."""
    m = MARGIN - 3  # clear of the wall's own anti-aliased edge
    return np.concatenate([img[:m].reshape(-1, 3), img[-m:].reshape(-1, 3),
                           img[:, :m].reshape(-1, 3), img[:, -m:].reshape(-1, 3)])  # fmt: skip


def test_rays_stop_at_the_arena_walls():
    a, r = _far_scan()  # every return 30 m away: past every wall of a 20 x 15 m arena
    img = draw(Frame(20.0, 15.0, pose=(3, 4, 0.3), scan_angles=a, scan_ranges=r), SCALE, MARGIN)
    assert (_margin_pixels(img) == 255).all()
    assert np.allclose(wall_distances(3, 4, np.array([0.0, np.pi / 2]), 20, 15), [17, 11])


def test_a_scan_is_drawn_from_the_pose_it_was_taken_at():
    # a 2 m return straight ahead, taken at (5, 7.5); the robot has since moved to (10, 7.5)
    a, r = np.array([0.0]), np.array([2.0])
    img = draw(Frame(20.0, 15.0, pose=(10, 7.5, 0), scan_angles=a, scan_ranges=r,
                     scan_pose=(5, 7.5, 0), draw_robot=False), SCALE, MARGIN)  # fmt: skip
    row = img[int(MARGIN + 7.5 * SCALE)]
    blue = np.flatnonzero((row[:, 2].astype(int) - row[:, 0]) > 40)  # the ray's pixels
    assert blue.min() >= MARGIN + 5 * SCALE - 2 and blue.max() <= MARGIN + 7 * SCALE + 2


def test_edges_are_anti_aliased_and_the_caption_is_legible():
    f = Frame(20.0, 15.0, circles=[Circle(10, 7.5, 2.0)], caption="Caption", draw_robot=False)
    smooth, hard = draw(f, SCALE, MARGIN), draw(f, SCALE, MARGIN, supersample=1)
    colours = lambda img: len(np.unique(img.reshape(-1, 3), axis=0))  # noqa: E731
    assert colours(smooth) > colours(hard) + 10  # blended edge pixels
    band = smooth[: int(0.8 * SCALE)]
    ink = np.flatnonzero((band < 128).all(axis=2).any(axis=1))
    assert ink.size and ink.max() - ink.min() >= 12  # letters at least 12 px tall


def test_a_scale_bar_of_round_metres_is_drawn():
    assert [nice_length(x) for x in (4.0, 3.0, 1.2, 0.05, 13.0)] == [2, 2, 1, 0.1, 10]
    img = draw(Frame(20.0, 15.0, draw_robot=False), SCALE, MARGIN)
    y = int(round(MARGIN + (15.0 - 0.45) * SCALE))
    inside = img[y - 1 : y + 2, MARGIN + 5 : MARGIN + 10 * SCALE]  # clear of the walls
    dark = np.flatnonzero((inside < 80).all(axis=2).any(axis=0))
    length_px = dark.max() - dark.min()
    assert abs(length_px - 2 * SCALE) <= 3  # a fifth of 20 m, rounded down to 2 m


def _distance(a, b):
    return float(np.linalg.norm(np.subtract(a, b, dtype=float)))


def test_method_colours_never_collide_with_the_obstacle_and_goal_colours():
    reserved = (RED, GREEN, GOAL)
    for col in METHOD_COLOURS.values():
        assert min(_distance(col, r) for r in reserved) > 120
    cols = list(METHOD_COLOURS.values())
    assert min(_distance(a, b) for i, a in enumerate(cols) for b in cols[i + 1 :]) > 80


def test_failures_are_marked_where_the_trajectory_ends():
    marked = Frame(
        20.0,
        15.0,
        extra_paths=[([(2, 2), (8, 8)], METHOD_COLOURS["td3"])],
        markers=[((8, 8), "collision", METHOD_COLOURS["td3"])],
        draw_robot=False,
    )
    plain = Frame(20.0, 15.0, extra_paths=marked.extra_paths, draw_robot=False)
    a, b = draw(marked, SCALE, MARGIN), draw(plain, SCALE, MARGIN)
    cx, cy = int(MARGIN + 8.3 * SCALE), int(MARGIN + (15 - 8.3) * SCALE)  # on the cross's arm
    assert (a[cy - 3 : cy + 4, cx - 3 : cx + 4] != b[cy - 3 : cy + 4, cx - 3 : cx + 4]).any()


def test_two_frames_side_by_side():
    f = Frame(20.0, 15.0)
    one, two = draw(f, SCALE, MARGIN), draw_pair(f, f, SCALE)
    assert two.shape[0] == one.shape[0] and two.shape[1] > 2 * one.shape[1]


@pytest.mark.parametrize("mask", [0o022, 0o002, 0o077])
def test_written_pictures_honour_the_umask(tmp_path, mask):
    old = os.umask(mask)
    try:
        save_png(np.zeros((4, 4, 3), np.uint8), tmp_path / "a.png")
    finally:
        os.umask(old)
    assert (tmp_path / "a.png").stat().st_mode & 0o777 == 0o666 & ~mask


def test_a_gif_shares_one_palette_and_keeps_the_colours(tmp_path):
    frames = [draw(Frame(20.0, 15.0, circles=[Circle(5 + k, 5, 1)], pose=(2, 2, 0)), 10, 5)
              for k in range(4)]  # fmt: skip
    save_gif(frames, tmp_path / "a.gif", fps=5)
    img = Image.open(tmp_path / "a.gif")
    assert img.n_frames == 4 and img.info["duration"] == 200
    img.seek(2)
    rgb = np.asarray(img.convert("RGB")).astype(int)
    assert np.abs(rgb - frames[2]).mean() < 3  # a close palette, no dithering noise


def test_mp4_with_the_video_extra_or_a_plain_false_without(tmp_path):
    frames = [draw(Frame(20.0, 15.0, pose=(2 + k, 2, 0)), 10, 5) for k in range(6)]
    ok = save_mp4(frames, tmp_path / "a.mp4", fps=5)
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        assert ok is False and not (tmp_path / "a.mp4").exists()
        return
    data = (tmp_path / "a.mp4").read_bytes()
    assert ok and data[4:8] == b"ftyp" and len(data) > 1000
    assert [p.name for p in tmp_path.iterdir()] == ["a.mp4"]  # no encoder leftovers


def test_pose_history_gives_the_pose_nearest_a_stamp():
    h = PoseHistory(keep=3)
    for t in range(5):
        h.add(0.1 * t, (t, 0, 0))
    assert h.at(0.31) == (3.0, 0.0, 0.0) and h.at(0.0) == (2.0, 0.0, 0.0)  # only 3 kept
    assert PoseHistory().at(1.0) is None
