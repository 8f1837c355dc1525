"""The live twin dashboard: a small Starlette app served by uvicorn on a background thread::

    dash = Dashboard(runtime)            # 127.0.0.1, a free port, a random control token
    url = dash.start()                   # hooks in, prints and returns http://...:PORT/?token=...
    runtime.run()                        # the page follows the mission live
    dash.stop()

Data flows one way, and the twin never waits for a display. On the twin's thread the dashboard
builds a state dict (:func:`~twinnav.dashboard.state.state_from_runtime`) each control cycle,
on every mode change, on each retraining status and each human step, and drops it into a
one-slot :class:`~twinnav.dashboard.mailbox.Mailbox`. Each WebSocket client has a task on the
server's event loop that sends the newest state when there is a new one, at most once per
control period; a slow client misses frames, nothing queues up. A failing state build is logged
and skipped, never raised into the control loop.

The page sends controls back (see :mod:`twinnav.dashboard.protocol`): the nine teleop keys, take
over, hand back, EMERGENCY STOP and release. Keys go to the runtime's
:class:`~twinnav.dashboard.web_human.WebHuman` and are refused unless a retraining allows a
human. The emergency stop calls ``runtime.emergency_stop`` at once, from the server's thread.

Security. The server binds 127.0.0.1 unless told otherwise. There is always a control token
(given, or one from :func:`secrets.token_urlsafe`, printed in the URL as Jupyter does) unless
``require_token=False`` opts out, which only a loopback bind allows. Release, take over, hand
back and keys must carry it (``"token"``): a missing one gets an error reply, a wrong one an
error and a close with code 1008 (policy violation). The EMERGENCY STOP needs no token: anyone
who can open the page may stop the robot. On loopback the page and the live view need no token;
on any other address the page (``/?token=``) and the WebSocket handshake (``/ws?token=``) need it
too (403 without). On loopback the Host header must name a loopback address (no DNS rebinding); a
browser's WebSocket must come from this page's own origin (no cross-site WebSocket hijacking).
Controls are rate-limited per connection, repeated log lines are rate-limited
(:mod:`~twinnav.dashboard.logthrottle`), the page forbids framing. A ninth page is accepted and
closed at once with code 1013 (try again later), so that the page can say why.
"""

from __future__ import annotations

import asyncio
import errno
import ipaddress
import logging
import math
import secrets
import socket
import sys
import threading
import time
from importlib import resources
from urllib.parse import urlsplit

from twinnav.dashboard.logthrottle import ThrottledLog
from twinnav.dashboard.mailbox import Mailbox
from twinnav.dashboard.protocol import (
    CONTROL_BURST,
    CONTROL_RATE,
    UNLIMITED_TYPES,
    MessageError,
    RateLimiter,
    parse_message,
)
from twinnav.dashboard.state import RETRAINING_MODES, History, state_from_runtime
from twinnav.dashboard.web_human import WebHuman
from twinnav.errors import UserError
from twinnav.io import dumps_strict
from twinnav.twin.modes import Transition

log = logging.getLogger(__name__)

ESTOP_REASON = "emergency stop (dashboard)"
MAX_CLIENTS = 8  # concurrent pages; more are refused (1013, try again later)
WS_MAX_FRAME = 64 * 1024  # [bytes] frames above this close the connection (1009) in uvicorn;
# between MAX_MESSAGE_BYTES and this, a frame gets an error reply
POLICY_VIOLATION = 1008  # WebSocket close code: wrong or missing token
TRY_AGAIN_LATER = 1013  # WebSocket close code: MAX_CLIENTS pages are open already
NEEDS_TOKEN = ("this control needs the token: open the URL with ?token= that the twin printed "
               "(the emergency stop works without)")  # fmt: skip
START_TIMEOUT = 10.0  # [s] for uvicorn to come up
STOP_TIMEOUT = 5.0  # [s] for it to go down
FLUSH_TIMEOUT = 1.0  # [s] at most, for the pages to get the last state before the server stops
LOOPBACK_NAMES = {"localhost", "127.0.0.1", "::1"}
STATIC_FILES = {"/dashboard.js": "text/javascript", "/dashboard.css": "text/css"}
SECURITY_HEADERS = {
    "Content-Security-Policy": (
        "default-src 'none'; script-src 'self'; style-src 'self'; img-src 'self' data:; "
        "connect-src 'self'; base-uri 'none'; form-action 'none'; frame-ancestors 'none'"
    ),
    "X-Frame-Options": "DENY",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "no-referrer",  # the token is in the URL: never pass it on
    "Cache-Control": "no-store",
}


def is_loopback(host: str) -> bool:
    """True for 127.0.0.0/8, ::1 and ``localhost``."""
    if host.strip("[]").lower() in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


class Dashboard:
    """The web view of one :class:`~twinnav.twin.runtime.TwinRuntime`; also a context manager.

    ``host``/``port``: where to listen (port 0: a free one, see :attr:`port` after start).
    ``token``: required for every control but the emergency stop (and, off loopback, for the
    page); generated when none is given. ``require_token=False``: no token at all (loopback
    only: a trusted machine). ``human``: where the page's keys go (default: the runtime's human
    if a WebHuman).
    ``send_period`` [s]: the shortest time between two states sent to one client (default:
    the control period). ``quiet``: do not print the URL at start.
    """

    def __init__(self, runtime, host: str = "127.0.0.1", port: int = 0,
                 token: str | None = None, *, require_token: bool = True,
                 human: WebHuman | None = None,
                 send_period: float | None = None, control_rate: float = CONTROL_RATE,
                 quiet: bool = False):  # fmt: skip
        self.runtime = runtime
        self.host = host
        self.port = _check_port(port)
        self.token = _choose_token(host, token, require_token)
        if human is None and isinstance(runtime.human, WebHuman):
            human = runtime.human
        self.human = human
        self.send_period = float(
            runtime.settings.control_dt if send_period is None else send_period
        )
        self.build_period = 0.5 * self.send_period  # [s] states built at most this often
        self.control_rate = float(control_rate)
        self.quiet = quiet
        self.mailbox: Mailbox[dict] = Mailbox()
        self.history = History()
        self.url: str | None = None
        self._view: dict | None = None  # the retraining's newest status with a pose
        self._last_build = -math.inf
        self._build_errors = 0
        self._attached = False
        self._undo: list = []
        self._server = None
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._wake_pending = False
        self._remove_waker = None
        self._client_events: set[asyncio.Event] = set()
        self._client_seen: dict[asyncio.Event, int] = {}  # the state version each client has
        self._json_cache: tuple[int, str] = (0, "")
        self.log = ThrottledLog(log)
        static = resources.files("twinnav.dashboard") / "static"
        self._index = (static / "index.html").read_text("utf-8")
        self._static = {
            path: (static / path.lstrip("/")).read_text("utf-8") for path in STATIC_FILES
        }
        self.app = self._build_app()

    # -- the twin's side (its own thread) ---------------------------------------------------

    def publish(self, state: dict) -> None:
        """Make ``state`` the newest; never blocks on clients (they drop what they miss)."""
        self.mailbox.put(state)

    def refresh(self, force: bool = False) -> None:
        """Build the state from the runtime and publish it (at most every ``build_period``).

        Call on the twin's thread. Errors are logged, not raised: a display must not stop it.
        """
        now = time.perf_counter()
        if not force and now - self._last_build < self.build_period:
            return
        self._last_build = now
        try:
            state = state_from_runtime(self.runtime, self.history, self._view)
        except Exception:
            self._build_errors += 1
            if self._build_errors <= 3:
                log.exception("dashboard: building the state failed (the twin goes on)")
            return
        self.publish(state)

    def attach(self) -> None:
        """Hook into the runtime: on_cycle, on_retrain_status, mode changes, the human."""
        if self._attached:
            return
        self._attached = True
        rt = self.runtime
        prev_cycle, prev_status = rt.on_cycle, rt.on_retrain_status

        def on_cycle(runtime, verdict):
            if self._attached:
                self.history.record(runtime)
                self.refresh()
            if prev_cycle is not None:
                prev_cycle(runtime, verdict)

        def on_status(status: dict):  # retraining progress, at each episode's end
            if self._attached:
                # its "episode" counts finished episodes, not world 0's episode: drop it
                self._view = {**status, "episode": None}
                self.refresh()
            if prev_status is not None:
                prev_status(status)

        def on_human_status(status: dict):  # each human step: world 0, its episode id
            if self._attached:
                self._view = status
                self.refresh()

        def on_transition(t: Transition):
            if not self._attached:
                return
            self.history.on_transition(t)
            if t.target not in RETRAINING_MODES or t.source not in RETRAINING_MODES:
                self._view = None  # a new retraining, or none: no stale virtual pose
            self.refresh(force=True)

        rt.on_cycle, rt.on_retrain_status = on_cycle, on_status
        rt.modes.subscribe(on_transition)  # ModeMachine has no unsubscribe: it checks _attached

        def restore():
            if rt.on_cycle is on_cycle:
                rt.on_cycle = prev_cycle
            if rt.on_retrain_status is on_status:
                rt.on_retrain_status = prev_status

        self._undo.append(restore)
        if isinstance(rt.human, WebHuman):
            self._undo.append(rt.human.subscribe(on_human_status))

    def detach(self) -> None:
        self._attached = False
        while self._undo:
            self._undo.pop()()

    # -- life cycle ----------------------------------------------------------------------------

    def start(self) -> str:
        """Hook into the runtime, serve on a background thread; returns the page's URL."""
        if self._thread is not None:
            return self.url
        import uvicorn

        sock = _bind(self.host, self.port)  # a busy port: UserError, nothing hooked in yet
        self.attach()
        self._remove_waker = self.mailbox.add_waker(self._wake_from_thread)
        self.refresh(force=True)
        self.port = sock.getsockname()[1]
        config = uvicorn.Config(
            self.app, log_level="warning", access_log=False, lifespan="off",
            ws="websockets-sansio", ws_max_size=WS_MAX_FRAME, ws_per_message_deflate=False,
            timeout_graceful_shutdown=2,
        )  # fmt: skip
        self._server = uvicorn.Server(config)
        self._thread = threading.Thread(target=self._server.run, kwargs={"sockets": [sock]},
                                        name="twinnav-dashboard", daemon=True)  # fmt: skip
        self._thread.start()
        deadline = time.monotonic() + START_TIMEOUT
        while not self._server.started:
            if not self._thread.is_alive() or time.monotonic() > deadline:
                sock.close()
                self.stop()
                raise RuntimeError(f"the dashboard did not start on {self.host}:{self.port}")
            time.sleep(0.01)
        shown = socket.gethostname() if self.host in ("0.0.0.0", "::", "") else self.host
        self.url = self.page_url(shown)
        if not self.quiet:
            print(f"twinnav dashboard: {self.url}", file=sys.stderr, flush=True)
        return self.url

    def page_url(self, host: str | None = None, token: str | None = ...) -> str:
        """The page's URL on ``host`` (default: the bound one), with the token if any."""
        h = host or self.host
        h = f"[{h}]" if ":" in h and not h.startswith("[") else h
        t = self.token if token is ... else token
        return f"http://{h}:{self.port}/" + (f"?token={t}" if t else "")

    def stop(self) -> None:
        """Stop serving and unhook from the runtime (the twin goes on without a display).

        Pages get the newest state first (the outcome, once over), for ``FLUSH_TIMEOUT`` s at most.
        """
        self.detach()
        self._flush(FLUSH_TIMEOUT)
        if self._remove_waker is not None:
            self._remove_waker()
            self._remove_waker = None
        server, thread = self._server, self._thread
        if server is None or thread is None:
            return
        server.should_exit = True
        thread.join(STOP_TIMEOUT)
        if thread.is_alive():
            server.force_exit = True
            thread.join(STOP_TIMEOUT)
        self._server = self._thread = None

    def _flush(self, timeout: float) -> None:
        if self._server is None:
            return
        version = self.mailbox.latest()[0]
        self._wake_from_thread()
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(self._client_seen.get(e, 0) >= version for e in list(self._client_events)):
                return
            time.sleep(0.02)

    def __enter__(self) -> Dashboard:
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()

    # -- the server's side (its event loop) -----------------------------------------------------

    def _build_app(self):
        from starlette.applications import Starlette
        from starlette.responses import PlainTextResponse, Response
        from starlette.routing import Route, WebSocketRoute

        def forbidden(why: str) -> Response:
            return PlainTextResponse(f"403 forbidden: {why}\n", 403, headers=SECURITY_HEADERS)

        async def page(request):
            why = self._refusal(request.headers, request.query_params.get("token"), False,
                                token_needed=not is_loopback(self.host))  # fmt: skip
            if why:
                self.log.warning(
                    "refused", "dashboard: page refused to %s: %s", _peer(request), why
                )
                return forbidden(why)
            return Response(self._index, media_type="text/html", headers=SECURITY_HEADERS)

        async def static(request):
            if self._refusal(request.headers, None, False, token_needed=False):
                return forbidden("host not allowed")
            body = self._static[request.url.path]
            return Response(body, media_type=STATIC_FILES[request.url.path],
                            headers=SECURITY_HEADERS)  # fmt: skip

        routes = [Route("/", page), WebSocketRoute("/ws", self._websocket)]
        routes += [Route(path, static) for path in STATIC_FILES]
        return Starlette(routes=routes)

    def _refusal(self, headers, token: str | None, websocket: bool,
                 token_needed: bool = True) -> str | None:  # fmt: skip
        """Why a request is refused, or None."""
        host = headers.get("host", "")
        if is_loopback(self.host) and not is_loopback(_hostname(host)):
            return f"Host {host[:60]!r} is not a loopback address"
        origin = headers.get("origin")
        if websocket and origin is not None and urlsplit(origin).netloc.lower() != host.lower():
            return f"cross-origin WebSocket from {origin[:60]!r}"
        if token_needed and not self._token_ok(token):
            return "missing token" if not token else "wrong token"
        return None

    def _token_ok(self, token: str | None) -> bool:
        if self.token is None:
            return True
        if not isinstance(token, str):
            return False
        return secrets.compare_digest(token.encode(), self.token.encode())

    async def _websocket(self, ws) -> None:
        why = self._refusal(ws.headers, ws.query_params.get("token"), True,
                            token_needed=not is_loopback(self.host))  # fmt: skip
        if why:
            self.log.warning("refused", "dashboard: WebSocket refused to %s: %s", _peer(ws), why)
            await ws.close(code=POLICY_VIOLATION)  # before accept: uvicorn answers 403
            return
        if len(self._client_events) >= MAX_CLIENTS:
            self.log.warning("full", "dashboard: more than %d pages; %s told to try again later",
                             MAX_CLIENTS, _peer(ws))  # fmt: skip
            await ws.accept()  # accepted, so that the close code reaches the page
            await ws.close(code=TRY_AGAIN_LATER)
            return
        await ws.accept()
        self._loop = asyncio.get_running_loop()
        event = asyncio.Event()
        event.set()  # send the present state at once
        self._client_events.add(event)
        sender = asyncio.create_task(self._send_states(ws, event, self._client_seen))
        limiter = RateLimiter(self.control_rate, max(CONTROL_BURST, int(self.control_rate)))
        try:
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    break
                data = msg.get("text") if msg.get("text") is not None else msg.get("bytes")
                reply, close = self._handle(data, limiter)
                if reply is not None:
                    await ws.send_text(dumps_strict(reply))
                if close:
                    await ws.close(code=POLICY_VIOLATION)
                    break
        except Exception as e:  # a vanished client
            if type(e).__name__ not in ("WebSocketDisconnect", "ClientDisconnected"):
                self.log.warning("connection", "dashboard: connection error: %r", e)
        finally:
            self._client_events.discard(event)
            self._client_seen.pop(event, None)
            sender.cancel()

    def _handle(self, data, limiter: RateLimiter) -> tuple[dict | None, bool]:
        """One message from a page: (reply or None, close the connection?)."""
        now = time.monotonic()
        try:
            ctl = parse_message(data)
        except MessageError as e:
            if not limiter.allow(now):
                return self._dropped(limiter, now), False
            return {"type": "error", "message": str(e)}, False
        if ctl.type not in UNLIMITED_TYPES and not limiter.allow(now):
            return self._dropped(limiter, now), False
        if ctl.type != "estop" and not self._token_ok(ctl.token):  # anyone may stop the robot
            if ctl.token is None:
                reply = {"type": "error", "action": ctl.type, "message": NEEDS_TOKEN}
                if ctl.id is not None:
                    reply["id"] = ctl.id
                return reply, False
            self.log.warning("token", "dashboard: control message with a wrong token; closing")
            return {"type": "error", "message": "wrong token"}, True
        reply = {"type": "ok", "action": ctl.type}
        if ctl.id is not None:
            reply["id"] = ctl.id
        error = self._act(ctl)
        if error is not None:
            reply = {"type": "error", "action": ctl.type, "message": error}
            if ctl.id is not None:
                reply["id"] = ctl.id
        return reply, False

    def _dropped(self, limiter: RateLimiter, now: float) -> dict | None:
        if not limiter.should_warn(now):
            return None
        return {"type": "warning", "message": f"rate limit: at most {limiter.rate:g} control "
                f"messages/s; {limiter.dropped} dropped so far"}  # fmt: skip

    def _act(self, ctl) -> str | None:
        """Carry out a checked control; an error sentence, or None."""
        rt = self.runtime
        if ctl.type == "estop":
            rt.emergency_stop(ESTOP_REASON)
            self.mailbox.update(lambda s: {**s, "estop": rt.estopped, "command": [0.0, 0.0]})
            self.log.warning("estop", "dashboard: EMERGENCY STOP")
            return None
        if ctl.type == "release":
            rt.release()
            self.mailbox.update(lambda s: {**s, "estop": None})
            return None
        human = self.human
        if human is None:
            return "no web operator here: run with --method hitl --teleop web to drive"
        teleop = human.teleop
        if ctl.type == "hand_back":
            teleop.hand_back()
            return None
        refused = (f"human input is off: keys work only while a retraining allows a human "
                   f"(mode now {rt.modes.mode})")  # fmt: skip
        if not teleop.enabled:
            return refused
        if ctl.type == "take_over":
            return None if teleop.take_over() else refused
        return None if teleop.press(ctl.key) is not None else refused

    def _wake_from_thread(self) -> None:
        """Mailbox waker (the twin's thread): schedule one wake-up on the loop, coalesced."""
        loop = self._loop
        if loop is None or self._wake_pending:
            return
        self._wake_pending = True
        try:
            loop.call_soon_threadsafe(self._wake)
        except RuntimeError:  # the loop has closed
            self._wake_pending = False

    def _wake(self) -> None:
        self._wake_pending = False
        for event in self._client_events:
            event.set()

    def _state_json(self) -> tuple[int, str]:
        """The newest state as a message, serialized once per version for all clients."""
        version, state = self.mailbox.latest()
        if version != self._json_cache[0]:
            text = dumps_strict({"type": "state", "state": state}, separators=(",", ":"))
            self._json_cache = (version, text)
        return self._json_cache

    async def _send_states(self, ws, event: asyncio.Event, seen_by: dict) -> None:
        loop = asyncio.get_running_loop()
        seen = 0
        last_sent = -math.inf
        try:
            while True:
                await event.wait()
                event.clear()
                wait = last_sent + self.send_period - loop.time()
                if wait > 0:
                    await asyncio.sleep(wait)  # at most one state per control period
                version, text = self._state_json()
                if version == seen:
                    continue
                await ws.send_text(text)  # a slow client blocks only here; newer states wait
                seen, last_sent = version, loop.time()
                seen_by[event] = version
        except asyncio.CancelledError:
            raise
        except Exception:  # the client went away
            return


def pace(runtime, speed: float = 1.0) -> None:
    """Run a simulated mission at wall-clock pace (times ``speed``) so that a person can watch.

    A simulated robot advances its own clock, so ``runtime.run()`` goes as fast as the CPU
    allows. This chains ``runtime.on_cycle`` with a sleep that makes each control cycle last
    ``control_dt / speed`` of wall time (cycles that took longer, a retraining, are not made up).
    """
    if not speed > 0:
        raise ValueError(f"speed must be > 0, got {speed}")
    prev = runtime.on_cycle
    period = runtime.settings.control_dt / speed  # [s] of wall time per control cycle
    last = time.perf_counter()

    def on_cycle(rt, verdict):
        nonlocal last
        if prev is not None:
            prev(rt, verdict)
        wait = last + period - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        last = time.perf_counter()

    runtime.on_cycle = on_cycle


def _check_port(port) -> int:
    """``port`` as an int in 0..65535 (0: a free one), else ``UserError``."""
    if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
        raise UserError(f"dashboard --port must be an integer in 0..65535 (0: a free one), "
                        f"got {port!r}")  # fmt: skip
    return port


def _choose_token(host: str, token, require_token: bool) -> str | None:
    """The control token: ``token``, a random one, or None when opted out (loopback only)."""
    if not require_token:
        if token is not None:
            raise UserError("dashboard: --token and --no-token together")
        if not is_loopback(host):
            raise UserError(f"dashboard: --no-token only with a loopback --host, not {host!r}: "
                            f"anyone on the network could drive the robot")  # fmt: skip
        return None
    if token is None:
        return secrets.token_urlsafe(24)
    if not isinstance(token, str) or not token.strip() or len(token) > 256:
        raise UserError("dashboard --token must be a non-empty string of at most 256 characters")
    return token


def _bind(host: str, port: int) -> socket.socket:
    """A listening-ready socket on ``host``:``port``; ``UserError`` if that cannot be had."""
    try:
        infos = socket.getaddrinfo(host or None, port, type=socket.SOCK_STREAM,
                                   flags=socket.AI_PASSIVE)  # fmt: skip
    except socket.gaierror as exc:
        raise UserError(f"dashboard --host {host!r}: unknown address ({exc.strerror})") from None
    family, kind, proto, _, addr = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if family == socket.AF_INET6:
            sock.setsockopt(socket.IPPROTO_IPV6, socket.IPV6_V6ONLY, 0)
        sock.bind(addr)
    except OSError as exc:
        sock.close()
        if exc.errno == errno.EADDRINUSE:
            raise UserError(
                f"dashboard --port {port}: already in use on {host} (another "
                f"dashboard or program); pick another, or 0 for a free one"
            ) from None
        raise UserError(f"dashboard: cannot listen on {host}:{port}: {exc.strerror}") from None
    return sock


def _hostname(host_header: str) -> str:
    """The host part of a Host header ("127.0.0.1:8000", "[::1]:8000", "localhost")."""
    h = host_header.strip()
    if h.startswith("["):
        return h[1 : h.find("]")] if "]" in h else h
    return h.rsplit(":", 1)[0] if h.count(":") == 1 else h


def _peer(conn) -> str:
    c = conn.client
    return f"{c.host}:{c.port}" if c else "?"
