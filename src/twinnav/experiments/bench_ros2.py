"""``twinnav bench ros2``: scan-to-command latency across two processes over DDS on loopback.

A robot process publishes 360-beam LaserScans at 10 Hz; the other process answers each with a
cmd_vel the moment it arrives; the robot side times publish to command received. Loopback-only
Cyclone configuration, a domain id of its own. See :mod:`twinnav.robots.ros2.bench`.
"""

from __future__ import annotations

import importlib.util

from twinnav.errors import UserError
from twinnav.io import write_json
from twinnav.outputs import check_output_file


def main(args) -> int:
    check_output_file(args.json, "--json")  # before the measurement, not after it
    if importlib.util.find_spec("cyclonedds") is None:
        raise UserError("bench ros2 needs Cyclone DDS: pip install 'twinnav[ros2]'")
    from twinnav.robots.ros2.bench import bench_latency  # the ros2 extra

    out = bench_latency(n=100 if args.quick else 300, beams=360, rate_hz=10)
    print(
        f"scan-to-command latency over DDS on loopback, 360 beams at 10 Hz: p50 "
        f"{out['latency_p50_ms']:.2f} ms, p99 {out['latency_p99_ms']:.2f} ms (target p99 10 ms)"
    )
    if args.json:
        write_json(args.json, out)
    return 0
