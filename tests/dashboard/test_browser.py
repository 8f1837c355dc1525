"""The dashboard in a real headless Chromium, watching and steering a LIVE twin.

The twin: a hitl mission on a simulated Husky in test-close (ideal profile) with a WebHuman,
small retraining budgets and a 50 ms pause per control cycle so the page can follow. Set
``TWINNAV_SCREENSHOT=1`` to refresh docs/img/dashboard.png from the run.
"""

from __future__ import annotations

import contextlib
import math
import os
import shutil
import threading
import time
from pathlib import Path

import pytest

from twinnav.dashboard import Dashboard
from twinnav.dashboard.server import ESTOP_REASON

pytestmark = pytest.mark.usefixtures("server_extra")

SCREENSHOT = Path(__file__).resolve().parents[2] / "docs" / "img" / "dashboard.png"
RETRAINING_LABELS = {"RETRAINING", "HUMAN"}
AFTER_LABELS = {"AUTONOMOUS", "DONE"}


def _wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


@contextlib.contextmanager
def _collect(twin):
    """Every state the server publishes meanwhile (as a slow client would, some dropped)."""
    states: list[dict] = []
    stop = threading.Event()

    def run():
        version = twin.dashboard.mailbox.version
        while not stop.is_set():
            new, state = twin.dashboard.mailbox.wait(version, timeout=0.05)
            if new != version:
                version = new
                states.append(state)

    t = threading.Thread(target=run)
    t.start()
    try:
        yield states
    finally:
        stop.set()
        t.join()


def _human_steps(states):
    """Consecutive pairs of virtual-robot poses within one retraining episode a human drove."""
    for a, b in zip(states, states[1:], strict=False):
        ta, tb = a["twin"], b["twin"]
        if not (ta and tb and ta["retraining"] and tb["retraining"]):
            continue
        if ta["episode"] is None or ta["episode"] != tb["episode"]:
            continue  # a restart to the snapshot in between, or a progress-only status
        if b["driver"] == "human":
            yield ta, tb


def _frames(page) -> int:
    return int(page.inner_text("#frames"))


def _hold(page, key: str, seconds: float, then=None, at: float = 0.0) -> None:
    """Hold ``key`` on the page for ``seconds``; call ``then()`` ``at`` seconds in."""
    page.keyboard.down(key)
    try:
        if then is not None:
            time.sleep(at)
            then()
            time.sleep(max(0.0, seconds - at))
        else:
            time.sleep(seconds)
    finally:
        page.keyboard.up(key)


def test_the_page_follows_a_retraining_and_its_keys_drive_the_virtual_robot(
    page, live_twin, wait_for, tmp_path
):
    twin = live_twin()
    twin.start()
    page.goto(twin.url())
    seen: list[str] = []

    def label() -> str:
        text = page.inner_text("#mode")
        if not seen or seen[-1] != text:
            seen.append(text)
        return text

    # the canvas is redrawn from live states: the frame counter rises, the pixels change
    wait_for(lambda: _frames(page) >= 2, 15, what="first frames")
    first, shot = _frames(page), page.locator("#world").screenshot()
    wait_for(lambda: _frames(page) >= first + 5 and page.locator("#world").screenshot() != shot,
             15, what="the canvas to change")  # fmt: skip

    # the policy meets test-close's obstacle: a retraining, in which a human may drive
    wait_for(lambda: label() in RETRAINING_LABELS, 30, what="RETRAINING/HUMAN on the page")
    wait_for(lambda: twin.state()["human"]["enabled"], 10, what="human input enabled")
    page.wait_for_function("document.querySelector('#pad').className === 'pad'")

    with _collect(twin) as turning:  # l: turn left in place, counter-clockwise: yaw grows
        _hold(page, "l", 3.0)  # ~1.5 rad: away from the obstacle ahead
    pairs = list(_human_steps(turning))
    yaw = sum(_wrap(b["yaw"] - a["yaw"]) for a, b in pairs)
    moved = sum(math.hypot(b["x"] - a["x"], b["y"] - a["y"]) for a, b in pairs)
    # (a step or two of the agent's may lead in, before the first key arrived)
    assert len(pairs) >= 5 and yaw > 0.5 and moved < 0.2, (len(pairs), yaw, moved)

    def shoot():
        path = tmp_path / "dashboard.png"
        page.screenshot(path=str(path), full_page=True)
        if os.environ.get("TWINNAV_SCREENSHOT") == "1":
            SCREENSHOT.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, SCREENSHOT)

    with _collect(twin) as driving:  # f: forward, along the heading
        _hold(page, "f", 1.2, then=shoot, at=1.0)
    pairs = list(_human_steps(driving))
    ahead = sum((b["x"] - a["x"]) * math.cos(a["yaw"]) + (b["y"] - a["y"]) * math.sin(a["yaw"])
                for a, b in pairs)  # fmt: skip
    turned = sum(abs(_wrap(b["yaw"] - a["yaw"])) for a, b in pairs)
    # (the last l may still steer a step or two until the first f arrives)
    assert len(pairs) >= 3 and ahead > 0.15 and turned < 0.3, (len(pairs), ahead, turned)
    assert (tmp_path / "dashboard.png").stat().st_size > 10_000

    page.keyboard.press("s")  # hand back: the agent retrains on its own
    wait_for(lambda: not twin.human.engaged, 5, what="hand back")
    assert twin.human.human_steps >= 10

    # the retraining ends (validated or out of budget): AUTONOMOUS or DONE
    wait_for(lambda: label() in AFTER_LABELS, 45, what="AUTONOMOUS/DONE after the retraining")
    assert RETRAINING_LABELS & set(seen), seen
    assert twin.runtime.retrainings and twin.runtime.retrainings[0]["human_steps"] >= 10
    assert page.page_errors == []


def test_the_emergency_stop_on_the_page_halts_the_robot(page, live_twin, wait_for):
    twin = live_twin()
    sent: list[tuple[float, float]] = []
    send = twin.robot.send_velocity

    def spy(v, omega):
        sent.append((v, omega))
        send(v, omega)

    twin.robot.send_velocity = spy
    twin.start(open_gate=False)  # the twin waits before its first cycle
    page.goto(twin.url())
    wait_for(lambda: _frames(page) >= 1, 15, what="the first frame")
    assert page.inner_text("#mode") == "AUTONOMOUS"

    page.keyboard.press("f")  # keys are refused outside a retraining, and the page says so
    wait_for(lambda: "human input is off" in page.inner_text("#log"), 5, what="key refusal")
    assert not twin.human.engaged

    page.click("#estop")
    wait_for(lambda: twin.runtime.estopped == ESTOP_REASON, 5, what="runtime.estopped")
    page.wait_for_selector("#estop-banner", state="visible", timeout=5000)
    twin.gate.set()  # cycles run now, under the emergency stop
    wait_for(lambda: page.inner_text("#mode") == "HALTED", 10, what="HALTED on the page")
    steps = twin.dashboard.history.steps
    wait_for(lambda: twin.dashboard.history.steps >= steps + 5, 10, what="five more cycles")
    pose = twin.robot.truth()["pose"]
    time.sleep(0.3)
    assert twin.robot.truth()["pose"] == pose  # not moving
    assert sent == [] and twin.runtime.command == (0.0, 0.0)
    odom = twin.robot.latest_odometry()
    assert (odom.v, odom.omega) == (0.0, 0.0)
    assert twin.state()["mode"] == "HALTED" and twin.state()["estop"] == ESTOP_REASON
    assert twin.runtime.modes.reason == ESTOP_REASON

    page.click("#release")
    wait_for(lambda: twin.runtime.estopped is None, 5, what="release")
    wait_for(lambda: page.inner_text("#mode") != "HALTED", 10, what="leaving HALTED")
    page.wait_for_selector("#estop-banner", state="hidden", timeout=5000)
    assert page.page_errors == []


def test_the_browser_is_refused_without_the_token(page, still_runtime, wait_for):
    dash = Dashboard(still_runtime("hitl"), host="0.0.0.0", quiet=True)  # bind all, use loopback
    dash.start()
    try:
        base = f"http://127.0.0.1:{dash.port}/"
        assert page.goto(base).status == 403
        assert page.goto(base + "?token=wrong").status == 403
        assert page.goto(base + f"?token={dash.token}").status == 200
        wait_for(lambda: _frames(page) >= 1, 10, what="a frame with the right token")
        assert page.inner_text("#mode") == "AUTONOMOUS"
        probe = """async ([url, payload]) => await new Promise((done) => {
            const ws = new WebSocket(url);
            const got = {opened: false, code: null, replies: []};
            ws.onopen = () => { got.opened = true; if (payload) ws.send(payload); };
            ws.onmessage = (e) => {
                const m = JSON.parse(e.data);
                if (m.type !== "state") { got.replies.push(m); ws.close(); }
            };
            ws.onclose = (e) => { got.code = e.code; done(got); };
            setTimeout(() => done(got), 4000);
        })"""
        ws = f"ws://127.0.0.1:{dash.port}/ws"
        for url in (ws, ws + "?token=wrong"):
            got = page.evaluate(probe, [url, None])
            assert not got["opened"] and got["code"] == 1006, got  # the handshake got 403
        got = page.evaluate(probe, [ws + f"?token={dash.token}", "{oops"])
        assert got["opened"] and got["replies"][0]["type"] == "error", got
        assert "not JSON" in got["replies"][0]["message"]
        assert _frames(page) >= 1 and page.page_errors == []
    finally:
        dash.stop()


def test_the_outcome_stays_on_the_page_after_the_mission_ends(page, live_twin, wait_for):
    twin = live_twin()
    twin.start()
    page.goto(twin.url())
    wait_for(lambda: _frames(page) >= 2, 15, what="first frames")
    assert page.locator("#outcome").is_hidden()
    twin.close()  # the mission ends (a time-out), then the server stops
    wait_for(lambda: "mission over" in page.inner_text("#conn"), 10, what="the closed connection")
    time.sleep(1.5)  # the page would have said DISCONNECTED by now
    assert page.inner_text("#mode") == "DONE"
    text = page.inner_text("#outcome")
    assert page.locator("#outcome").is_visible()
    result = str(twin.result.outcome).upper()  # a time-out, or an earlier end of its own
    assert text.startswith(f"MISSION OVER: {result} ") and "retraining" in text, text
    assert "min clearance" in text and page.page_errors == []
