"""Transitions that carry their own serial number, shared by the buffer and sampler tests.

The serial stands in ``obs[:, 0]`` and ``reward``, so a sampled row says which transition it is.
"""

from __future__ import annotations

import numpy as np

from twinnav.agent.buffers import Batch

OBS, ACT = 3, 2


def transitions(start: int, n: int, done: float = 0.0) -> tuple[np.ndarray, ...]:
    """``n`` transitions numbered ``start, start + 1, ...`` (the number is in obs and reward)."""
    serial = np.arange(start, start + n, dtype=np.float32)
    obs = np.repeat(serial[:, None], OBS, axis=1)
    obs[:, 1] = 0.5
    action = np.stack([serial * 0.1, -serial], axis=1)
    return obs, action, serial, obs + 1000.0, np.full(n, done, dtype=np.float32)


def serials(batch: Batch) -> np.ndarray:
    return batch.obs[:, 0].astype(int)


def assert_batches_equal(a: Batch, b: Batch) -> None:
    for name, x, y in zip(Batch._fields, a, b, strict=True):
        np.testing.assert_array_equal(x, y, err_msg=name)
