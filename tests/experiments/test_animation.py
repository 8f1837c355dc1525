"""The mission animation: physical world beside the twin, rays inside the arena, small files."""

import numpy as np
from PIL import Image

from twinnav.envs.config import NavConfig
from twinnav.experiments.animation import MAX_GIF_FRAMES, SCALE
from twinnav.experiments.figures import trajectory_frame
from twinnav.experiments.recording import MissionRecorder
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.scenario import load_scenario
from twinnav.twin.runtime import TwinRuntime, TwinSettings


class Turning:
    """Drives and turns (1 rad/s): a scan arriving a latency late is off by the most."""

    def __init__(self, nav: NavConfig):
        self.action = nav.twist_to_action(0.4, 1.0)

    def act(self, obs, noise_sigma: float = 0.0, rng=None):
        return np.broadcast_to(self.action, np.asarray(obs).shape[:-1] + (2,)).copy()


def test_a_mission_gif_shows_both_worlds_with_rays_inside_the_walls(tmp_path):
    nav = NavConfig()
    sc = load_scenario("test-static")
    robot = SimulatedRobot(sc, "default", seed=0, config=nav)  # scans arrive 0.03 s late
    gif = tmp_path / "m.gif"
    rec = MissionRecorder(sc, gif=str(gif))
    rt = TwinRuntime(robot, sc.width, sc.height, sc.goal, Turning(nav),
                     TwinSettings(method="td3", max_steps=30), nav=nav,
                     on_cycle=rec.on_cycle, say=None)  # fmt: skip
    rt.run()
    rec.close()
    img = Image.open(gif)
    assert 5 <= img.n_frames <= MAX_GIF_FRAMES
    panel = int(round(sc.width * SCALE)) + 20
    assert img.size[0] > 2 * panel  # the physical world and the twin
    for k in range(img.n_frames):
        img.seek(k)
        rgb = np.asarray(img.convert("RGB"))
        arena_bottom = rgb.shape[0] - 10 + 3
        below = rgb[arena_bottom:].astype(int)
        # no ray (light blue) drawn through the bottom wall: the margin stays near-white
        assert (below.min(axis=2) > 240).all() and (np.ptp(below, axis=2) < 8).all(), k


def test_trajectory_figures_mark_each_failure_in_the_method_colour():
    missions = [
        {"scenario": "test-close", "method": m, "seed": 0, "outcome": o,
         "trajectory": [(2.5, 7.5, 0.0), (6.0, 7.0 + k, 0.0)]}
        for k, (m, o) in enumerate([("td3", "collision"), ("td3dt", "timeout"),
                                    ("hitl", "success")])
    ]  # fmt: skip
    f = trajectory_frame("test-close", missions, ("td3", "td3dt", "hitl"), {"hitl": "Proposed"})
    assert [kind for _, kind, _ in f.markers] == ["collision", "timeout"]
    assert len(f.extra_paths) == 3 and "failures" in f.caption
    assert [t for t, _ in f.legend] == ["td3", "td3dt", "Proposed"]
