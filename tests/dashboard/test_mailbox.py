"""The one-slot mailbox between the twin's thread and the displays: drops frames, never grows."""

from __future__ import annotations

import gc
import threading
import time
import tracemalloc

from twinnav.dashboard.mailbox import Mailbox


def test_empty_then_newest_only():
    box = Mailbox()
    assert box.latest() == (0, None)
    assert box.update(lambda s: s + 1) is None  # nothing to amend yet
    for k in range(1, 6):
        assert box.put(k) == k
    assert box.latest() == (5, 5)
    assert box.overwritten == 4  # items 1..4 were never taken


def test_a_slow_reader_misses_frames_and_sees_only_the_newest():
    box = Mailbox()
    box.put("a")
    assert box.latest() == (1, "a")
    for k in range(1000):
        box.put(k)
    version, item = box.latest()
    assert (version, item) == (1001, 999)
    assert version - 1 - 1 == 999  # frames that passed the reader by
    assert box.overwritten == 999


def test_memory_does_not_grow_with_puts():
    box = Mailbox()
    payload = {"scan": list(range(360))}
    for _ in range(100):
        box.put(dict(payload))
    gc.collect()
    tracemalloc.start()
    before = tracemalloc.take_snapshot()
    for _ in range(20_000):
        box.put(dict(payload))
    gc.collect()
    after = tracemalloc.take_snapshot()
    tracemalloc.stop()
    grown = sum(s.size_diff for s in after.compare_to(before, "filename"))
    assert grown < 64 * 1024, f"the mailbox grew by {grown} bytes over 20000 puts"


def test_put_never_waits_for_a_reader_and_readers_see_increasing_versions():
    box = Mailbox()
    seen: list[int] = []
    stop = threading.Event()

    def slow_reader():
        version = 0
        while not stop.is_set():
            version, _ = box.wait(version, timeout=0.05)
            if version:
                seen.append(version)
            time.sleep(0.01)  # a reader much slower than the producer

    reader = threading.Thread(target=slow_reader)
    reader.start()
    for k in range(20_000):
        box.put(k)
    time.sleep(0.05)
    stop.set()
    reader.join()
    assert seen == sorted(seen) and seen[-1] == 20_000  # the reader ends on the newest
    # It saw a small fraction, the rest was dropped: the producer was not paced by the reader
    # (no wall-clock bound, which a loaded machine would break).
    assert len(set(seen)) < 20_000 // 10


def test_wait_times_out_and_update_amends_the_newest():
    box = Mailbox()
    t = time.perf_counter()
    assert box.wait(0, timeout=0.05) == (0, None)
    assert time.perf_counter() - t >= 0.04
    box.put({"estop": None, "n": 1})
    assert box.update(lambda s: {**s, "estop": "stop"}) == 2
    assert box.latest() == (2, {"estop": "stop", "n": 1})


def test_wakers_are_called_after_each_put_and_can_be_removed():
    box = Mailbox()
    calls = []
    remove = box.add_waker(lambda: calls.append(box.version))
    box.put(1)
    box.put(2)
    remove()
    box.put(3)
    assert calls == [1, 2]
