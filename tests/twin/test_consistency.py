"""Mirrored obstacles that the present scan sees through are phantoms."""

from __future__ import annotations

import importlib.util
import sys
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from twinnav.twin.consistency import contradicted
from twinnav.twin.perception import Perception
from twinnav.twin.tracking import Tracker


def _load_synth():
    name = "twinnav_tests_twin_synth"
    if name not in sys.modules:
        spec = importlib.util.spec_from_file_location(name, Path(__file__).with_name("synth.py"))
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        spec.loader.exec_module(module)
    return sys.modules[name]


synth = _load_synth()
POSE = (2.0, 5.0, 0.0)


def box(x, y, length, width, yaw=0.0):
    return SimpleNamespace(kind="box", x=x, y=y, length=length, width=width, yaw=yaw,
                           radius=0.5 * np.hypot(length, width))  # fmt: skip


def circle(x, y, r):
    return SimpleNamespace(kind="circle", x=x, y=y, radius=r, length=2 * r, width=2 * r, yaw=0.0)


def test_a_phantom_in_seen_free_space_is_contradicted_and_real_ones_are_not():
    real = synth.Box(6.0, 5.0, 0.4, 2.0, 0.0)
    scan, _ = synth.make_scan(POSE, [], [real], sigma=0.02, dropout=0.05)
    tracks = [
        box(6.0, 5.0, 0.4, 2.0),  # what is there
        box(4.0, 7.5, 3.0, 2.0),  # a large box where the lidar sees the far wall
        circle(3.5, 3.5, 0.8),  # a circle in free space
        circle(7.5, 5.0, 0.3),  # behind the real box: no beam measured free space through it
        circle(6.3, 5.0, 0.5),  # a little too big and partly inside the real box: within tolerance
    ]
    assert contradicted(tracks, scan, POSE) == [False, True, True, False, False]


def test_the_robot_inside_a_phantom_sees_through_it():
    scan, _ = synth.make_scan(POSE, [], [])
    assert contradicted([circle(2.2, 5.0, 0.6), box(2.0, 5.5, 2.0, 2.0)], scan, POSE) == [
        True,
        True,
    ]


def test_tracks_from_perception_of_a_real_scene_are_kept():
    circles = [synth.Circle(5.0, 3.0, 0.4), synth.Circle(7.0, 6.5, 0.3)]
    boxes = [synth.Box(5.5, 7.5, 1.2, 0.6, 0.4)]
    perception, tracker = Perception(10.0, 10.0), Tracker()
    rng = np.random.default_rng(0)
    for k in range(10):
        scan, odom = synth.make_scan(POSE, circles, boxes, sigma=0.02, dropout=0.02, rng=rng,
                                     stamp=0.1 * k)  # fmt: skip
        tracks = tracker.update(perception.detect(scan, odom), scan.stamp)
    confirmed = [t for t in tracks if t.confirmed]
    assert len(confirmed) == 3 and not any(contradicted(confirmed, scan, POSE))
