"""Replay and prioritized replay (the mixed sampler: test_mixed_sampler.py).

Transitions carry their own serial number in ``obs[:, 0]`` (and ``reward``), so a sampled row
says which transition it is. Prioritized sampling is checked against a plain-array model that
keeps its own ring bookkeeping and draws with ``np.searchsorted`` over ``np.cumsum``.
"""

from __future__ import annotations

import io

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from twinnav.agent.buffers import PrioritizedBuffer, ReplayBuffer

from .helpers import ACT, OBS, assert_batches_equal, serials, transitions


def roundtrip_npz(d: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """Through an ``np.savez`` file read back without pickle, as a checkpoint would."""
    f = io.BytesIO()
    np.savez(f, **d)
    f.seek(0)
    with np.load(f, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def assert_states_equal(a: dict, b: dict) -> None:
    assert a.keys() == b.keys()
    for key in a:
        assert a[key].dtype == b[key].dtype, key
        np.testing.assert_array_equal(a[key], b[key], err_msg=key)


# --- ReplayBuffer ------------------------------------------------------------------------


def test_replay_batch_fields_shapes_and_dtypes():
    buf = ReplayBuffer(100, OBS, ACT)
    buf.add(*transitions(0, 10))
    buf.add(*[x[0] for x in transitions(10, 1)])  # one transition, without a batch axis
    assert len(buf) == 11
    b = buf.sample(7, np.random.default_rng(0))
    assert b.obs.shape == (7, OBS) and b.next_obs.shape == (7, OBS) and b.action.shape == (7, ACT)
    for name in ("obs", "action", "reward", "next_obs", "done", "weights"):
        assert getattr(b, name).dtype == np.float32, name
    assert b.indices.dtype == np.int64 and (b.indices == -1).all()
    assert b.is_demo.dtype == bool and b.from_priority.dtype == bool
    assert (b.weights == 1).all() and not b.from_priority.any() and not b.is_demo.any()
    # Every field of a row belongs to the same transition.
    s = serials(b)
    np.testing.assert_array_equal(b.reward, s)
    np.testing.assert_array_equal(b.action[:, 1], -s)
    np.testing.assert_array_equal(b.next_obs[:, 0], s + 1000)


def test_replay_ring_overwrites_the_oldest_exactly():
    buf = ReplayBuffer(5, OBS, ACT)
    for k in range(7):
        buf.add(*[x[0] for x in transitions(k, 1)])
    assert len(buf) == 5
    state = buf.state_dict()
    # Slots 0 and 1 now hold transitions 5 and 6; 2..4 still hold 2..4.
    np.testing.assert_array_equal(state["obs"][:, 0], [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(state["reward"], [5, 6, 2, 3, 4])
    np.testing.assert_array_equal(state["next_obs"][:, 0], [1005, 1006, 1002, 1003, 1004])
    drawn = set(serials(buf.sample(500, np.random.default_rng(0))))
    assert drawn == {2, 3, 4, 5, 6}


def test_replay_batch_add_equals_one_by_one_even_past_capacity():
    one, many = ReplayBuffer(5, OBS, ACT), ReplayBuffer(5, OBS, ACT)
    one.add(*transitions(0, 3))
    many.add(*transitions(0, 3))
    for k in range(3, 15):
        one.add(*[x[0] for x in transitions(k, 1)])
    slots = many.add(*transitions(3, 12))
    assert_states_equal(one.state_dict(), many.state_dict())
    np.testing.assert_array_equal(slots, (3 + np.arange(12)) % 5)


def test_replay_stores_done_and_demo_flags():
    buf = ReplayBuffer(10, OBS, ACT)
    buf.add(*transitions(0, 4, done=1.0), is_demo=[True, False, True, False])
    b = buf.sample(200, np.random.default_rng(1))
    assert (b.done == 1).all()
    np.testing.assert_array_equal(b.is_demo, serials(b) % 2 == 0)


def test_replay_rejects_bad_shapes_and_empty_sampling():
    buf = ReplayBuffer(10, OBS, ACT)
    obs, action, reward, next_obs, done = transitions(0, 4)
    with pytest.raises(ValueError, match="empty"):
        buf.sample(4, np.random.default_rng(0))
    with pytest.raises(ValueError, match="action"):
        buf.add(obs, action[:, :1], reward, next_obs, done)
    with pytest.raises(ValueError, match="reward"):
        buf.add(obs, action, reward[:3], next_obs, done)
    with pytest.raises(ValueError, match="obs"):
        buf.add(obs[:, :2], action, reward, next_obs, done)
    with pytest.raises(ValueError, match="is_demo"):
        buf.add(obs, action, reward, next_obs, done, is_demo=[True, False])
    with pytest.raises(ValueError):
        buf.add(obs[0], action[0], reward[:1], next_obs[0], done[0])  # reward must be a scalar
    with pytest.raises(ValueError):
        ReplayBuffer(0, OBS, ACT)
    assert len(buf) == 0


def test_replay_sampling_is_deterministic_given_the_generator():
    a, b = ReplayBuffer(50, OBS, ACT), ReplayBuffer(50, OBS, ACT)
    for buf in (a, b):
        buf.add(*transitions(0, 30))
    assert_batches_equal(
        a.sample(16, np.random.default_rng(7)), b.sample(16, np.random.default_rng(7))
    )
    assert not np.array_equal(
        serials(a.sample(16, np.random.default_rng(7))),
        serials(a.sample(16, np.random.default_rng(8))),
    )


@pytest.mark.parametrize("n", [0, 3, 8, 13])
def test_replay_state_dict_round_trip(n):
    buf = ReplayBuffer(8, OBS, ACT)
    if n:
        buf.add(*transitions(0, n), is_demo=np.arange(n) % 3 == 0)
    state = roundtrip_npz(buf.state_dict())
    fresh = ReplayBuffer(8, OBS, ACT)
    fresh.load_state_dict(state)
    assert len(fresh) == len(buf)
    assert_states_equal(fresh.state_dict(), buf.state_dict())
    if n:
        assert_batches_equal(
            fresh.sample(32, np.random.default_rng(3)), buf.sample(32, np.random.default_rng(3))
        )
    # Both keep the same ring position.
    for x in (buf, fresh):
        x.add(*transitions(100, 2))
    assert_states_equal(fresh.state_dict(), buf.state_dict())


def test_replay_load_rejects_mismatches():
    buf = ReplayBuffer(8, OBS, ACT)
    buf.add(*transitions(0, 5))
    good = buf.state_dict()
    cases = {
        "capacity": ReplayBuffer(9, OBS, ACT),
        "shape": ReplayBuffer(8, OBS + 1, ACT),
    }
    for match, other in cases.items():
        with pytest.raises(ValueError, match=match):
            other.load_state_dict(good)
    bad = dict(good, obs=good["obs"].astype(np.float64))
    with pytest.raises(ValueError, match="dtype"):
        ReplayBuffer(8, OBS, ACT).load_state_dict(bad)
    bad = {k: v for k, v in good.items() if k != "done"}
    with pytest.raises(ValueError, match="missing"):
        ReplayBuffer(8, OBS, ACT).load_state_dict(bad)
    with pytest.raises(ValueError, match="unexpected"):
        ReplayBuffer(8, OBS, ACT).load_state_dict(dict(good, extra=np.zeros(1)))
    with pytest.raises(ValueError, match="ptr"):
        ReplayBuffer(8, OBS, ACT).load_state_dict(dict(good, ptr=np.array(2)))
    # A failed load leaves the buffer as it was.
    target = ReplayBuffer(8, OBS, ACT)
    target.add(*transitions(50, 2))
    before = target.state_dict()
    with pytest.raises(ValueError):
        target.load_state_dict(dict(good, reward=good["reward"][:2]))
    assert_states_equal(target.state_dict(), before)


# --- PrioritizedBuffer: a plain-array model ----------------------------------------------


class ReferencePER:
    """Prioritized replay over plain arrays, bookkeeping written out one item at a time."""

    def __init__(self, capacity, alpha, beta0, beta_steps, eps, demo_capacity, demo_bonus):
        self.capacity, self.demo_capacity = capacity, demo_capacity
        self.alpha, self.eps, self.demo_bonus = alpha, eps, demo_bonus
        self.beta0, self.beta_steps = beta0, beta_steps
        self.p = np.zeros(capacity)
        self.stored = np.zeros(capacity, dtype=bool)
        self.serial = np.full(capacity, -1)
        self.demo_next = 0
        self.agent_next = 0
        self.max_p = 1.0
        self.calls = 0

    def add(self, serial, demo):
        if demo:
            slot = self.demo_next % self.demo_capacity
            self.demo_next += 1
        else:
            slot = self.demo_capacity + self.agent_next % (self.capacity - self.demo_capacity)
            self.agent_next += 1
        self.p[slot], self.stored[slot], self.serial[slot] = self.max_p, True, serial

    def update(self, slots, td):
        for slot, t in zip(slots, td, strict=True):
            bonus = self.demo_bonus if slot < self.demo_capacity else 0.0
            self.p[slot] = (abs(t) + bonus + self.eps) ** self.alpha
            self.max_p = max(self.max_p, self.p[slot])

    def sample(self, batch_size, rng):
        beta = self.beta0 + min(self.calls / self.beta_steps, 1.0) * (1 - self.beta0)
        self.calls += 1
        total = self.p.sum()
        points = (np.arange(batch_size) + rng.random(batch_size)) * (total / batch_size)
        slots = np.searchsorted(np.cumsum(self.p), points, side="right")
        n = self.stored.sum()
        prob = self.p / total
        positive = self.stored & (self.p > 0)
        max_w = ((n * prob[positive]) ** -beta).max()
        return slots, (n * prob[slots]) ** -beta / max_w


ops = st.lists(
    st.one_of(
        st.tuples(st.just("add"), st.integers(1, 12), st.booleans()),
        st.tuples(st.just("update"), st.lists(st.integers(0, 6), min_size=1, max_size=12)),
        st.tuples(st.just("sample"), st.integers(1, 16)),
    ),
    min_size=1,
    max_size=25,
)


@settings(max_examples=60, deadline=None)
@given(
    capacity=st.integers(2, 40),
    demo_share=st.floats(0, 0.5),
    operations=ops,
    seed=st.integers(0, 2**32 - 1),
)
def test_prioritized_matches_plain_array_model(capacity, demo_share, operations, seed):
    # alpha = 1, eps = 0 and integer TD errors: all priorities and sums are exact integers, and
    # zero priorities (td = 0) occur often.
    demo_capacity = min(int(capacity * demo_share), capacity - 1)
    kw = dict(alpha=1.0, beta0=0.3, beta_steps=7, eps=0.0, demo_capacity=demo_capacity)
    buf = PrioritizedBuffer(capacity, OBS, ACT, demo_bonus=2.0, **kw)
    ref = ReferencePER(capacity, demo_bonus=2.0, **kw)
    rng_buf, rng_ref = np.random.default_rng(seed), np.random.default_rng(seed)
    chooser = np.random.default_rng(seed + 1)
    serial = 0
    for op in operations:
        if op[0] == "add":
            demo = op[2] and demo_capacity > 0
            for _ in range(op[1]):
                buf.add(*[x[0] for x in transitions(serial, 1)], is_demo=demo)
                ref.add(serial, demo)
                serial += 1
        elif op[0] == "update" and len(buf):
            stored = np.flatnonzero(ref.stored)
            slots = chooser.choice(stored, size=len(op[1]))  # may repeat a slot
            td = np.array(op[1], dtype=float) * chooser.choice([-1, 1], size=len(op[1]))
            buf.update_priorities(slots, td)
            ref.update(slots, td)
        elif op[0] == "sample" and len(buf) and ref.p.sum() > 0:
            b = buf.sample(op[1], rng_buf)
            slots, weights = ref.sample(op[1], rng_ref)
            np.testing.assert_array_equal(b.indices, slots)
            np.testing.assert_allclose(b.weights, weights, rtol=1e-6)
            np.testing.assert_array_equal(serials(b), ref.serial[slots])
            np.testing.assert_array_equal(b.is_demo, slots < demo_capacity)
            assert b.from_priority.all() and (ref.p[slots] > 0).all()
        assert len(buf) == ref.stored.sum()
        assert buf.num_demos == ref.stored[:demo_capacity].sum()
        np.testing.assert_array_equal(buf.priorities(np.arange(capacity)), ref.p)


# --- PrioritizedBuffer: behaviour --------------------------------------------------------


def filled_prioritized(n=8, **kw) -> PrioritizedBuffer:
    buf = PrioritizedBuffer(n, OBS, ACT, **kw)
    buf.add(*transitions(0, n))
    return buf


def test_sampling_frequencies_are_proportional_to_priorities():
    buf = filled_prioritized(8, alpha=1.0, eps=0.0)
    p = np.array([1.0, 2.0, 3.0, 4.0, 0.0, 5.0, 0.5, 0.0])
    buf.update_priorities(np.arange(8), p)  # alpha = 1, eps = 0: priority = |td|
    rng = np.random.default_rng(2024)
    counts = np.zeros(8)
    for _ in range(500):
        np.add.at(counts, buf.sample(40, rng).indices, 1)
    assert counts[p == 0].sum() == 0
    expected = p[p > 0] / p.sum() * counts.sum()
    chi2 = ((counts[p > 0] - expected) ** 2 / expected).sum()
    assert chi2 < 20.5  # 5 degrees of freedom: the 0.1 % tail starts at 20.5


def test_importance_weights_follow_the_formula():
    alpha, beta = 0.6, 0.7
    buf = filled_prioritized(6, alpha=alpha, eps=1e-3)
    td = np.array([0.1, 2.0, 0.5, 3.0, 0.0, 1.0])
    buf.update_priorities(np.arange(6), td)
    b = buf.sample(64, np.random.default_rng(0), beta=beta)
    p = (np.abs(td) + 1e-3) ** alpha
    prob = p / p.sum()
    w = (6 * prob) ** -beta
    np.testing.assert_allclose(b.weights, w[b.indices] / w.max(), rtol=1e-6)
    # Normalised by the least likely stored item (slot 4, not drawn here), not by the batch.
    assert 4 not in b.indices and b.weights.max() < 1.0


def test_beta_anneals_linearly_to_one():
    buf = filled_prioritized(4, beta0=0.4, beta_steps=10)
    rng = np.random.default_rng(0)
    assert buf.beta == pytest.approx(0.4)
    for _ in range(5):
        buf.sample(2, rng)
    assert buf.beta == pytest.approx(0.7)
    for _ in range(20):
        buf.sample(2, rng)
    assert buf.beta == 1.0
    # An explicit beta is used for that call only (here: weights are all 1 at beta 0).
    buf.update_priorities(np.arange(4), [0.1, 1.0, 2.0, 3.0])
    assert (buf.sample(8, rng, beta=0.0).weights == 1).all()


def test_new_transitions_enter_at_the_maximum_priority():
    buf = PrioritizedBuffer(10, OBS, ACT, alpha=1.0, eps=0.0)
    buf.add(*transitions(0, 2))
    np.testing.assert_array_equal(buf.priorities([0, 1]), [1.0, 1.0])
    buf.update_priorities([0, 1], [7.0, 0.25])
    assert buf.max_priority == 7.0
    buf.update_priorities([0], [0.5])  # the maximum so far is kept (Schaul et al.)
    slots = buf.add(*transitions(2, 3))
    np.testing.assert_array_equal(buf.priorities(slots), [7.0, 7.0, 7.0])


def test_demo_region_survives_many_agent_transitions():
    buf = PrioritizedBuffer(50, OBS, ACT, demo_capacity=10)
    demo_slots = buf.add(*transitions(10_000, 6), is_demo=True)
    np.testing.assert_array_equal(demo_slots, np.arange(6))
    for start in range(0, 5000, 250):
        buf.add(*transitions(start, 250))
    assert buf.num_demos == 6 and len(buf) == 6 + 40
    state = buf.state_dict()
    np.testing.assert_array_equal(state["obs"][:6, 0], 10_000 + np.arange(6))
    assert (state["is_demo"][:10]).all() and not state["is_demo"][10:].any()
    # The agent ring holds exactly the newest 40 agent transitions.
    assert set(state["obs"][10:, 0].astype(int)) == set(range(4960, 5000))


def test_demo_ring_wraps_within_its_region():
    buf = PrioritizedBuffer(20, OBS, ACT, demo_capacity=4)
    buf.add(*transitions(0, 5))
    buf.add(*transitions(100, 7), is_demo=True)
    state = buf.state_dict()
    np.testing.assert_array_equal(state["obs"][:4, 0], [104, 105, 106, 103])
    np.testing.assert_array_equal(state["obs"][4:9, 0], np.arange(5))
    assert buf.num_demos == 4 and len(buf) == 9


def test_demos_are_drawn_and_flagged():
    buf = PrioritizedBuffer(100, OBS, ACT, demo_capacity=10, demo_bonus=1.0, eps=1e-6)
    buf.add(*transitions(0, 60))
    buf.add(*transitions(1000, 5), is_demo=True)
    slots = np.concatenate([np.arange(5), 10 + np.arange(60)])
    buf.update_priorities(slots, np.full(65, 0.1))  # demos rank higher through the bonus
    b = buf.sample(40, np.random.default_rng(5))
    assert b.is_demo.any() and not b.is_demo.all()
    np.testing.assert_array_equal(b.is_demo, serials(b) >= 1000)
    np.testing.assert_array_equal(b.is_demo, b.indices < 10)
    # Demo priority: (|td| + bonus + eps) ** alpha.
    assert buf.priorities([0])[0] == pytest.approx((0.1 + 1.0 + 1e-6) ** 0.6)
    assert buf.priorities([10])[0] == pytest.approx((0.1 + 1e-6) ** 0.6)


def test_mixed_demo_and_agent_rows_in_one_add():
    buf = PrioritizedBuffer(20, OBS, ACT, demo_capacity=5)
    slots = buf.add(*transitions(0, 6), is_demo=[True, False, True, False, False, True])
    np.testing.assert_array_equal(slots, [0, 5, 1, 6, 7, 2])
    assert buf.num_demos == 3 and len(buf) == 6
    with pytest.raises(ValueError, match="demo_capacity"):
        PrioritizedBuffer(20, OBS, ACT).add(*transitions(0, 1), is_demo=True)


def test_all_zero_priorities_fall_back_to_uniform():
    buf = PrioritizedBuffer(30, OBS, ACT, demo_capacity=10, eps=0.0, demo_bonus=0.0)
    buf.add(*transitions(0, 3), is_demo=True)
    buf.add(*transitions(100, 5))
    stored = np.array([0, 1, 2, 10, 11, 12, 13, 14])
    buf.update_priorities(stored, np.zeros(8))
    b = buf.sample(4000, np.random.default_rng(0))
    assert set(b.indices) == set(stored)
    assert (b.weights == 1).all()
    counts = np.bincount(b.indices, minlength=30)[stored]
    assert counts.min() > 400  # 500 expected each


def test_zero_priorities_are_never_sampled():
    buf = filled_prioritized(16, eps=0.0)
    td = np.zeros(16)
    td[[3, 9]] = 1.0
    buf.update_priorities(np.arange(16), td)
    b = buf.sample(1000, np.random.default_rng(0))
    assert set(b.indices) == {3, 9}
    assert (b.weights == 1).all()  # equal priorities


def test_update_priorities_rejects_bad_input():
    buf = PrioritizedBuffer(20, OBS, ACT, demo_capacity=5)
    buf.add(*transitions(0, 3))
    with pytest.raises(ValueError, match="no transition"):
        buf.update_priorities([8], [1.0])  # empty agent slot
    with pytest.raises(ValueError, match="no transition"):
        buf.update_priorities([0], [1.0])  # empty demo slot
    with pytest.raises(ValueError, match="no transition"):
        buf.update_priorities([-1], [1.0])
    with pytest.raises(ValueError, match="finite"):
        buf.update_priorities([5], [np.nan])
    with pytest.raises(ValueError):
        buf.update_priorities([5, 6], [1.0])
    with pytest.raises(TypeError):
        buf.update_priorities([5.0], [1.0])
    np.testing.assert_array_equal(buf.priorities([5, 6, 7]), [1.0, 1.0, 1.0])
    full = filled_prioritized(4)
    with pytest.raises(ValueError, match="no transition"):
        full.update_priorities([4], [1.0])


def test_prioritized_sampling_is_deterministic_given_the_generator():
    def make():
        buf = filled_prioritized(32, demo_capacity=0)
        buf.update_priorities(np.arange(32), np.linspace(0, 3, 32))
        return buf

    a, b = make(), make()
    for seed in (0, 1):
        assert_batches_equal(
            a.sample(16, np.random.default_rng(seed)), b.sample(16, np.random.default_rng(seed))
        )


def test_prioritized_state_dict_round_trip_is_exact():
    def fill(buf):
        buf.add(*transitions(500, 3), is_demo=True)
        buf.add(*transitions(0, 45))  # wraps the 32-slot agent ring
        rng = np.random.default_rng(1)
        for _ in range(5):
            b = buf.sample(8, rng)
            buf.update_priorities(b.indices, rng.standard_normal(8))

    buf = PrioritizedBuffer(40, OBS, ACT, demo_capacity=8, beta_steps=100)
    fill(buf)
    fresh = PrioritizedBuffer(40, OBS, ACT, demo_capacity=8, beta_steps=100)
    fresh.load_state_dict(roundtrip_npz(buf.state_dict()))
    assert_states_equal(fresh.state_dict(), buf.state_dict())
    assert len(fresh) == len(buf) and fresh.num_demos == 3
    assert fresh.beta == buf.beta and fresh.max_priority == buf.max_priority
    for x in (buf, fresh):
        x.add(*transitions(900, 2))
        x.add(*transitions(950, 1), is_demo=True)
    assert_batches_equal(
        fresh.sample(20, np.random.default_rng(9)), buf.sample(20, np.random.default_rng(9))
    )
    assert_states_equal(fresh.state_dict(), buf.state_dict())


@pytest.mark.parametrize(("demos", "agents"), [(0, 0), (2, 0), (0, 3), (2, 3), (4, 0)])
def test_prioritized_round_trip_partial_fill(demos, agents):
    buf = PrioritizedBuffer(12, OBS, ACT, demo_capacity=4)
    if demos:
        buf.add(*transitions(100, demos), is_demo=True)
    if agents:
        buf.add(*transitions(0, agents))
    fresh = PrioritizedBuffer(12, OBS, ACT, demo_capacity=4)
    fresh.load_state_dict(roundtrip_npz(buf.state_dict()))
    assert_states_equal(fresh.state_dict(), buf.state_dict())
    np.testing.assert_array_equal(fresh.priorities(np.arange(12)), buf.priorities(np.arange(12)))


def test_prioritized_load_rejects_mismatches():
    buf = PrioritizedBuffer(12, OBS, ACT, demo_capacity=4)
    buf.add(*transitions(0, 3))
    good = buf.state_dict()
    for match, other in {
        "capacity": PrioritizedBuffer(13, OBS, ACT, demo_capacity=4),
        "demo_capacity": PrioritizedBuffer(12, OBS, ACT, demo_capacity=3),
        "alpha": PrioritizedBuffer(12, OBS, ACT, demo_capacity=4, alpha=0.5),
        "shape": PrioritizedBuffer(12, OBS, ACT + 1, demo_capacity=4),
    }.items():
        with pytest.raises(ValueError, match=match):
            other.load_state_dict(good)
    target = PrioritizedBuffer(12, OBS, ACT, demo_capacity=4)
    for bad in (
        dict(good, priority=good["priority"].astype(np.float32)),
        dict(good, priority=np.where(np.arange(7) == 5, np.nan, good["priority"])),
        dict(good, num_agent=np.array(2)),
        {k: v for k, v in good.items() if k != "priority"},
        dict(good, is_demo=np.ones(7, dtype=bool)),
    ):
        with pytest.raises(ValueError):
            target.load_state_dict(bad)
    assert len(target) == 0
    with pytest.raises(ValueError):
        ReplayBuffer(12, OBS, ACT).load_state_dict(good)


def test_constructor_validation():
    for kw in (
        dict(demo_capacity=10),
        dict(demo_capacity=-1),
        dict(alpha=-0.1),
        dict(beta0=1.5),
        dict(beta_steps=0),
        dict(eps=-1.0),
        dict(demo_bonus=np.inf),
    ):
        with pytest.raises(ValueError):
            PrioritizedBuffer(10, OBS, ACT, **kw)


def test_full_size_buffer():
    """The paper's sizes: 1e6 slots of 24-wide observations allocate lazily and work."""
    buf = PrioritizedBuffer(1_000_000, 24, 2, demo_capacity=1000)
    rng = np.random.default_rng(0)
    n = 5000
    buf.add(
        rng.random((n, 24)), rng.random((n, 2)), rng.random(n), rng.random((n, 24)), np.zeros(n)
    )
    buf.add(
        rng.random((10, 24)),
        rng.random((10, 2)),
        rng.random(10),
        rng.random((10, 24)),
        np.zeros(10),
        is_demo=True,
    )
    for _ in range(20):
        b = buf.sample(40, rng)
        assert ((b.indices < 10) | ((b.indices >= 1000) & (b.indices < 1000 + n))).all()
        buf.update_priorities(b.indices, rng.standard_normal(40))
    assert len(buf) == n + 10
