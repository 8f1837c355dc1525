"""A run-log writer in its own process, for the tests that kill it or starve it of disk.

``python writer_child.py PATH loop``: logs cycles forever, printing the cycle index after each
cycle's messages are all in the file (every RunLog write is flushed to the OS), until killed.

``python writer_child.py PATH chunked``: the default (chunked, zstd) log, cycles forever; after
every 10th cycle it closes the chunk (``flush``) and prints that cycle's index: every cycle up
to it is then in the file.

``python writer_child.py PATH fsize LIMIT``: caps this process's file size at LIMIT bytes (the
kernel then fails writes with EFBIG, as a full disk fails them with ENOSPC), logs 200 cycles and
prints one JSON line: whether the log is still enabled, the error's errno, the counts.
"""

import json
import resource
import signal
import sys

import numpy as np

from twinnav.robots.base import Odometry, Scan
from twinnav.runlog import RunLog
from twinnav.sim.scenario import Box, Circle

BEAMS = 90
CYCLE = 0.1  # [s]
MESSAGES_PER_CYCLE = 7  # scan, odom, tf, cmd_vel, obstacles, mode, lookahead


def cycle(log: RunLog, i: int) -> None:
    """Cycle i: every value is a function of i, so a reader can check what it got."""
    stamp = 1.0 + i * CYCLE
    ranges = np.full(BEAMS, 2.0 + 0.01 * i)
    ranges[i % BEAMS] = np.inf
    angles = np.linspace(-np.pi, np.pi, BEAMS, endpoint=False)
    log.scan(Scan(stamp=stamp, angles=angles, ranges=ranges))
    log.odometry(Odometry(stamp=stamp, x=0.05 * i, y=0.0, yaw=0.01 * i, v=0.5, omega=0.1))
    log.command(0.5, 0.1, stamp)
    log.obstacles([Circle(3.0, 0.0, 0.5), Box(-2.0, 1.0, 1.0, 0.5, 0.2)], stamp)
    log.mode("AUTONOMOUS", stamp)
    log.path([(0.05 * i + 0.5, 0.0), (0.05 * i + 1.0, 0.0)], stamp)


def main() -> None:
    path, kind = sys.argv[1], sys.argv[2]
    if kind == "loop":
        with RunLog(path, chunk_size=None) as log:  # unchunked: every cycle in the file at once
            i = 0
            while True:
                cycle(log, i)
                print(i, flush=True)
                i += 1
    elif kind == "chunked":
        with RunLog(path) as log:
            i = 0
            while True:
                cycle(log, i)
                if i % 10 == 9:
                    log.flush()
                    print(i, flush=True)
                i += 1
    elif kind == "fsize":
        limit = int(sys.argv[3])
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # fail the write instead of killing us
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
        with RunLog(path, chunk_size=None) as log:
            for i in range(200):
                cycle(log, i)
        errno = getattr(log.error, "errno", None)
        print(json.dumps({"enabled": log.enabled, "errno": errno, "counts": dict(log.counts)}))
    else:
        raise SystemExit(f"unknown kind {kind!r}")


if __name__ == "__main__":
    main()
