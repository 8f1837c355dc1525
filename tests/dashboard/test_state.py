"""The dashboard's state, its messages and its operator, without a server or a browser."""

from __future__ import annotations

import json

import pytest

from twinnav.dashboard import History, WebHuman, state_from_runtime
from twinnav.dashboard.protocol import MAX_MESSAGE_BYTES, MessageError, RateLimiter, parse_message
from twinnav.human.keys import KEYMAP
from twinnav.twin.modes import Mode


def _cycle(rt, history, n):
    for _ in range(n):
        assert rt.cycle() is None
        history.record(rt)
        rt.robot.advance(rt.settings.control_dt)
        rt.clock += rt.settings.control_dt


def test_state_is_plain_json_with_the_twin_the_scan_and_colours(still_runtime):
    rt = still_runtime("td3dt")
    history = History()
    empty = state_from_runtime(rt, history)  # before any cycle: no odometry yet
    assert empty["robot"] is None and empty["twin"] is None and empty["scan"] == []
    json.dumps(empty, allow_nan=False)

    _cycle(rt, history, 3)
    s = state_from_runtime(rt, history)
    json.dumps(s, allow_nan=False)  # no numpy, no inf/nan
    assert s["mode"] == "AUTONOMOUS" and s["driver"] == "agent" and s["estop"] is None
    assert s["arena"] == [20.0, 15.0] and s["goal"] == [17.5, 8.0]
    assert s["robot"]["x"] == pytest.approx(2.5) and s["robot"]["yaw"] == pytest.approx(0.0)
    assert 100 <= len(s["scan"]) <= 180  # finite returns of the 180 beams
    assert all(-0.01 <= x <= 20.01 and -0.01 <= y <= 15.01 for x, y in s["scan"])
    # test-close's circle 1.1 m ahead is mirrored and red; something far away is green
    near = [o for o in s["obstacles"] if o["kind"] == "circle" and abs(o["x"] - 4.2) < 0.2]
    assert near and near[0]["near"] is True
    assert any(not o["near"] for o in s["obstacles"])
    assert s["metrics"]["travel_steps"] == 3 and s["metrics"]["retrainings"] == 0
    assert s["metrics"]["min_clearance"] == pytest.approx(1.1, abs=0.05)
    assert s["retrain"] == {"active": False, "number": 0}
    assert s["trail"] and s["trail"][0] == [2.5, 7.5]
    assert s["human"] is None  # td3dt: no operator
    assert s["seq"] > empty["seq"]


def test_state_while_retraining_shows_the_virtual_robot_and_progress(still_runtime):
    rt = still_runtime("hitl")
    history = History()
    _cycle(rt, history, 2)
    rt.modes.to(Mode.HALTED, rt.clock, "test")
    for t in (Mode.RETRAINING, Mode.HUMAN):
        transition = rt.modes.to(t, rt.clock, "test")
        history.on_transition(transition)
    rt.human.notify({"mode": "RETRAINING", "human_enabled": True, "driver": "human"})
    circles, boxes, moving = rt.twin.obstacles()
    view = {"pose": (3.0, 7.0, 1.0), "episode": 4, "obstacles": circles + boxes + moving,
            "goal": rt.goal, "time": 0.5, "driver": "human"}  # fmt: skip
    rt.retrain_status = {"episodes": 3, "last_return": -12.5, "successes": 1, "updates": 40,
                         "seconds": 1.5, "last_outcome": "timeout",
                         "budget_used": 0.25}  # fmt: skip
    rt.human.teleop.press("f")
    s = state_from_runtime(rt, history, view)
    json.dumps(s, allow_nan=False)
    assert s["mode"] == "HUMAN" and s["driver"] == "human"
    assert s["twin"] == {"x": 3.0, "y": 7.0, "yaw": 1.0, "episode": 4, "retraining": True}
    assert s["robot"]["x"] == pytest.approx(2.5)  # the physical robot stays where it halted
    r = s["retrain"]
    assert r["active"] and r["number"] == 1 and r["episodes"] == 3 and r["successes"] == 1
    assert r["last_return"] == -12.5 and r["seconds"] is not None and r["seconds"] >= 0
    assert r["budget_used"] == 0.25  # the experience budget's share, for the progress bar
    assert s["human"]["web"] and s["human"]["enabled"] and s["human"]["engaged"]


def test_web_human_is_off_until_the_twin_allows_and_follows_the_nine_keys():
    human = WebHuman()
    assert human.realtime and not human.engaged
    assert human.teleop.press("f") is None  # disabled: refused
    assert human.command(0.0) is None
    seen = []
    remove = human.subscribe(seen.append)
    human.notify({"mode": "RETRAINING", "human_enabled": True, "pose": (1, 2, 3)})
    assert human.teleop.enabled and seen and human.status["pose"] == (1, 2, 3)
    assert human.teleop.press("l") is not None and human.engaged
    assert human.command(0.0) == (KEYMAP["l"].v, KEYMAP["l"].omega) == (0.0, 0.5)
    human.teleop.press("s")
    assert not human.engaged and human.command(0.0) is None
    human.notify({"mode": "AUTONOMOUS", "human_enabled": False})
    assert not human.teleop.enabled
    remove()
    human.notify({})
    assert len(seen) == 2
    assert human.human_steps == 1


@pytest.mark.parametrize(
    "data, words",
    [
        (b'{"type": "estop"}', "binary"),
        ("x" * (MAX_MESSAGE_BYTES + 1), "too large"),
        ("{not json", "not JSON"),
        ("[1, 2]", "JSON object"),
        ('{"key": "f"}', "'type' must be a string"),
        ('{"type": 3}', "'type' must be a string"),
        ('{"type": "launch"}', "unknown type"),
        ('{"type": "key"}', "'key' must be a string"),
        ('{"type": "key", "key": 5}', "'key' must be a string"),
        ('{"type": "key", "key": "x"}', "unknown key"),
        ('{"type": "key", "key": "ff"}', "unknown key"),
        ('{"type": "estop", "key": "f"}', "type 'key' only"),
        ('{"type": "estop", "token": 1}', "'token' must be a string"),
        ('{"type": "estop", "id": "1"}', "'id' must be an integer"),
        ('{"type": "estop", "extra": 1}', "unexpected field"),
    ],
)
def test_malformed_messages_are_refused_with_a_reason(data, words):
    with pytest.raises(MessageError, match=words):
        parse_message(data)


def test_good_messages_parse():
    assert parse_message('{"type": "key", "key": "F", "id": 7}').key == "f"
    c = parse_message('{"type": "estop", "token": "abc"}')
    assert (c.type, c.token, c.key) == ("estop", "abc", None)
    for letter in "fblrwazds":
        assert parse_message(json.dumps({"type": "key", "key": letter})).key == letter


def test_rate_limiter_allows_the_rate_and_drops_the_excess():
    lim = RateLimiter(rate=30, burst=30)
    allowed = sum(lim.allow(0.0) for _ in range(100))  # a burst at one instant
    assert allowed == 30 and lim.dropped == 70
    allowed = sum(lim.allow(1.0 + k / 1000) for k in range(1000))  # 1000 msgs/s for 1 s
    assert 30 <= allowed <= 62  # refilled: 30 tokens plus ~30/s
    assert lim.should_warn(2.0) and not lim.should_warn(2.5) and lim.should_warn(3.0)
    steady = RateLimiter(rate=30, burst=30)
    assert all(steady.allow(k * 0.1) for k in range(100))  # a held key: 10/s, never dropped


def _into_human_mode(rt):
    rt.modes.to(Mode.HALTED, rt.clock, "test")
    rt.modes.to(Mode.RETRAINING, rt.clock, "test")
    rt.modes.to(Mode.HUMAN, rt.clock, "operator may steer the twin")


def test_the_human_badge_shows_only_while_a_human_may_and_can_drive(still_runtime):
    from twinnav.human.operators import ScriptedHuman

    web = still_runtime("hitl")  # a WebHuman: a person at the page
    _into_human_mode(web)
    assert state_from_runtime(web)["badge"] == "RETRAINING"  # keys still off
    web.human.notify({"mode": "RETRAINING", "human_enabled": True, "driver": "agent"})
    s = state_from_runtime(web)
    assert s["mode"] == "HUMAN" and s["badge"] == "HUMAN"  # keys on: the person may drive
    web.human.notify({"mode": "RETRAINING", "human_enabled": False, "driver": "agent"})
    assert state_from_runtime(web)["badge"] == "RETRAINING"

    scripted = still_runtime("hitl", human=ScriptedHuman(20.0, 15.0, seed=0))
    _into_human_mode(scripted)
    scripted.human.notify({"mode": "RETRAINING", "human_enabled": True, "driver": "agent"})
    s = state_from_runtime(scripted)
    assert s["mode"] == "HUMAN" and s["badge"] == "RETRAINING"  # no human step taken
    scripted.human.teleop.take_over()
    assert state_from_runtime(scripted)["badge"] == "HUMAN"  # the operator steers now
    assert state_from_runtime(still_runtime("td3dt"))["badge"] == "AUTONOMOUS"


def test_the_outcome_and_summary_are_in_the_state_once_the_mission_is_over(still_runtime):
    rt = still_runtime("td3dt")
    history = History()
    _cycle(rt, history, 4)
    assert state_from_runtime(rt, history)["outcome"] is None
    rt.modes.to(Mode.DONE, rt.clock, "timeout")
    s = state_from_runtime(rt, history)
    json.dumps(s, allow_nan=False)
    o = s["outcome"]
    assert o["result"] == "timeout" and o["retrainings"] == 0 and o["human_steps"] == 0
    assert o["travel_time"] == pytest.approx(0.4) and o["mission_time"] == pytest.approx(0.4)
    assert o["min_clearance"] == pytest.approx(1.1, abs=0.05)
