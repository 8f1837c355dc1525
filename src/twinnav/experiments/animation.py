"""The animation of a mission: the physical world and the twin side by side, as GIF or MP4.

Left, where the robot can tell its truth (a simulated physical robot): the true world, the true
pose and the raw scan from the true pose at the scan's stamp. Right: the twin's mirrored
obstacles, the virtual robot at the odometry pose, the same scan from the odometry pose at its
stamp (a scan arrives a latency after it was taken: drawn from the present pose, its rays would
cross the walls), the trail and the safety check's look-ahead. A real robot has no truth: then
only the twin is drawn. Frames are kept as palette images (one byte a pixel) and thinned evenly
to at most ``MAX_FRAMES`` while the mission runs, so memory does not grow with its length.
"""

from __future__ import annotations

import math
import sys
import textwrap

import numpy as np
from PIL import Image

from twinnav.sim.render import (
    Frame,
    PoseHistory,
    draw_pair,
    drawing_palette,
    save_gif,
    save_mp4,
)
from twinnav.sim.render import draw as draw_frame
from twinnav.sim.scenario import Scenario
from twinnav.twin.modes import Mode

MODE_COLOURS = {
    Mode.AUTONOMOUS: (30, 110, 40),
    Mode.WAITING: (40, 100, 180),
    Mode.HALTED: (200, 40, 30),
    Mode.RETRAINING: (200, 120, 0),
    Mode.HUMAN: (120, 40, 180),
    Mode.DONE: (20, 20, 20),
}
LOOKAHEAD = (250, 140, 0)
SCALE = 24.0  # [px/m] per panel: a 20 m arena is about 1000 px wide as a pair
MAX_FRAMES = 300
MAX_GIF_FRAMES = 100  # a GIF plays at 5 frames a second at most, faster than the mission if long
RAY_STEP = 6  # every 6th beam drawn as a ray, every return as a dot: smaller files
FPS = 10.0  # control cycles per second of the mission


class MissionAnimation:
    """Feed :meth:`on_cycle` every control cycle; :meth:`close` writes ``gif`` and/or ``mp4``."""

    def __init__(self, scenario: Scenario, gif: str | None = None, mp4: str | None = None,
                 every: int = 1, say=None) -> None:  # fmt: skip
        self.sc = scenario
        self.gif, self.mp4 = gif, mp4
        self.every = max(1, int(every))
        self.say = say or (lambda msg: print(msg, file=sys.stderr))
        self.frames: list[Image.Image] = []
        self.stride = 1  # cycles between kept frames, doubled when the list is full
        self.trail: list[tuple[float, float]] = []
        self.odom_poses = PoseHistory()
        self.true_poses = PoseHistory()
        self.n = 0
        self._kept = 0
        self._retrainings = 0
        self._palette: Image.Image | None = None

    @property
    def active(self) -> bool:
        return bool(self.gif or self.mp4)

    def on_cycle(self, rt, verdict) -> None:
        odom = rt.last_odom
        if not self.active or odom is None:
            return
        self.n += 1
        self.odom_poses.add(odom.stamp, (odom.x, odom.y, odom.yaw))
        truth = getattr(rt.robot, "truth", None)
        if truth is not None:
            self.true_poses.add(rt.robot.now(), truth()["pose"])
        if len(rt.retrainings) > self._retrainings:
            self._retrainings = len(rt.retrainings)
            r = rt.retrainings[-1]
            text = (
                f"retrained ({r['reason']}): {r['episodes']} episodes, {r['seconds']:.0f} s, "
                + (f"{r['human_steps']} human steps" if r["human_steps"] else "no human step")
            )
            image = self._image(rt, verdict, text, Mode.RETRAINING)
            self.frames.extend([image] * max(1, 15 // self.stride))  # ~1.5 s of the animation
        if self.n % self.every:
            return
        self.trail.append((odom.x, odom.y))
        self._kept += 1
        if self._kept % self.stride:
            return
        mode = rt.modes.mode
        text = str(rt.modes.reason)
        self.frames.append(self._image(rt, verdict, text, mode))
        if len(self.frames) >= 2 * MAX_FRAMES:
            self.frames = self.frames[::2]
            self.stride *= 2

    def _image(self, rt, verdict, text, mode) -> Image.Image:
        rgb = self.picture(rt, verdict, text, mode)
        img = Image.fromarray(rgb)
        if self._palette is None:
            self._palette = drawing_palette([*MODE_COLOURS.values(), LOOKAHEAD])
        return img.quantize(palette=self._palette, dither=Image.Dither.NONE)

    def picture(self, rt, verdict, text: str, mode) -> np.ndarray:
        """The RGB picture of the runtime now: physical | twin, or the twin alone; ``text``
        (why the mode is what it is) goes under the twin's caption."""
        odom, scan = rt.last_odom, rt.last_scan
        sc = self.sc
        angles = scan.angles if scan is not None else None
        ranges = scan.ranges if scan is not None else None
        stamp = scan.stamp if scan is not None else None
        odom_pose = (odom.x, odom.y, odom.yaw)
        if rt.settings.method == "td3":
            static, boxes, moving = [], [], []
        else:
            static, boxes, moving = rt.twin.obstacles()
        paths = [(verdict.path, LOOKAHEAD)] if verdict is not None and verdict.path else []
        colour = MODE_COLOURS.get(mode, (0, 0, 0))
        twin = Frame(
            sc.width, sc.height, static, boxes, moving, odom_pose, sc.goal, angles, ranges,
            list(self.trail), paths, caption=f"TWIN  {mode}   t = {rt.clock:.1f} s",
            caption_color=colour,
            labels=[*textwrap.wrap(text, 64), f"method {rt.settings.method}, virtual robot at the "
                    "odometry pose" + (", localised" if rt.localizer is not None else "")],
            scan_pose=self.odom_poses.at(stamp) if stamp is not None else None,
            ray_step=RAY_STEP,
        )  # fmt: skip
        world = _true_world(rt.robot)
        if world is None:
            return draw_frame(twin, SCALE)
        t_static, t_boxes, t_moving = world
        true_pose = rt.robot.truth()["pose"]
        physical = Frame(
            sc.width, sc.height, t_static, t_boxes, t_moving, true_pose, sc.goal, angles,
            ranges, caption="PHYSICAL world (ground truth)", labels=["the robot's true pose"],
            scan_pose=self.true_poses.at(stamp) if stamp is not None else None,
            ray_step=RAY_STEP,
        )  # fmt: skip
        return draw_pair(physical, twin, SCALE)

    def close(self) -> None:
        """Write the files asked for (GIF at the kept frames' rate; MP4 needs the video extra)."""
        if not self.frames:
            return
        fps = FPS / (self.every * self.stride)
        if self.gif:
            step = max(math.ceil(fps / 5.0), math.ceil(len(self.frames) / MAX_GIF_FRAMES))
            save_gif(self.frames[::step], self.gif, fps=min(5.0, fps))
        if self.mp4:
            rgb = [np.asarray(f.convert("RGB")) for f in self.frames]
            if not save_mp4(rgb, self.mp4, fps=fps):
                self.say(f"--mp4 {self.mp4}: skipped, needs the video extra "
                         "(pip install 'twinnav[video]')")  # fmt: skip


def _true_world(robot):
    """The true world's (static, boxes, moving) of a simulated physical robot, else None."""
    core = getattr(robot, "true_world", None)
    world = getattr(core, "world", None)
    if world is None or not hasattr(robot, "truth"):
        return None
    return world.obstacles(0)
