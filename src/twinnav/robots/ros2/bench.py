"""Scan-to-command latency of the ROS 2 link, between two processes on the loopback interface.

The calling process plays the robot (a ``RobotServer`` publishing stamped scans at ``rate_hz``, and
odometry at 50 Hz as a Husky does); a child process plays the twin (a ``Ros2Robot`` answering every
new scan at once with a ``TwistStamped`` whose stamp echoes the scan's). The robot side measures,
on its own clock, the time from taking the scan (just before converting and publishing it) to the
answering command arriving: conversion, serialization, two transports, both receive threads and the
handoffs between threads, all in Python.

Run: ``python -m twinnav.robots.ros2.bench [n] [beams] [rate_hz]``.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from twinnav.io import dumps_strict
from twinnav.robots.base import Odometry, Scan
from twinnav.robots.ros2.config import Ros2Config, domain_id_for_process, write_dds_config

_READY = "ready"
_WARMUP_SCANS = 10  # answers discarded while both sides settle
_ANSWER_IDLE_S = 5.0  # [s] the answering child exits after this long without a new scan
_DOMAIN_OFFSET = 53  # keeps the benchmark off the domain the caller's tests derive from its pid


def _answer(domain_id: int) -> None:
    """Child process: answer each new scan with a TwistStamped that echoes its stamp.

    Runs until its stdin closes (the parent is done) or no scan came for ``_ANSWER_IDLE_S``.
    """
    from twinnav.robots.ros2.link import Ros2Robot

    done = threading.Event()

    def watch_stdin() -> None:
        sys.stdin.read()
        done.set()

    threading.Thread(target=watch_stdin, daemon=True).start()
    config = Ros2Config(domain_id=domain_id, twist_stamped=True)
    with Ros2Robot(config) as robot:
        robot.wait_connected(10.0)
        print(_READY, flush=True)
        last = -math.inf
        idle_since = time.monotonic()
        while not done.is_set() and time.monotonic() - idle_since < _ANSWER_IDLE_S:
            scan = robot.wait_for_scan(0.1, newer_than=last)
            if scan is None:
                continue
            robot.send_velocity(0.2, 0.0, stamp=scan.stamp)
            last = scan.stamp
            idle_since = time.monotonic()


class _BenchBody:
    """A robot that is a fixed scan and a fixed pose; stamps are taken at the moment of asking."""

    def __init__(self, beams: int) -> None:
        self.angles = np.linspace(-math.pi, math.pi, beams, endpoint=False)
        rng = np.random.default_rng(0)
        self.ranges = rng.uniform(0.3, 10.0, beams)
        self.published = 0  # scans handed out

    def scan(self) -> Scan:
        self.published += 1
        return Scan(stamp=time.time(), angles=self.angles, ranges=self.ranges)

    def odometry(self) -> Odometry:
        return Odometry(stamp=time.time(), x=0.0, y=0.0, yaw=0.0, v=0.0, omega=0.0)

    def apply_velocity(self, v: float, omega: float) -> None:
        pass


def bench_latency(
    n: int = 300, beams: int = 360, rate_hz: float = 10.0, domain_id: int | None = None
) -> dict:
    """Measure scan-to-command latency over ``n`` scans of ``beams`` ranges at ``rate_hz`` [Hz].

    Returns ``latency_p50_ms``, ``latency_p99_ms``, ``latency_max_ms`` [ms], ``answered`` (commands
    matched to a scan), ``published`` (scans sent, warm-up included) and the inputs. Takes about
    ``(n + 10) / rate_hz`` seconds plus discovery. Sets ``CYCLONEDDS_URI`` to a loopback-only
    configuration for the duration of the call (domain ``domain_id``, default derived from the pid).
    """
    from twinnav.robots.ros2.link import RobotServer

    if domain_id is None:
        domain_id = domain_id_for_process(offset=_DOMAIN_OFFSET)
    latencies: list[float] = []
    lock = threading.Lock()
    body = _BenchBody(beams)

    def on_command(v: float, omega: float, stamp: float | None, now: float) -> None:
        if stamp is not None:
            with lock:
                latencies.append(now - stamp)

    with tempfile.TemporaryDirectory(prefix="twinnav-bench-") as tmp:
        uri = write_dds_config(Path(tmp) / "cyclonedds.xml")
        previous_uri = os.environ.get("CYCLONEDDS_URI")
        os.environ["CYCLONEDDS_URI"] = uri
        child = subprocess.Popen(
            [
                sys.executable,
                "-c",
                f"from twinnav.robots.ros2.bench import _answer; _answer({domain_id})",
            ],
            env=dict(os.environ),
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        config = Ros2Config(domain_id=domain_id, twist_stamped=True)
        server = RobotServer(
            config, body, scan_rate_hz=rate_hz, odom_rate_hz=50.0, on_command=on_command
        )
        try:
            if child.stdout.readline().strip() != _READY:
                raise RuntimeError("benchmark child did not start")
            if not server.wait_connected(10.0):
                raise RuntimeError("benchmark peers did not discover each other")
            server.start()
            deadline = time.monotonic() + (n + _WARMUP_SCANS) / rate_hz + 10.0
            while time.monotonic() < deadline:
                with lock:
                    if len(latencies) >= n + _WARMUP_SCANS:
                        break
                time.sleep(0.05)
        finally:
            server.close()
            child.stdin.close()
            try:
                child.wait(timeout=_ANSWER_IDLE_S + 5.0)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()
            if previous_uri is None:
                os.environ.pop("CYCLONEDDS_URI", None)
            else:
                os.environ["CYCLONEDDS_URI"] = previous_uri

    with lock:
        measured = np.asarray(latencies[_WARMUP_SCANS : _WARMUP_SCANS + n]) * 1e3  # [ms]
    if measured.size == 0:
        raise RuntimeError("no scan was answered")
    return {
        "latency_p50_ms": float(np.percentile(measured, 50)),
        "latency_p99_ms": float(np.percentile(measured, 99)),
        "latency_max_ms": float(measured.max()),
        "answered": int(measured.size),
        "published": body.published,
        "n": n,
        "beams": beams,
        "rate_hz": rate_hz,
    }


def report_text(report: dict) -> str:
    """The printed report: indented strict JSON (a NaN latency reads as null)."""
    return dumps_strict(report, indent=2)


if __name__ == "__main__":
    args = [float(a) for a in sys.argv[1:4]]
    keys = ("n", "beams", "rate_hz")
    options = {k: (int(a) if k != "rate_hz" else a) for k, a in zip(keys, args, strict=False)}
    print(report_text(bench_latency(**options)))
