"""The dashboard server without a browser: tokens, origins, malformed messages, rate limit."""

from __future__ import annotations

import contextlib
import json
import logging
import socket
import time
import urllib.error
import urllib.request

import pytest

from twinnav.dashboard import Dashboard
from twinnav.dashboard.logthrottle import ThrottledLog
from twinnav.dashboard.protocol import MAX_MESSAGE_BYTES
from twinnav.dashboard.server import ESTOP_REASON, MAX_CLIENTS, NEEDS_TOKEN, is_loopback
from twinnav.errors import UserError

pytestmark = pytest.mark.usefixtures("server_extra")

NO_PROXY = urllib.request.build_opener(urllib.request.ProxyHandler({}))


def _get(url: str, headers: dict | None = None) -> tuple[int, str]:
    try:
        with NO_PROXY.open(urllib.request.Request(url, headers=headers or {}), timeout=5) as r:
            return r.status, r.read().decode()
    except urllib.error.HTTPError as e:
        return e.code, e.read().decode()


def _ws(dash: Dashboard, token=..., **kw):
    from websockets.sync.client import connect

    t = dash.token if token is ... else token
    url = f"ws://127.0.0.1:{dash.port}/ws" + (f"?token={t}" if t is not None else "")
    return connect(url, proxy=None, open_timeout=5, **kw)


def _reply(conn, timeout: float = 3.0) -> dict:
    """The next message that is not a state."""
    deadline = time.monotonic() + timeout
    while True:
        msg = json.loads(conn.recv(timeout=max(0.01, deadline - time.monotonic())))
        if msg["type"] != "state":
            return msg


@pytest.fixture
def dash(still_runtime):
    d = Dashboard(still_runtime("hitl"), quiet=True)
    d.start()
    yield d
    d.stop()


@pytest.fixture
def open_dash(still_runtime):
    """Bound to every address: a token is generated and required."""
    d = Dashboard(still_runtime("hitl"), host="0.0.0.0", quiet=True)
    d.start()
    yield d
    d.stop()


def _closed_code(conn) -> int:
    """The close code the server sent, reading (and ignoring) any states before it."""
    from websockets.exceptions import ConnectionClosed

    with pytest.raises(ConnectionClosed) as closed:
        while True:
            conn.recv(timeout=3)
    return closed.value.rcvd.code


def test_loopback_serves_page_assets_and_state_without_the_token(dash):
    assert dash.token and len(dash.token) >= 24 and dash.port > 0
    assert dash.url == f"http://127.0.0.1:{dash.port}/?token={dash.token}"  # as Jupyter prints
    status, body = _get(dash.page_url(token=None))
    assert status == 200 and "EMERGENCY STOP" in body
    status, js = _get(f"http://127.0.0.1:{dash.port}/dashboard.js")
    assert status == 200 and "connect()" in js
    with _ws(dash, token=None) as conn:
        msg = json.loads(conn.recv(timeout=3))
        assert msg["type"] == "state" and msg["state"]["mode"] == "AUTONOMOUS"


def test_a_non_loopback_bind_generates_a_token_and_refuses_without_it(open_dash, capsys):
    d = open_dash
    assert d.token and len(d.token) >= 24 and not is_loopback("0.0.0.0")
    base = f"http://127.0.0.1:{d.port}/"
    assert _get(base)[0] == 403  # missing
    assert _get(base + "?token=wrong")[0] == 403
    assert _get(base + f"?token={d.token}")[0] == 200
    from websockets.exceptions import InvalidStatus

    for bad in (None, "wrong", d.token[:-1]):
        with pytest.raises(InvalidStatus) as e:
            _ws(d, token=bad)
        assert e.value.response.status_code == 403
    with _ws(d) as conn:
        assert json.loads(conn.recv(timeout=3))["type"] == "state"
        # the right token on the handshake, none on a control message: refused, kept open
        conn.send(json.dumps({"type": "release"}))
        assert _reply(conn)["message"] == NEEDS_TOKEN
        # a wrong one: policy violation, the connection is closed
        conn.send(json.dumps({"type": "release", "token": "wrong"}))
        assert "token" in _reply(conn)["message"]
        assert _closed_code(conn) == 1008
    with _ws(d) as conn:
        conn.send(json.dumps({"type": "release", "token": d.token}))
        assert _reply(conn) == {"type": "ok", "action": "release"}


def test_the_generated_token_is_printed_at_start(still_runtime, capsys):
    d = Dashboard(still_runtime("hitl"), host="0.0.0.0")
    try:
        url = d.start()
    finally:
        d.stop()
    assert d.token in capsys.readouterr().err and url.endswith(f"?token={d.token}")


def test_other_origins_and_hosts_are_refused_on_loopback(dash):
    from websockets.exceptions import InvalidStatus

    with pytest.raises(InvalidStatus):
        _ws(dash, origin="http://evil.example")  # cross-site WebSocket hijacking
    with _ws(dash, origin=f"http://127.0.0.1:{dash.port}") as conn:  # our own page's origin
        assert json.loads(conn.recv(timeout=3))["type"] == "state"
    assert _get(dash.page_url(), {"Host": f"evil.example:{dash.port}"})[0] == 403  # rebinding
    assert _get(dash.page_url(), {"Host": f"localhost:{dash.port}"})[0] == 200


def test_malformed_messages_get_an_error_and_the_server_keeps_working(dash):
    rt = dash.runtime
    with _ws(dash) as conn:
        for bad in ["not json", "[]", '{"type": 1}', '{"type": "fly"}',
                    '{"type": "key", "key": "q"}', '{"type": "key", "key": ["f"]}',
                    json.dumps({"type": "key", "key": "f", "pad": "x" * MAX_MESSAGE_BYTES}),
                    b"\x00\x01binary"]:  # fmt: skip
            conn.send(bad)
            reply = _reply(conn)
            assert reply["type"] == "error" and reply["message"], bad
        # a well-formed key outside a retraining: refused, and the page is told why
        conn.send(json.dumps({"type": "key", "key": "f", "id": 3, "token": dash.token}))
        reply = _reply(conn)
        assert (
            reply["type"] == "error"
            and reply["id"] == 3
            and "human input is off" in (reply["message"])
        )
        conn.send(json.dumps({"type": "take_over", "token": dash.token}))
        assert _reply(conn)["type"] == "error"
        # still alive: the emergency stop works at once
        conn.send(json.dumps({"type": "estop", "id": 4}))
        assert _reply(conn) == {"type": "ok", "action": "estop", "id": 4}
        assert rt.estopped == ESTOP_REASON and rt.command == (0.0, 0.0)
        state = json.loads(conn.recv(timeout=3))
        assert state["type"] == "state" and state["state"]["estop"] == ESTOP_REASON
        conn.send(json.dumps({"type": "release", "token": dash.token}))
        assert _reply(conn)["action"] == "release" and rt.estopped is None


def test_control_messages_are_rate_limited_but_the_emergency_stop_never(dash):
    with _ws(dash) as conn:
        for _ in range(120):
            conn.send(json.dumps({"type": "hand_back", "token": dash.token}))
        conn.send(json.dumps({"type": "estop"}))
        replies = []
        while True:
            r = _reply(conn)
            replies.append(r)
            if r.get("action") == "estop":
                break
        oks = sum(r["type"] == "ok" for r in replies[:-1])
        warnings = [r for r in replies if r["type"] == "warning"]
        assert 30 <= oks <= 40  # the burst, plus what refilled while they arrived
        assert len(warnings) == 1 and "rate limit" in warnings[0]["message"]
        assert replies[-1]["type"] == "ok" and dash.runtime.estopped == ESTOP_REASON


def test_publish_with_no_client_and_a_failing_state_build_never_reach_the_twin(dash, monkeypatch):
    rt = dash.runtime
    for k in range(1000):  # nobody is connected: the mailbox keeps one
        dash.publish({"seq": k})
    assert dash.mailbox.latest()[1] == {"seq": 999}

    def broken(*a, **kw):
        raise RuntimeError("display bug")

    monkeypatch.setattr("twinnav.dashboard.server.state_from_runtime", broken)
    rt.on_cycle(rt, None)  # the dashboard's hook: logs, does not raise
    dash.refresh(force=True)
    assert dash._build_errors >= 1


def test_stop_unhooks_from_the_runtime(still_runtime):
    rt = still_runtime("hitl")

    def mine(runtime, verdict):
        return None

    rt.on_cycle = mine
    with Dashboard(rt, quiet=True) as d:
        assert rt.on_cycle is not mine
        port = d.port
    assert rt.on_cycle is mine and rt.on_retrain_status is None
    with pytest.raises(OSError):
        NO_PROXY.open(f"http://127.0.0.1:{port}/", timeout=2)


def test_pace_makes_a_simulated_mission_keep_the_wall_clock(still_runtime):
    from twinnav.dashboard import pace

    rt = still_runtime("td3dt")
    calls = []
    rt.on_cycle = lambda runtime, verdict: calls.append(verdict)
    pace(rt, speed=2.0)  # 0.05 s of wall time per 0.1 s cycle
    t = time.perf_counter()
    for _ in range(6):
        rt.cycle()
        rt.on_cycle(rt, None)
    assert time.perf_counter() - t >= 0.2 and len(calls) == 6
    with pytest.raises(ValueError):
        pace(rt, speed=0)


def test_on_loopback_release_take_over_and_keys_need_the_token_but_the_estop_does_not(dash):
    rt = dash.runtime
    with _ws(dash, token=None) as conn:  # a page opened without the token: view and estop
        conn.send(json.dumps({"type": "estop", "id": 1}))
        assert _reply(conn) == {"type": "ok", "action": "estop", "id": 1}
        assert rt.estopped == ESTOP_REASON
        for ctl in ({"type": "release"}, {"type": "take_over"}, {"type": "hand_back"},
                    {"type": "key", "key": "w"}):  # fmt: skip
            conn.send(json.dumps({**ctl, "id": 2}))
            reply = _reply(conn)
            assert reply == {
                "type": "error",
                "action": ctl["type"],
                "message": NEEDS_TOKEN,
                "id": 2,
            }
        assert rt.estopped == ESTOP_REASON  # still stopped: the release was refused
        conn.send(json.dumps({"type": "release", "token": dash.token}))
        assert _reply(conn) == {"type": "ok", "action": "release"}
        assert rt.estopped is None
        conn.send(json.dumps({"type": "key", "key": "w", "token": dash.token[:-1]}))
        assert "wrong token" in _reply(conn)["message"]
        assert _closed_code(conn) == 1008


def test_the_token_can_be_given_and_opted_out_of_on_loopback_only(still_runtime, capsys):
    d = Dashboard(still_runtime("hitl"), token="s3cret-token")
    try:
        url = d.start()
        assert url == f"http://127.0.0.1:{d.port}/?token=s3cret-token"
        assert url in capsys.readouterr().err
    finally:
        d.stop()
    with Dashboard(still_runtime("hitl"), require_token=False, quiet=True) as trusted:
        assert trusted.token is None and trusted.url == f"http://127.0.0.1:{trusted.port}/"
        trusted.runtime.emergency_stop("test")
        with _ws(trusted, token=None) as conn:
            conn.send(json.dumps({"type": "release"}))
            assert _reply(conn) == {"type": "ok", "action": "release"}
    rt = still_runtime("hitl")
    for kwargs, words in [
        ({"host": "0.0.0.0", "require_token": False}, "--no-token only with a loopback"),
        ({"token": "x", "require_token": False}, "--token and --no-token"),
        ({"token": ""}, "--token must be a non-empty"),
        ({"port": -1}, "--port must be an integer in 0..65535"),
        ({"port": 70000}, "--port must be an integer in 0..65535"),
    ]:
        with pytest.raises(UserError, match=words):
            Dashboard(rt, quiet=True, **kwargs)


def test_a_port_in_use_is_one_clear_user_error(still_runtime):
    taken = socket.socket()
    taken.bind(("127.0.0.1", 0))
    taken.listen()
    port = taken.getsockname()[1]
    try:
        rt = still_runtime("hitl")
        before = rt.on_cycle
        d = Dashboard(rt, port=port, quiet=True)
        with pytest.raises(UserError) as e:
            d.start()
        assert f"--port {port}: already in use" in str(e.value) and "\n" not in str(e.value)
        assert rt.on_cycle is before  # refused before hooking into the runtime
    finally:
        taken.close()


def test_the_ninth_page_is_accepted_then_closed_with_1013(dash):
    with contextlib.ExitStack() as pages:
        conns = [pages.enter_context(_ws(dash, token=None)) for _ in range(MAX_CLIENTS)]
        for conn in conns:
            assert json.loads(conn.recv(timeout=3))["type"] == "state"
        with _ws(dash, token=None) as ninth:  # the handshake succeeds ...
            assert _closed_code(ninth) == 1013  # ... and the page learns why it is closed
        conns[-1].close()
        deadline = time.monotonic() + 3
        while len(dash._client_events) >= MAX_CLIENTS and time.monotonic() < deadline:
            time.sleep(0.01)
        with _ws(dash, token=None) as again:  # a place is free again
            assert json.loads(again.recv(timeout=3))["type"] == "state"


def test_an_estop_flood_logs_one_line(dash, caplog):
    caplog.set_level(logging.WARNING, logger="twinnav.dashboard.server")
    with _ws(dash, token=None) as conn:
        for k in range(200):
            conn.send(json.dumps({"type": "estop", "id": k}))
        while _reply(conn).get("id") != 199:
            pass
    lines = [r for r in caplog.records if "EMERGENCY STOP" in r.getMessage()]
    assert len(lines) == 1 and dash.log.counts["estop"] == 200


def test_throttled_log_says_how_many_lines_it_left_out(caplog):
    caplog.set_level(logging.WARNING, logger="test.throttle")
    throttled = ThrottledLog(logging.getLogger("test.throttle"), interval_s=3600)
    written = [throttled.warning("k", "same %s", "thing") for _ in range(50)]
    assert written == [True] + [False] * 49
    assert throttled.warning("other", "another kind")  # kinds are limited apart
    throttled.interval_s = 0.0  # the interval has passed
    assert throttled.warning("k", "same %s", "thing")
    messages = [r.getMessage() for r in caplog.records]
    assert messages[0] == "same thing" and messages[1] == "another kind"
    assert messages[2].startswith("same thing (and 49 more like it in the last")


def test_websocket_replies_are_strict_json_even_for_a_nan_from_the_page(dash):
    def refuse(name):
        raise ValueError(name)

    with _ws(dash) as conn:  # Python's json reads NaN from a page; the reply must not echo it
        conn.send('{"type": "estop", "id": NaN}')
        deadline = time.monotonic() + 3
        while True:
            msg = json.loads(conn.recv(timeout=3), parse_constant=refuse)
            if msg["type"] != "state" or time.monotonic() > deadline:
                break
    assert msg["type"] in ("ok", "error") and msg.get("id") is None
