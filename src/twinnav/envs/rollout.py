"""Policy rollouts on batched worlds: run a policy's episodes, and summarise their outcomes.

All episodes of all scenarios run as one batch of worlds (one compiled step for all of them).
An episode's travel time is its steps times the control period, counted over successful
episodes only (a collision or a time-out has no arrival time). Used by training's periodic
evaluation (agent layer) and by the evaluation command (experiments layer).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from twinnav.envs.config import NavConfig
from twinnav.envs.core import NavCore
from twinnav.sim.layout import sample_layout
from twinnav.sim.scenario import Scenario
from twinnav.sim.worlds import load_scenario

Policy = Callable[[np.ndarray], np.ndarray]  # obs (N, 24) -> actions (N, 2) in [-1, 1]


@dataclass
class EpisodeResult:
    scenario: str
    seed: int
    outcome: str  # "success" | "collision" | "timeout"
    steps: int
    travel_time_s: float
    trajectory: np.ndarray | None = None  # (T, 3) poses, when recorded


def run_episodes(
    policy: Policy,
    scenarios: Sequence[str | Scenario],
    episodes: int,
    seed: int = 0,
    config: NavConfig | None = None,
    record: bool = False,
) -> list[EpisodeResult]:
    """Run ``episodes`` episodes of every scenario at once; episode k of a scenario uses seed+k."""
    cfg = config or NavConfig()
    scs = [s if isinstance(s, Scenario) else load_scenario(s) for s in scenarios]
    worlds = [(sc, seed + k) for sc in scs for k in range(episodes)]
    n = len(worlds)
    core = NavCore([w[0] for w in worlds], n, cfg)
    for i, (sc, s) in enumerate(worlds):
        rng = np.random.default_rng(s)
        core.layout_rngs[i] = rng
        core.reset(i, sample_layout(sc, rng))
    active = np.ones(n, bool)
    outcome = np.array(["timeout"] * n, dtype=object)
    steps = np.zeros(n, np.int64)
    trails = [[core.poses[i].copy()] for i in range(n)] if record else None
    stand = np.tile(core.stand_still, (n, 1))
    while active.any():
        actions = np.asarray(policy(core.obs), dtype=np.float64).reshape(n, 2)
        actions = np.where(active[:, None], actions, stand)
        _, _, term, trunc, collided, reached = core.step(actions)
        for i in np.flatnonzero(active):
            steps[i] += 1
            if record:
                trails[i].append(core.poses[i].copy())
        outcome[active & reached] = "success"
        outcome[active & collided] = "collision"
        active &= ~(term | trunc)
    return [
        EpisodeResult(
            sc.name,
            s,
            str(outcome[i]),
            int(steps[i]),
            float(steps[i] * cfg.dt) if outcome[i] == "success" else float("nan"),
            np.array(trails[i]) if record else None,
        )
        for i, (sc, s) in enumerate(worlds)
    ]


def summarize(results: Sequence[EpisodeResult]) -> dict:
    """Rates and mean travel time, overall and per scenario (JSON-ready)."""

    def block(rs):
        n = len(rs)
        times = [r.travel_time_s for r in rs if r.outcome == "success"]
        return {
            "episodes": n,
            "success_rate": sum(r.outcome == "success" for r in rs) / n if n else 0.0,
            "collision_rate": sum(r.outcome == "collision" for r in rs) / n if n else 0.0,
            "timeout_rate": sum(r.outcome == "timeout" for r in rs) / n if n else 0.0,
            "mean_travel_time_s": float(np.mean(times)) if times else None,
        }

    out = block(results)
    names = list(dict.fromkeys(r.scenario for r in results))
    out["per_scenario"] = {nm: block([r for r in results if r.scenario == nm]) for nm in names}
    return out


__all__ = ["EpisodeResult", "Policy", "run_episodes", "summarize"]
