"""The JSON a user or a strict reader sees holds no NaN or infinity: they are written as null."""

from __future__ import annotations

import json
import math

import pytest

from twinnav.robots.robot_sim import event_line
from twinnav.robots.ros2.bench import report_text
from twinnav.runlog.markers import event_json


def strict_loads(text: str):
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")

    return json.loads(text, parse_constant=refuse)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_mcap_event_payloads_are_strict(bad):
    data = strict_loads(event_json({"mode": "td3", "clearance": bad, "reason": "x"}))
    assert data == {"mode": "td3", "clearance": None, "reason": "x"}


def test_robot_sim_json_lines_are_strict_one_line_each():
    record = {"event": "status", "clearance": math.inf, "pose": [1.0, math.nan, 0.0]}
    line = event_line(record, True)
    assert "\n" not in line
    assert strict_loads(line) == {"event": "status", "clearance": None, "pose": [1.0, None, 0.0]}


def test_ros2_bench_report_is_strict():
    text = report_text({"p50_ms": math.nan, "p99_ms": math.inf, "n": 2})
    assert strict_loads(text) == {"p50_ms": None, "p99_ms": None, "n": 2}
