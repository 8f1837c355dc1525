"""Retraining in the twin (TD3DT, the paper's Algorithm 2), optionally with a human steering.

Episodes start from the snapshot of the twin taken at the halt (pose, goal, mirrored obstacles)
in ``worlds`` parallel copies. TD3 keeps learning with the pre-training replay and priority
buffers (kept, not reset: that is what guards against catastrophic forgetting). Retraining ends
when a deterministic validation rollout from the snapshot reaches the goal without a collision,
or when its budget runs out: wall time, and experience (``max_episodes`` full-length episodes'
worth of agent steps, so that episodes which end at once -- a policy driving straight into the
clearance floor -- do not use it up before anything has been learnt). The rollout runs every
``validate_every`` episodes and, between those, as often as its cost allows: a rollout is cheap
(one world, no gradients: about 0.1 ms a step against about 12 ms for a training step of 8
worlds and 4 updates), so the next one waits ``validate_steps`` training steps, or longer after
a long rollout (``validate_wait`` training steps per rollout step), which keeps validating
under about half of the time even when every rollout runs to its step limit. The robot resumes
as soon as the policy works, not at the next round number of steps -- and how soon that is
tells the methods apart: most halts need only tens of updates.

With a ``margin`` (the safety check's), the validation refuses a rollout that comes closer than
the collision distance plus the margin (:class:`~twinnav.twin.safety.ClearanceFloor`), and the
retraining episodes keep the same floor: breaking it ends an episode as a collision. Otherwise
the agent would learn ways the safety check then refuses. A twin robot up to ``escape_band``
inside the collision distance (the mirrored obstacle a few cm closer than the real one) learns
to leave: its rollouts collide only by coming closer
(:func:`~twinnav.twin.safety.collision_threshold`).

A human (or the scripted stand-in) drives a world of their own, world 0, beside the ``worlds``
agent worlds, during the first ``human_steps`` steps of each of the first ``human_episodes``
episodes there (the agent drives the rest of such an episode). Those transitions are stored as
demonstrations (the priority buffer's protected region, with a priority bonus, and the replay
buffer); the agent's own episodes, updates and validations go on as without a human, and each
finished human episode is followed by a validation. The twin knows nothing of keyboards: a
:class:`HumanInput` is handed in.

How the demonstrations are used (the recipe of Nair et al. 2018, "Overcoming exploration in
reinforcement learning with demonstrations"):

* every update batch holds a fixed share of them (``demo_fraction``), however few there are;
* a behaviour-cloning term pulls the policy towards the human's action -- only where the critic
  rates that action above the policy's own (the Q-filter, ``demo_q_filter``) -- with a weight
  that falls to zero over ``demo_bc_updates`` updates: the paper's "gradually reduce human
  input";
* a share of the agent's episodes (``demo_resets``) start from states the human drove through,
  so the agent practises the way on from there while the validation still starts at the halt.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from twinnav.envs.core import NavCore
from twinnav.twin.safety import ClearanceFloor, collision_threshold


@runtime_checkable
class HumanInput(Protocol):
    """What the twin asks of a human operator (implemented in :mod:`twinnav.human`)."""

    @property
    def engaged(self) -> bool: ...

    def command(self, now: float) -> tuple[float, float] | None:
        """The human's (v [m/s], omega [rad/s]) now, or None when the agent should drive."""

    def notify(self, status: dict) -> None:
        """Status pushed by the twin: mode, episode, driver, pose, goal, obstacles, time."""


@dataclass
class RetrainSettings:
    worlds: int = 8  # parallel episodes from the snapshot
    max_episodes: int = 400  # experience budget, in full-length episodes of all agent worlds
    max_seconds: float = 60.0  # [s] wall clock
    episode_steps: int = 250  # steps per retraining episode (25 s of robot time)
    noise: float = 0.3  # exploration std in action units
    utd: float = 0.5  # gradient updates per environment step
    validate_every: int = 8  # episodes between validation rollouts ...
    validate_steps: int = 1  # ... and at least this many steps between them (0: by episodes)
    validate_wait: float = 0.01  # training steps a validation waits per step it rolled out
    human_steps: int = 30  # steps of each human-assisted episode a human may drive
    human_episodes: int = 3  # how many episodes (the first ones) a human may assist
    demo_bc_weight: float = 1.0  # Q-filtered behaviour cloning on demo rows (0: off) ...
    demo_bc_updates: int = 2000  # ... falling linearly to 0 over this many updates
    demo_q_filter: bool = True  # clone only where the critic rates the human's action higher
    demo_fraction: float = 0.25  # share of every batch drawn from the demonstrations
    demo_resets: float = 0.5  # share of episodes started from a state the human drove through


@dataclass
class RetrainResult:
    success: bool
    episodes: int
    updates: int
    seconds: float
    human_steps: int
    validation_steps: int
    reason: str
    per_episode: list[dict] = field(default_factory=list)
    # Does the retrained policy merely replay the human? Mean distance (action units) between
    # the policy's action and the human's on the demonstrated states, before and after.
    imitation_gap_before: float | None = None
    imitation_gap_after: float | None = None


class Retrainer:
    def __init__(
        self,
        agent,
        sampler,
        replay,
        priority,
        settings: RetrainSettings | None = None,
        seed: int = 0,
        margin: float = 0.0,
        escape_band: float = 0.0,
    ):
        self.agent = agent
        self.margin = float(margin)  # [m] validation keeps this beyond the collision distance
        self.escape_band = float(escape_band)  # [m] how far inside it the robot may leave
        self.sampler = sampler
        self.replay = replay
        self.priority = priority
        self.s = settings or RetrainSettings()
        self.rng = np.random.default_rng(seed)
        self._demo_starts: list[dict] = []  # twin states the human drove through (this run)
        self._starts: list[str] = []
        self._floors: list[ClearanceFloor] = []  # per world: the clearance its episode must keep

    def validate(self, source: NavCore, snap: dict) -> tuple[bool, int]:
        """Deterministic rollout from the snapshot: (reached the goal, steps).

        With a ``margin`` the rollout must also keep that much beyond the collision distance, as
        the safety check's look-ahead will demand of it once the robot moves again.
        """
        core = NavCore(source.scenarios[0], 1, source.config)
        core.restore(0, snap)
        core.steps[0] = 0
        core.max_steps[0] = self.s.episode_steps * 2
        limit = core.config.collision_distance + self.margin
        floor = ClearanceFloor(float(core.clearance[0]), limit)
        threshold = self._threshold(float(core.clearance[0]), core.config)
        if threshold is None:
            return False, 0
        core.set_collision_distance(threshold)
        keep_floor = self.margin > 0.0 or threshold < core.config.collision_distance
        for k in range(int(core.max_steps[0])):
            _, _, term, trunc, collided, reached = core.step(self.agent.act(core.obs)[None])
            if keep_floor and not reached[0] and not floor.ok(float(core.clearance[0])):
                return False, k + 1
            if term[0] or trunc[0]:
                return bool(reached[0]), k + 1
        return False, int(core.max_steps[0])

    def run(
        self,
        source: NavCore,
        human: HumanInput | None = None,
        on_status: Callable[[dict], None] | None = None,
        abort: Callable[[], str | None] | None = None,
    ) -> RetrainResult:
        s = self.s
        t0 = time.perf_counter()
        snap = source.snapshot(0)
        ok, vsteps = self.validate(source, snap)
        if ok:
            return RetrainResult(
                True,
                0,
                0,
                time.perf_counter() - t0,
                0,
                vsteps,
                "the policy already reaches the goal from here",
            )
        threshold = self._threshold(float(source.clearance[0]), source.config)
        if threshold is None:
            # contact in the twin: every episode from here would end at its first step
            return RetrainResult(
                False,
                0,
                0,
                time.perf_counter() - t0,
                0,
                vsteps,
                "the twin's robot is inside the collision distance of a mirrored obstacle "
                f"(more than {self.escape_band:g} m: contact in the twin)",
            )
        if human is not None and s.demo_bc_weight > 0 and hasattr(self.agent, "start_bc_schedule"):
            # the decay counts from now: a pre-trained agent's update counter is far past it
            self.agent.start_bc_schedule(s.demo_bc_weight, s.demo_bc_updates, s.demo_q_filter)
        # World 0 is the human's when there is one, an extra world beside the ``worlds`` agent
        # worlds: the agent's own episodes, updates and validations go on as in TD3DT, and the
        # human's transitions come on top (their episodes do not count towards validation).
        h = 1 if human is not None else 0
        n = s.worlds + h
        core = NavCore([source.scenarios[0]] * n, n, source.config)
        core.set_collision_distance(threshold)
        keep_floor = self.margin > 0.0 or threshold < source.config.collision_distance
        self._starts = []  # per world: where its present episode began
        self._floors = []
        for i in range(n):
            self._restart(core, i, snap)
        live = np.ones(n, bool)  # worlds whose transitions count
        episodes = updates = human_total = 0
        episode_id = np.arange(n)
        next_episode = n
        human_left = s.human_steps if h and s.human_episodes > 0 else 0
        human_done = 0  # human episodes finished
        if h and s.human_episodes <= 0 and not getattr(human, "realtime", False):
            live[0] = False  # a scripted operator with no episodes to assist
        demos = []  # (state, human action, the policy's own action then)
        self._demo_starts = []
        realtime = bool(getattr(human, "realtime", False))
        last_human = time.monotonic()
        sim_time = 0.0
        credit = 0.0
        next_validation = s.validate_every
        step_no = 0
        # An episode that ends at its first step (the policy drives straight into the floor)
        # costs little: the budget is experience, max_episodes full-length episodes' worth.
        experience, budget = 0, s.max_episodes * s.episode_steps
        next_check = self._next_check(0, vsteps)
        per_episode = []
        returns = np.zeros(n)
        reason = "budget exhausted"
        shown = 0  # the world the status shows: the human's while they may drive
        while True:
            obs = core.obs.copy()
            actions = self.agent.act(obs, noise_sigma=s.noise, rng=self.rng)
            actions = np.asarray(actions, dtype=np.float32).reshape(n, 2)
            demo = np.zeros(n, bool)
            in_window = h and live[0] and human_left > 0
            shown = 0 if h and live[0] else h
            if h and live[0] and (in_window or (realtime and human.engaged)):
                # a person needs the robot's own pace; the scripted stand-in runs on sim time
                if realtime:
                    time.sleep(max(0.0, last_human + core.config.dt - time.monotonic()))
                    last_human = time.monotonic()
                human.notify(_status(core, sim_time, int(episode_id[0]), "human"))
                cmd = human.command(time.monotonic() if realtime else sim_time)
                if in_window:
                    human_left -= 1
                if cmd is not None:
                    actions[0] = core.config.twist_to_action(*cmd)
                    demo[0] = True
                    human_total += 1
                    demos.append((obs[0].copy(), actions[0].copy(), self.agent.act(obs[0])))
                    if human_total > 1:  # the first one is the halt itself
                        self._demo_starts.append(core.snapshot(0))
            next_obs, reward, term, trunc, collided, reached = core.step(actions)
            if keep_floor:
                term, collided, reward = self._floor_breaks(core, term, collided, reached, reward)
            sim_time += core.config.dt
            returns += reward
            tr = (obs, actions, reward.astype(np.float32), next_obs.copy(), term.astype(np.float32))
            if not live.all():
                tr, demo = tuple(x[live] for x in tr), demo[live]
            self.replay.add(*tr, is_demo=demo)
            agent_rows = ~demo
            if agent_rows.any():
                self.priority.add(*(x[agent_rows] for x in tr))
            if demo.any() and getattr(self.priority, "demo_capacity", 0) > 0:
                self.priority.add(*(x[demo] for x in tr), is_demo=True)
            credit += s.utd * s.worlds  # the same updates per step as without a human
            experience += s.worlds
            while credit >= 1.0:
                batch = self._sample()
                info = self.agent.update(batch)
                self.sampler.update_priorities(batch, info["td_errors"])
                updates += 1
                credit -= 1.0
            step_no += 1
            check = s.validate_steps > 0 and step_no >= next_check
            for i in np.flatnonzero((term | trunc) & live):
                outcome = "success" if reached[i] else "collision" if collided[i] else "timeout"
                is_human = bool(i < h)
                per_episode.append(
                    {
                        "episode": int(episode_id[i]),
                        "outcome": outcome,
                        "return": float(returns[i]),
                        "start": self._starts[i],
                        "human": is_human,
                    }
                )
                episode_id[i] = next_episode
                next_episode += 1
                returns[i] = 0.0
                if is_human:
                    # what the human showed is in the buffers now: see whether it was enough
                    check = True
                    human_done += 1
                    human_left = s.human_steps if human_done < s.human_episodes else 0
                    live[0] = human_left > 0 or realtime
                    self._restart(core, 0, snap)
                    continue
                episodes += 1
                self._restart(core, int(i), snap, from_demo=True)
                if on_status is not None:
                    st = _status(core, sim_time, episodes, "agent", shown)
                    st.update(
                        episodes=episodes,
                        last_outcome=outcome,
                        last_return=per_episode[-1]["return"],
                        successes=sum(e["outcome"] == "success" for e in per_episode),
                        seconds=time.perf_counter() - t0,
                        updates=updates,
                        budget_used=experience / budget if budget else 1.0,
                    )
                    on_status(st)
            by_episodes = episodes >= next_validation
            if by_episodes:
                next_validation = episodes + s.validate_every
                # ... as often as the rollouts' cost allows, however short the episodes are
                by_episodes = s.validate_steps <= 0 or step_no >= next_check
            if by_episodes or check:
                ok, vsteps = self.validate(source, snap)
                if ok:
                    reason = "validated"
                    break
                next_check = self._next_check(step_no, vsteps)
            stop = abort() if abort is not None else None
            if stop:
                ok, reason = False, f"aborted: {stop}"
                break
            if experience >= budget or time.perf_counter() - t0 > s.max_seconds:
                ok, vsteps = self.validate(source, snap)
                reason = "validated" if ok else "budget exhausted"
                break
        gap_before = gap_after = None
        if demos:
            states = np.stack([d[0] for d in demos])
            human_a = np.stack([d[1] for d in demos])
            gap_before = float(
                np.linalg.norm(np.stack([d[2] for d in demos]) - human_a, axis=1).mean()
            )
            gap_after = float(np.linalg.norm(self.agent.act(states) - human_a, axis=1).mean())
        return RetrainResult(
            ok,
            episodes,
            updates,
            time.perf_counter() - t0,
            human_total,
            vsteps,
            reason,
            per_episode,
            gap_before,
            gap_after,
        )

    def _threshold(self, clearance: float, config) -> float | None:
        """The collision threshold of rollouts from a state with this clearance (None: none)."""
        return collision_threshold(clearance, config.collision_distance, self.escape_band)

    def _next_check(self, step_no: int, rollout_steps: int) -> int:
        """The training step at which the next validation is due, after one at ``step_no`` that
        rolled out ``rollout_steps`` steps (a long rollout buys a longer wait)."""
        wait = max(self.s.validate_steps, int(np.ceil(rollout_steps * self.s.validate_wait)))
        return step_no + wait

    def _floor_breaks(self, core, term, collided, reached, reward):
        """End an episode that breaks its :class:`ClearanceFloor` as a collision.

        The safety check's look-ahead halts a policy that comes closer than the collision
        distance plus ``margin``, and the validation fails it; training against the bare
        collision distance would teach a way that is then refused. So the retraining episodes
        keep the same floor: breaking it ends the episode with the collision reward.
        """
        broken = np.zeros_like(term)
        for i in range(term.size):
            if not (term[i] or reached[i]) and not self._floors[i].ok(float(core.clearance[i])):
                broken[i] = True
        if not broken.any():
            return term, collided, reward
        reward = reward.copy()
        reward[broken] = core.config.collision_reward
        return term | broken, collided | broken, reward

    def _sample(self):
        """One update batch; a ``demo_fraction`` share of demonstrations once there are some."""
        size = self.agent.config.batch_size
        if self.s.demo_fraction > 0 and getattr(self.priority, "num_demos", 0) > 0:
            return self.sampler.sample(size, self.rng, demo_fraction=self.s.demo_fraction)
        return self.sampler.sample(size, self.rng)

    def _restart(self, core: NavCore, i: int, snap: dict, from_demo: bool = False) -> None:
        """World i back to the halt -- or, for a ``demo_resets`` share of the agent's episodes
        once a human has driven, to a random state along the human's way."""
        starts = self._demo_starts
        begins = "halt"
        if from_demo and starts and self.rng.random() < self.s.demo_resets:
            snap = starts[int(self.rng.integers(len(starts)))]
            begins = "human path"
        core.restore(i, snap)
        core.steps[i] = 0
        core.max_steps[i] = self.s.episode_steps
        limit = core.config.collision_distance + self.margin
        floor = ClearanceFloor(float(core.clearance[i]), limit)
        if i < len(self._floors):
            self._floors[i], self._starts[i] = floor, begins
        else:
            self._floors.append(floor)
            self._starts.append(begins)


def _status(core: NavCore, t: float, episode: int, driver: str, i: int = 0) -> dict:
    static, boxes, moving = core.world.obstacles(i)
    return {
        "mode": "HUMAN" if driver == "human" else "RETRAINING",  # the operator's display shows it
        "time": t,
        "episode": episode,
        "driver": driver,
        "pose": tuple(float(v) for v in core.poses[0]),
        "goal": tuple(core.goals[0]),
        "obstacles": static + boxes + moving,
        "arena": tuple(core.world.arena[0]),
    }
