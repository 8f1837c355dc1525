"""Retraining in the twin (TD3DT, the paper's Algorithm 2), optionally with a human steering.

:class:`Retrainer` runs ``worlds`` parallel episodes from the twin's snapshot at the halt, keeps
learning with the pre-training buffers, and stops at the first deterministic validation rollout
that reaches the goal, or when its budget of updates and experience runs out. The budget counts
no clock, so a seeded retraining ends the same on an idle and a loaded machine; wall time is
only an outer safety cap (``max_seconds``), reported (``RetrainEnd.WALL_CAP``) when it bites.
A human drives a world of their own beside them; their transitions become demonstrations.
docs/ARCHITECTURE.md ("How retraining works") explains the schedule and the demonstrations.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable

import numpy as np

from twinnav.envs.core import NavCore
from twinnav.twin.course import Course, CourseSettings
from twinnav.twin.safety import (
    ClearanceFloor,
    MoverPush,
    StallRule,
    collision_threshold,
    rollout_floor,
)
from twinnav.types import RetrainEnd


@runtime_checkable
class HumanInput(Protocol):
    """What the twin asks of a human operator (implemented in :mod:`twinnav.human`)."""

    realtime: bool  # True: a person, who needs the virtual robot at the robot's own pace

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
    # gradient updates: the budget (no clock: the same on any machine); 8,000 is what the paper's
    # 60 s bought on our 2-core machine (about 145 a second, 8 worlds stepping beside them)
    max_updates: int = 8000
    max_seconds: float = 300.0  # [s] wall clock: only an outer safety cap, reported if it bites
    episode_steps: int = 250  # steps per retraining episode (25 s of robot time)
    noise: float = 0.3  # exploration std in action units
    utd: float = 0.5  # gradient updates per environment step
    validate_every: int = 8  # episodes between validation rollouts ...
    validate_steps: int = 1  # ... and at least this many steps between them (0: by episodes)
    validate_wait: float = 0.01  # training steps a validation waits per step it rolled out
    human_steps: int = 150  # steps of a human-assisted episode a human may drive at most ...
    hand_back_every: int = 5  # ... and every this many of them, a validation rollout from the
    # human's present state: when it reaches the goal the operator is told the twin can take over
    human_episodes: int = 3  # how many episodes (the first ones) a human may assist
    # where the human's way may end the retraining (``resume_along_human``, no movers), the
    # human's world waits at the halt (storing nothing) for up to this many steps of each of
    # their episodes until their first command, so that their way begins where the robot
    # stands: a person (the scripted one: 0.3-0.4 s) reacts before they steer, and meanwhile
    # the agent's noisy actions drove a robot wedged in a gap into its floor, every episode
    human_reaction_steps: int = 10
    # where the policy can take over from the human's present state, validate the human's way
    # there (their actions from the halt) and the policy from its end: if that passes, the
    # retraining ends, and the robot drives the human's way before the policy resumes (only in
    # a twin without movers: the way is steered against their predicted paths)
    resume_along_human: bool = True
    # a validation passes only where this many rollouts more, each with seeded noise of this
    # std on every action (action units), reach the goal too (0: the noise-free one alone;
    # never with movers in the twin)
    robust_rollouts: int = 2
    robust_noise: float = 0.1
    demo_bc_weight: float = 1.0  # Q-filtered behaviour cloning on demo rows (0: off) ...
    demo_bc_updates: int = 2000  # ... falling linearly to 0 over this many updates
    demo_q_filter: bool = True  # clone only where the critic rates the human's action higher
    demo_fraction: float = 0.25  # share of every batch drawn from the demonstrations
    demo_resets: float = 0.5  # share of episodes started from a state the human drove through
    course: CourseSettings = field(default_factory=CourseSettings)  # what to change on a stall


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
    end: RetrainEnd = RetrainEnd.BUDGET  # how it ended (``reason`` says it in words)
    wall_capped: bool = False  # the wall-clock safety cap ended it, not the budget
    course_changes: list[dict] = field(default_factory=list)  # {"updates", "stage"} per change
    # validated along the human's way: the actions (in [-1, 1]^2) the robot drives first, one a
    # control cycle, before the policy (None: the policy from the halt was validated)
    prefix: list[tuple[float, float]] | None = None

    @property
    def human_way_steps(self) -> int:
        """Steps of the human's way it was validated along (0: none)."""
        return len(self.prefix or ())


@dataclass
class EpisodeState:
    """Everything one retraining run carries from step to step (world 0 is the human's, if
    there is one: ``h`` = 1)."""

    source: NavCore
    snap: dict
    core: NavCore
    human: HumanInput | None
    keep_floor: bool
    t0: float
    vsteps: int
    budget: int  # agent steps: max_episodes full-length episodes' worth
    next_check: int
    next_validation: int
    human_left: int
    live: np.ndarray  # worlds whose transitions count
    episode_id: np.ndarray
    returns: np.ndarray
    floors: list[ClearanceFloor] = field(default_factory=list)  # per world: what it must keep
    starts: list[str] = field(default_factory=list)  # per world: where its episode began
    demo_starts: list[dict] = field(default_factory=list)  # twin states the human drove through
    demos: list = field(default_factory=list)  # (state, human action, the policy's then)
    per_episode: list[dict] = field(default_factory=list)
    episodes: int = 0
    updates: int = 0
    human_total: int = 0
    human_done: int = 0  # human episodes finished
    sim_time: float = 0.0
    credit: float = 0.0
    step_no: int = 0
    experience: int = 0
    shown: int = 0  # the world the status shows: the human's while they may drive
    last_human: float = 0.0
    can_hand_back: bool = False  # the policy reaches the goal from the human's present state
    checked_at: int = -1  # human steps at the last such check
    takeover_starts: list[dict] = field(default_factory=list)  # states the policy solves from
    way: list = field(default_factory=list)  # world 0's actions since its episode began
    human_began: bool = False  # the human has steered in world 0's present episode
    prefix: list | None = None  # the human's way, validated with the policy from its end
    course: Course | None = None  # what is tried, changed when validation shows no progress
    next_episode: int = 0  # the id the next episode started gets
    ended: tuple = ()  # of the last step: (worlds whose episode ended, reached, collided)
    push: MoverPush | None = None  # the movers' own approach in each step

    @property
    def h(self) -> int:
        return 1 if self.human is not None else 0

    @property
    def n(self) -> int:
        return self.core.n

    @property
    def realtime(self) -> bool:
        return self.human is not None and bool(self.human.realtime)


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
        stall: tuple[float, float] = (0.0, 0.0),
    ):
        self.agent = agent
        self.margin = float(margin)  # [m] validation keeps this beyond the collision distance
        self.escape_band = float(escape_band)  # [m] how far inside it the robot may leave
        # ([s], [m]) the safety check's stall rule, which validation applies in a ``strict``
        # run (a retraining for a halt on no progress); 0 s: never
        self.stall = (float(stall[0]), float(stall[1]))
        self._strict = False  # the present run's
        self._steps_left: int | None = None  # ... and the control steps its mission has left
        self.sampler = sampler
        self.replay = replay
        self.priority = priority
        self.settings = settings or RetrainSettings()
        self.rng = np.random.default_rng(seed)
        self.last_state: EpisodeState | None = None  # the latest run's, for inspection
        # the latest validation rollout: the closest it came to the goal [m], states along it
        self.last_rollout: tuple[float, list[dict]] = (float("inf"), [])

    def validate(
        self,
        source: NavCore,
        snap: dict,
        strict: bool | None = None,
        prefix=None,
        steps_left: int | None = None,
    ) -> tuple[bool, int]:
        """Deterministic rollout from the snapshot: (reached the goal, steps). With a
        ``prefix`` (actions), those drive the first steps, the policy the rest. ``strict`` and
        ``steps_left`` left None: the present run's (see :meth:`run`).

        With a ``margin`` the rollout must also keep that much beyond the collision distance, as
        the safety check's look-ahead will demand of it once the robot moves again. In a
        ``strict`` run (or with ``strict`` True) it must not stay within the ``stall`` rule's
        distance of one spot for its time either: the robot was halted because it made no
        progress, and a policy that crawls to a standstill and turns there for a minute still
        "reaches" the goal on a 50 s rollout. In a run told the mission's ``steps_left`` the
        rollout must reach the goal within them: a way out that takes longer than the mission
        has left is a time-out, not a way out. In a twin without movers, where the noise-free
        rollout passes, so must ``robust_rollouts`` more, each with its own seeded noise of
        ``robust_noise`` on every action (the physical robot never drives exactly what the twin
        does): a way that only the exact actions find is one the robot misses.
        """
        strict = self._strict if strict is None else strict
        left = self._steps_left if steps_left is None else steps_left
        limit = self.settings.episode_steps * 2
        limit = limit if left is None else max(1, min(limit, left))
        ok, steps = self._rollout(source, snap, strict, prefix, limit, None)
        # not with movers in the twin: against their constant-velocity guess for the whole
        # rollout, noise alone decides which nudged robot a walker's line meets
        robust = 0 if _has_movers(source) else self.settings.robust_rollouts
        for k in range(robust if ok else 0):
            rng = np.random.default_rng(k)  # the same noise for every validation: deterministic
            if not self._rollout(source, snap, strict, prefix, limit, rng, keep=False)[0]:
                return False, steps
        return ok, steps

    def _rollout(
        self, source: NavCore, snap: dict, strict: bool, prefix, limit: int, rng, keep=True
    ) -> tuple[bool, int]:
        """One rollout of :meth:`validate`, of at most ``limit`` steps (``rng``: noise on its
        actions; ``keep``: keep its closest approach and states as ``last_rollout``)."""
        core = NavCore(source.scenarios[0], 1, source.config)
        core.restore(0, snap)
        core.steps[0] = 0
        core.max_steps[0] = limit
        threshold = self._threshold(float(core.clearance[0]), core.config)
        if threshold is None:
            return False, 0
        keep_floor = self.margin > 0.0 or threshold < core.config.collision_distance
        push = MoverPush(core)
        floor = self._floor(core, 0, push)
        core.set_collision_distance(threshold)
        closest, states, every = float(core.goal_distance[0]), [], self.settings.course.keep_every
        if keep:
            self.last_rollout = (closest, states)
        stall = StallRule() if strict else None
        for k in range(int(core.max_steps[0])):
            push.before()
            if prefix is not None and k < len(prefix):
                action = np.asarray(prefix[k], dtype=np.float32).reshape(1, 2)
            else:
                action = self.agent.act(core.obs)[None]
            if rng is not None:
                noise = rng.normal(0.0, self.settings.robust_noise, size=2)
                action = np.clip(action + noise, -1.0, 1.0).astype(np.float32)
            _, _, term, trunc, collided, reached = core.step(action)
            p0 = float(push.after()[0])
            if keep_floor and not reached[0] and not floor.ok(float(core.clearance[0]), p0):
                return False, k + 1
            if term[0] or trunc[0]:
                return bool(reached[0]), k + 1
            if stall is not None:
                x, y = float(core.poses[0, 0]), float(core.poses[0, 1])
                if stall.update((k + 1) * core.config.dt, x, y, *self.stall) is not None:
                    return False, k + 1
            if keep and float(core.goal_distance[0]) < closest:
                closest = float(core.goal_distance[0])
                self.last_rollout = (closest, states)
            if keep and every > 0 and k % every == every - 1:
                states.append(core.snapshot(0))
        return False, int(core.max_steps[0])

    def run(
        self,
        source: NavCore,
        human: HumanInput | None = None,
        on_status: Callable[[dict], None] | None = None,
        abort: Callable[[], str | None] | None = None,
        strict: bool = False,
        steps_left: int | None = None,
    ) -> RetrainResult:
        """Retrain from world 0 of ``source`` until validated, aborted or out of budget
        (``strict``: its validations apply the stall rule; ``steps_left``: the control steps
        the mission has left, which every validation rollout must reach the goal within; see
        :meth:`validate`)."""
        self._strict, self._steps_left = strict, steps_left
        try:
            return self._run(source, human, on_status, abort)
        finally:
            self._strict, self._steps_left = False, None

    def _run(self, source, human, on_status, abort) -> RetrainResult:
        st = self._prepare(source, human)
        if isinstance(st, RetrainResult):
            return st
        while True:
            check = self._step(st)
            if st.prefix is not None:
                return self._result(st, True, "validated along the human's way",
                                    RetrainEnd.VALIDATED)  # fmt: skip
            check = self._finish_episodes(st, on_status) or check
            if self._validation_due(st, check):
                ok, st.vsteps = self.validate(source, st.snap)
                if ok:
                    return self._result(st, True, "validated", RetrainEnd.VALIDATED)
                st.course.validated(*self.last_rollout, st.updates)
                st.next_check = self._next_check(st.step_no, st.vsteps)
            stop = abort() if abort is not None else None
            if stop:
                return self._result(st, False, f"aborted: {stop}", RetrainEnd.ABORTED)
            spent = self.budget_spent(st)
            capped = not spent and time.perf_counter() - st.t0 > self.settings.max_seconds
            if spent or capped:
                ok, st.vsteps = self.validate(source, st.snap)
                if ok:
                    return self._result(st, True, "validated", RetrainEnd.VALIDATED)
                if capped:
                    reason = f"wall-clock cap of {self.settings.max_seconds:g} s"
                    return self._result(st, False, reason, RetrainEnd.WALL_CAP)
                return self._result(st, False, "budget exhausted", RetrainEnd.BUDGET)

    def budget_spent(self, st: EpisodeState) -> bool:
        """The budget decision: updates and experience only, never a clock."""
        return st.experience >= st.budget or st.updates >= self.settings.max_updates

    # -- the steps of a run -----------------------------------------------------------------

    def _prepare(self, source: NavCore, human: HumanInput | None) -> EpisodeState | RetrainResult:
        """Validate the policy as it is; if it fails, the episode state of a new run."""
        s = self.settings
        t0 = time.perf_counter()
        snap = source.snapshot(0)
        ok, vsteps = self.validate(source, snap)
        if ok:
            reason = "the policy already reaches the goal from here"
            return RetrainResult(True, 0, 0, time.perf_counter() - t0, 0, vsteps, reason,
                                 end=RetrainEnd.ALREADY_WORKS)  # fmt: skip
        threshold = self._threshold(float(source.clearance[0]), source.config)
        if threshold is None:  # contact in the twin: every episode would end at its first step
            reason = ("the twin's robot is inside the collision distance of a mirrored obstacle "
                      f"(more than {self.escape_band:g} m: contact in the twin)")  # fmt: skip
            return RetrainResult(False, 0, 0, time.perf_counter() - t0, 0, vsteps, reason,
                                 end=RetrainEnd.CONTACT)  # fmt: skip
        if human is not None and s.demo_bc_weight > 0 and hasattr(self.agent, "start_bc_schedule"):
            # the decay counts from now: a pre-trained agent's update counter is far past it
            self.agent.start_bc_schedule(s.demo_bc_weight, s.demo_bc_updates, s.demo_q_filter)
        # World 0 is the human's when there is one, beside the ``worlds`` agent worlds.
        h = 1 if human is not None else 0
        n = s.worlds + h
        core = NavCore([source.scenarios[0]] * n, n, source.config)
        core.set_collision_distance(threshold)
        st = EpisodeState(
            source=source, snap=snap, core=core, human=human, t0=t0, vsteps=vsteps,
            keep_floor=self.margin > 0.0 or threshold < source.config.collision_distance,
            push=MoverPush(core),
            budget=s.max_episodes * s.episode_steps, next_check=self._next_check(0, vsteps),
            next_validation=s.validate_every,
            human_left=s.human_steps if h and s.human_episodes > 0 else 0,
            live=np.ones(n, bool), episode_id=np.arange(n), returns=np.zeros(n),
            last_human=time.monotonic(), next_episode=n, course=Course(s.course, s.noise),
        )  # fmt: skip
        self.last_state = st
        for i in range(n):
            self._restart(st, i)
        if h and s.human_episodes <= 0 and not st.realtime:
            st.live[0] = False  # a scripted operator with no episodes to assist
        return st

    def _step(self, st: EpisodeState) -> bool:
        """One step of every world: act, store, update. True if a validation is due by steps."""
        s, core = self.settings, st.core
        obs = core.obs.copy()
        actions = self.agent.act(obs, noise_sigma=st.course.exploration, rng=self.rng)
        actions = np.asarray(actions, dtype=np.float32).reshape(st.n, 2)
        demo = np.zeros(st.n, bool)
        keep = st.live
        held = bool(st.h) and self._human_turn(st, obs, actions, demo)
        if held:  # the human's world waits at the halt for their first key
            keep = st.live.copy()
            keep[0] = False
        if st.keep_floor:
            st.push.before()
        if keep[0] and st.h:
            st.way.append(actions[0].copy())
        next_obs, reward, term, trunc, collided, reached = core.step(actions)
        if st.keep_floor:
            term, collided, reward = self._floor_breaks(st, term, collided, reached, reward)
        st.sim_time += core.config.dt
        st.returns += reward
        tr = (obs, actions, reward.astype(np.float32), next_obs.copy(), term.astype(np.float32))
        self._store(st, tr, demo, keep)
        self._learn(st)
        st.step_no += 1
        if held:
            self._restart(st, 0)  # still the halt, movers and all, when the human begins
            st.returns[0] = 0.0
        st.ended = (term | trunc) & keep, reached, collided
        return s.validate_steps > 0 and st.step_no >= st.next_check

    def _human_turn(self, st: EpisodeState, obs, actions, demo) -> bool:
        """World 0: the human's command replaces the agent's action while they may drive. True
        where world 0 waits at the halt this step for the human's first command."""
        core, human, s = st.core, st.human, self.settings
        in_window = st.live[0] and st.human_left > 0
        st.shown = 0 if st.live[0] else 1
        if not (st.live[0] and (in_window or (st.realtime and human.engaged))):
            return False
        # a person needs the robot's own pace; the scripted stand-in runs on sim time
        if st.realtime:
            time.sleep(max(0.0, st.last_human + core.config.dt - time.monotonic()))
            st.last_human = time.monotonic()
        self._check_takeover(st)
        status = _status(core, st.sim_time, int(st.episode_id[0]), "human")
        status["can_hand_back"] = st.can_hand_back
        human.notify(status)
        cmd = human.command(time.monotonic() if st.realtime else st.sim_time)
        if in_window:
            st.human_left -= 1
        if cmd is None:
            waited = s.human_steps - st.human_left
            reacting = in_window and not st.human_began and waited <= s.human_reaction_steps
            if reacting and self._way_may_end(st):
                actions[0] = core.config.twist_to_action(0.0, 0.0)
                return True
            return False
        st.human_began = True
        actions[0] = core.config.twist_to_action(*cmd)
        demo[0] = True
        st.human_total += 1
        st.demos.append((obs[0].copy(), actions[0].copy(), self.agent.act(obs[0])))
        if st.human_total > 1:  # the first one is the halt itself
            st.demo_starts.append(core.snapshot(0))
        return False

    def _check_takeover(self, st: EpisodeState) -> None:
        """Every ``hand_back_every`` human steps: could the policy take over from here?"""
        every = self.settings.hand_back_every
        if every <= 0 or st.can_hand_back or st.human_total == st.checked_at:
            return
        if st.human_total == 0 or st.human_total % every:
            return
        st.checked_at = st.human_total
        snap = st.core.snapshot(0)
        ok, _ = self.validate(st.core, snap)
        if ok:
            st.can_hand_back = True
            st.takeover_starts.append(snap)
            st.course.add_starts([snap])
            if self._way_may_end(st):
                # the whole way, from the halt as the robot will drive it (floor, stall rule)
                along, steps = self.validate(st.source, st.snap, prefix=st.way)
                if along:
                    st.prefix, st.vsteps = [tuple(map(float, a)) for a in st.way], steps

    def _way_may_end(self, st: EpisodeState) -> bool:
        """May the human's way end this retraining (``resume_along_human``)? Only in a twin
        without movers: the way is driven as it was steered, and a walker does not walk the
        constant-velocity line the twin predicts for it."""
        return self.settings.resume_along_human and not _has_movers(st.source)

    def _store(self, st: EpisodeState, tr: tuple, demo: np.ndarray, keep: np.ndarray) -> None:
        """The ``keep`` worlds' transitions into the replay buffer; the human's as
        demonstrations."""
        if not keep.all():
            tr, demo = tuple(x[keep] for x in tr), demo[keep]
        self.replay.add(*tr, is_demo=demo)
        agent_rows = ~demo
        if agent_rows.any():
            self.priority.add(*(x[agent_rows] for x in tr))
        if demo.any() and getattr(self.priority, "demo_capacity", 0) > 0:
            self.priority.add(*(x[demo] for x in tr), is_demo=True)

    def _learn(self, st: EpisodeState) -> None:
        """The same updates per step as without a human: utd per agent world."""
        s = self.settings
        st.credit += s.utd * s.worlds
        st.experience += s.worlds
        while st.credit >= 1.0:
            batch = self._sample()
            info = self.agent.update(batch)
            self.sampler.update_priorities(batch, info["td_errors"])
            st.updates += 1
            st.credit -= 1.0

    def _finish_episodes(self, st: EpisodeState, on_status) -> bool:
        """Log and restart the worlds whose episode ended; True if a human episode ended."""
        s = self.settings
        ended, reached, collided = st.ended
        human_ended = False
        for i in np.flatnonzero(ended):
            outcome = "success" if reached[i] else "collision" if collided[i] else "timeout"
            is_human = bool(i < st.h)
            st.per_episode.append({"episode": int(st.episode_id[i]), "outcome": outcome,
                                   "return": float(st.returns[i]), "start": st.starts[i],
                                   "human": is_human})  # fmt: skip
            st.episode_id[i] = st.next_episode
            st.next_episode += 1
            st.returns[i] = 0.0
            if is_human:
                # what the human showed is in the buffers now: see whether it was enough
                human_ended = True
                st.human_done += 1
                st.human_left = s.human_steps if st.human_done < s.human_episodes else 0
                st.live[0] = st.human_left > 0 or st.realtime
                st.can_hand_back, st.checked_at = False, -1
                st.way, st.human_began = [], False
                self._restart(st, 0)
                continue
            st.episodes += 1
            self._restart(st, int(i), from_demo=True)
            if on_status is not None:
                on_status(self._progress(st, outcome))
        return human_ended

    def _progress(self, st: EpisodeState, outcome: str) -> dict:
        status = _status(st.core, st.sim_time, st.episodes, "agent", st.shown)
        status.update(
            episodes=st.episodes,
            last_outcome=outcome,
            last_return=st.per_episode[-1]["return"],
            successes=sum(e["outcome"] == "success" for e in st.per_episode),
            seconds=time.perf_counter() - st.t0,
            updates=st.updates,
            budget_used=self._budget_used(st),
        )
        return status

    def _validation_due(self, st: EpisodeState, check: bool) -> bool:
        """Every ``validate_every`` episodes (as often as the rollouts' cost allows), or now."""
        s = self.settings
        by_episodes = st.episodes >= st.next_validation
        if by_episodes:
            st.next_validation = st.episodes + s.validate_every
            by_episodes = s.validate_steps <= 0 or st.step_no >= st.next_check
        return by_episodes or check

    def _result(self, st: EpisodeState, ok: bool, reason: str, end: RetrainEnd) -> RetrainResult:
        gap_before = gap_after = None
        if st.demos:
            states = np.stack([d[0] for d in st.demos])
            human_a = np.stack([d[1] for d in st.demos])
            own = np.stack([d[2] for d in st.demos])
            gap_before = float(np.linalg.norm(own - human_a, axis=1).mean())
            gap_after = float(np.linalg.norm(self.agent.act(states) - human_a, axis=1).mean())
        return RetrainResult(ok, st.episodes, st.updates, time.perf_counter() - st.t0,
                             st.human_total, st.vsteps, reason, st.per_episode, gap_before,
                             gap_after, end, end == RetrainEnd.WALL_CAP,
                             list(st.course.changes), st.prefix)  # fmt: skip

    # -- helpers ------------------------------------------------------------------------------

    def _budget_used(self, st: EpisodeState) -> float:
        """The share of the budget spent: the larger of experience and updates."""
        exp = st.experience / st.budget if st.budget else 1.0
        upd = st.updates / self.settings.max_updates if self.settings.max_updates > 0 else 1.0
        return min(1.0, max(exp, upd))

    def _threshold(self, clearance: float, config) -> float | None:
        """The collision threshold of rollouts from a state with this clearance (None: none)."""
        return collision_threshold(clearance, config.collision_distance, self.escape_band)

    def _floor(self, core: NavCore, i: int, push: MoverPush) -> ClearanceFloor:
        """The floor a rollout of world i keeps from where it stands now (the look-ahead's)."""
        distance = core.config.collision_distance
        return rollout_floor(float(core.clearance[i]), distance, self.margin, push.on)

    def _next_check(self, step_no: int, rollout_steps: int) -> int:
        """The training step at which the next validation is due, after one at ``step_no`` that
        rolled out ``rollout_steps`` steps (a long rollout buys a longer wait)."""
        s = self.settings
        return step_no + max(s.validate_steps, int(np.ceil(rollout_steps * s.validate_wait)))

    def _floor_breaks(self, st: EpisodeState, term, collided, reached, reward):
        """End an episode that breaks its :class:`ClearanceFloor` as a collision, with the
        collision reward: the agent must not learn a way the safety check then refuses."""
        core = st.core
        pushed = st.push.after()
        broken = np.zeros_like(term)
        for i in range(term.size):
            p = float(pushed[i])
            if not (term[i] or reached[i]) and not st.floors[i].ok(float(core.clearance[i]), p):
                broken[i] = True
        if not broken.any():
            return term, collided, reward
        reward = reward.copy()
        reward[broken] = core.config.collision_reward
        return term | broken, collided | broken, reward

    def _sample(self):
        """One update batch; a ``demo_fraction`` share of demonstrations once there are some."""
        size = self.agent.config.batch_size
        fraction = self.settings.demo_fraction
        if fraction > 0 and getattr(self.priority, "num_demos", 0) > 0:
            return self.sampler.sample(size, self.rng, demo_fraction=fraction)
        return self.sampler.sample(size, self.rng)

    def _restart(self, st: EpisodeState, i: int, from_demo: bool = False) -> None:
        """World i back to the halt -- or, for a ``demo_resets`` share of the agent's episodes
        once a human has driven, to a random state along the human's way."""
        core, snap, begins = st.core, st.snap, "halt"
        easier = st.course.start(self.rng) if from_demo and st.course is not None else None
        if easier is not None:
            snap, begins = easier, "curriculum"
        elif from_demo and st.demo_starts and self.rng.random() < self.settings.demo_resets:
            snap = st.demo_starts[int(self.rng.integers(len(st.demo_starts)))]
            begins = "human path"
        core.restore(i, snap)
        core.steps[i] = 0
        core.max_steps[i] = self.settings.episode_steps
        floor = self._floor(core, i, st.push)
        if i < len(st.floors):
            st.floors[i], st.starts[i] = floor, begins
        else:
            st.floors.append(floor)
            st.starts.append(begins)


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


def _has_movers(core: NavCore) -> bool:
    """Are there movers in world 0 of ``core`` (the twin's, mirrored at the halt)?"""
    return bool(core.world.n_dyn[0])
