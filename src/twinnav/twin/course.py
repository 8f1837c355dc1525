"""Retraining that changes course when validation shows no progress (within one budget).

The deterministic validation rollout from the halt says how close to the goal the policy gets.
:class:`Course` keeps the closest it has come; when ``stall_updates`` gradient updates pass
without a validation getting ``progress_m`` closer, it moves to the next stage of what is tried:

0. as configured: episodes from the halt (and, once a human drove, from states along their way);
1. a wider exploration noise (``wide_noise``): the usual noise keeps finding the same way;
2. a curriculum from easier starts: a ``curriculum_share`` of the agent's episodes start from
   states along the best validation rollout so far (where the policy already goes, nearer the
   goal) and from states the twin found the policy could take over from while a human drove.
   Validation still starts at the halt, so the policy has to connect them back to it.

Stages are counted in updates, never in seconds, so a seeded retraining changes course at the
same point on any machine. Each change goes into the retraining's record.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

STAGES = ("as configured", "wider exploration", "curriculum from easier starts")


@dataclass
class CourseSettings:
    enabled: bool = True
    stall_updates: int = 600  # updates without progress before the next stage
    progress_m: float = 0.25  # [m] closer to the goal than before: progress
    wide_noise: float = 0.6  # exploration std in action units at stage 1 and after
    curriculum_share: float = 0.5  # of the agent's episodes from an easier start, at stage 2
    keep_every: int = 5  # of a validation rollout's steps, every this many is a start


@dataclass
class Course:
    settings: CourseSettings
    noise: float  # the configured exploration noise
    stage: int = 0
    best: float = float("inf")  # [m] the closest a validation came to the goal
    since: int = 0  # updates at the last progress or change
    starts: list[dict] = field(default_factory=list)  # the curriculum's start states
    changes: list[dict] = field(default_factory=list)  # {"updates", "stage"} per change

    @property
    def exploration(self) -> float:
        """The exploration noise of the present stage."""
        if self.stage >= 1:
            return max(self.noise, self.settings.wide_noise)
        return self.noise

    def validated(self, closest: float, states: list[dict], updates: int) -> None:
        """A validation came ``closest`` [m] to the goal, through ``states``, after ``updates``."""
        s = self.settings
        if closest < self.best - s.progress_m:
            self.best, self.since = closest, updates
            self.starts = list(states)  # the best rollout so far: its states are the easier starts
            return
        if s.enabled and self.stage < len(STAGES) - 1 and updates - self.since >= s.stall_updates:
            self.stage += 1
            self.since = updates
            self.changes.append({"updates": int(updates), "stage": STAGES[self.stage]})

    def add_starts(self, states: list[dict]) -> None:
        """More easy starts (states the policy was found to solve from)."""
        self.starts.extend(states)

    def start(self, rng: np.random.Generator) -> dict | None:
        """An easier start for the next agent episode, or None (the usual start)."""
        if self.stage < 2 or not self.starts or rng.random() >= self.settings.curriculum_share:
            return None
        return self.starts[int(rng.integers(len(self.starts)))]
