"""The mixed sampler: one batch, a fixed fraction from each buffer, demonstrations on request.

Transitions carry their own serial number in ``obs[:, 0]`` (and ``reward``), so a sampled row
says which transition it is.
"""

from __future__ import annotations

import copy

import numpy as np
import pytest

from twinnav.agent.buffers import Batch, MixedSampler, PrioritizedBuffer, ReplayBuffer

from .helpers import ACT, OBS, assert_batches_equal, serials, transitions

# --- MixedSampler ------------------------------------------------------------------------


def mixed(fraction=0.5) -> MixedSampler:
    replay = ReplayBuffer(100, OBS, ACT)
    priority = PrioritizedBuffer(100, OBS, ACT)
    replay.add(*transitions(0, 50))
    priority.add(*transitions(1000, 50))
    return MixedSampler(replay, priority, fraction)


@pytest.mark.parametrize(("fraction", "n_priority"), [(0.5, 20), (0.3, 12), (0.0, 0), (1.0, 40)])
def test_mixed_sampler_proportions(fraction, n_priority):
    b = mixed(fraction).sample(40, np.random.default_rng(0))
    assert b.obs.shape == (40, OBS) and b.from_priority.sum() == n_priority
    from_p = b.from_priority
    assert (serials(b)[from_p] >= 1000).all() and (serials(b)[~from_p] < 1000).all()
    assert (b.indices[~from_p] == -1).all() and (b.indices[from_p] >= 0).all()
    assert (b.weights[~from_p] == 1).all()
    for name in Batch._fields:
        assert getattr(b, name).shape[0] == 40


def test_mixed_sampler_uses_the_other_buffer_when_one_is_empty():
    rng = np.random.default_rng(0)
    only_replay = MixedSampler(ReplayBuffer(10, OBS, ACT), PrioritizedBuffer(10, OBS, ACT))
    with pytest.raises(ValueError, match="empty"):
        only_replay.sample(4, rng)
    only_replay.replay.add(*transitions(0, 5))
    assert not only_replay.sample(8, rng).from_priority.any()
    only_priority = MixedSampler(ReplayBuffer(10, OBS, ACT), PrioritizedBuffer(10, OBS, ACT))
    only_priority.priority.add(*transitions(0, 5))
    assert only_priority.sample(8, rng).from_priority.all()


def test_mixed_sampler_forwards_only_priority_rows():
    sampler = mixed(0.5)
    b = sampler.sample(40, np.random.default_rng(0))
    before = sampler.priority.priorities(np.arange(50))
    td = np.where(b.from_priority, 3.0, np.nan)  # replay rows' errors must not be forwarded
    sampler.update_priorities(b, td)
    after = sampler.priority.priorities(np.arange(50))
    touched = np.unique(b.indices[b.from_priority])
    np.testing.assert_allclose(after[touched], (3.0 + 1e-6) ** 0.6)
    untouched = np.setdiff1d(np.arange(50), touched)
    np.testing.assert_array_equal(after[untouched], before[untouched])
    with pytest.raises(ValueError):
        sampler.update_priorities(b, td[:3])


def test_mixed_sampler_is_deterministic_given_the_generator():
    a, b = mixed(0.5), mixed(0.5)
    assert_batches_equal(
        a.sample(40, np.random.default_rng(4)), b.sample(40, np.random.default_rng(4))
    )
    with pytest.raises(ValueError):
        MixedSampler(a.replay, a.priority, 1.5)


def test_mixed_sampler_demo_fraction_puts_demonstrations_in_every_batch():
    replay = ReplayBuffer(100, OBS, ACT)
    priority = PrioritizedBuffer(1100, OBS, ACT, demo_capacity=100)
    replay.add(*transitions(0, 50))
    priority.add(*transitions(1000, 1000))  # the demos' priority share is tiny ...
    sampler = MixedSampler(replay, priority, 0.5)
    rng = np.random.default_rng(3)
    assert sampler.sample(40, rng, demo_fraction=0.25).is_demo.sum() == 0  # ... none stored yet
    priority.add(*transitions(5000, 3), is_demo=True)
    for _ in range(20):
        b = sampler.sample(40, rng, demo_fraction=0.25)
        # the last 10 rows are demonstrations; the prioritized rows may hold more
        assert b.obs.shape == (40, OBS) and b.is_demo[-10:].all() and b.is_demo.sum() >= 10
        assert set(serials(b)[b.is_demo]) <= {5000, 5001, 5002}
        assert (b.weights[b.is_demo] == 1).all() and b.from_priority[b.is_demo].all()
        assert (b.indices[b.is_demo] < 100).all()  # slots of the protected region
    sampler.update_priorities(b, np.full(40, 2.0))  # demo slots take their TD errors too
    assert (priority.priorities(np.unique(b.indices[b.is_demo])) > 1.0).all()
    with pytest.raises(ValueError, match="demo_fraction"):
        sampler.sample(40, rng, demo_fraction=1.0)
    with pytest.raises(ValueError, match="none stored"):
        PrioritizedBuffer(10, OBS, ACT, demo_capacity=2).sample_demos(4, rng)


def test_a_deep_copied_prioritized_buffer_samples_what_is_added_to_it():

    buf = PrioritizedBuffer(64, OBS, ACT)
    buf.add(*transitions(0, 8))
    twin = copy.deepcopy(buf)  # e.g. a halt captured to be retrained twice
    twin.add(*transitions(100, 40))
    rng = np.random.default_rng(0)
    seen = set()
    for _ in range(20):
        b = twin.sample(16, rng)
        assert np.isfinite(b.weights).all() and (b.weights > 0).all()
        seen |= set(serials(b))
    assert len(seen & set(range(100, 140))) > 20  # the rows added to the copy are drawn
    twin.update_priorities(b.indices, np.full(16, 5.0))
    assert twin.priorities(b.indices).min() > 1.0 and buf.priorities(b.indices).max() <= 1.0
    assert len(buf) == 8  # the original is untouched
