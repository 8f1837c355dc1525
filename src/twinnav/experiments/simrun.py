"""``twinnav sim``: run a scenario with a simple policy and draw what happened.

A GIF keeps at most ``MAX_GIF_FRAMES`` frames, taken evenly over the run while it runs, so the
memory it needs does not grow with ``steps``.
"""

from __future__ import annotations

import numpy as np

from twinnav.envs.lidar_nav import LidarNavEnv
from twinnav.outputs import check_output_file
from twinnav.sim.render import save_gif, save_png

MAX_GIF_FRAMES = 300


def run_sim(
    scenario: str,
    steps: int = 300,
    policy: str = "straight",
    seed: int = 0,
    png: str | None = None,
    gif: str | None = None,
) -> str:
    """Run ``steps`` control steps (resetting after each episode); return a summary line."""
    check_output_file(png, "--png")
    check_output_file(gif, "--gif")
    env = LidarNavEnv(scenario, render_mode="rgb_array")
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    straight = env.config.twist_to_action(0.5, 0.0)
    frames = []
    outcomes = {"goal": 0, "collision": 0, "timeout": 0}
    episode_steps = 0
    min_clearance = info["clearance"]
    last = None
    stride = max(1, steps // MAX_GIF_FRAMES)
    for step in range(steps):
        action = rng.uniform(-1, 1, 2).astype(np.float32) if policy == "random" else straight
        obs, reward, terminated, truncated, info = env.step(action)
        episode_steps += 1
        min_clearance = min(min_clearance, info["clearance"])
        if gif and step % stride == 0 and len(frames) < MAX_GIF_FRAMES:
            frames.append(env.render())
        if terminated or truncated:
            key = (
                "goal" if info["goal_reached"] else "collision" if info["collision"] else "timeout"
            )
            outcomes[key] += 1
            last = env.render()
            obs, info = env.reset()
            episode_steps = 0
    if png:
        save_png(last if last is not None else env.render(), png)
    if gif and frames:
        save_gif(frames, gif)
    written = ", ".join(p for p in (png, gif) if p)
    return (
        f"{env.scenario.name}: {steps} steps, policy {policy}, episodes ended: "
        f"{outcomes['goal']} goal, {outcomes['collision']} collision, {outcomes['timeout']} "
        f"timeout; min clearance {min_clearance:.2f} m" + (f"; wrote {written}" if written else "")
    )
