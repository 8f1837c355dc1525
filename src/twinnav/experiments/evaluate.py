"""Evaluation of a policy in simulation: success, collision and timeout rates, travel time.

The rollout itself lives in :mod:`twinnav.envs.rollout` (below the agent layer, which also uses
it); this module keeps the experiments' names for it.
"""

from __future__ import annotations

from twinnav.envs.rollout import EpisodeResult, Policy, run_episodes, summarize

__all__ = ["EpisodeResult", "Policy", "run_episodes", "summarize"]
