"""Fixtures for the dashboard tests: a real headless Chromium, a live twin, a cheap runtime.

Browser tests skip (with the reason) when /usr/bin/chromium or playwright is missing; server
tests skip when the ``dashboard`` extra (starlette, uvicorn, websockets) is missing.
"""

from __future__ import annotations

import os
import threading
import time

import numpy as np
import pytest

from twinnav.dashboard import Dashboard, WebHuman
from twinnav.envs.config import NavConfig
from twinnav.robots.simulated import SimulatedRobot
from twinnav.sim.scenario import load_scenario
from twinnav.twin.retrain import RetrainSettings
from twinnav.twin.runtime import TwinRuntime, TwinSettings

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]  # fmt: skip
VIEWPORT = {"width": 1320, "height": 900}
CYCLE_SLEEP = 0.05  # [s] per control cycle, so that a page can watch the live twin


@pytest.fixture(scope="session")
def browser():
    if not os.path.exists(CHROMIUM):
        pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium)")
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser):
    context = browser.new_context(viewport=VIEWPORT)
    pg = context.new_page()
    pg.page_errors = []
    pg.on("pageerror", lambda e: pg.page_errors.append(str(e)))
    yield pg
    context.close()


class StillAgent:
    """A policy that stands still (v = 0): cycles without risk for a while, no torch needed."""

    def __init__(self, nav: NavConfig):
        self.action = nav.twist_to_action(0.0, 0.0)

    def act(self, obs, noise_sigma: float = 0.0, rng=None):
        obs = np.asarray(obs)
        return np.broadcast_to(self.action, obs.shape[:-1] + (2,)).copy()


def _still_runtime(method: str = "hitl", human=None) -> TwinRuntime:
    """A runtime on test-close that is never run (or only cycled by hand): no training needed."""
    nav = NavConfig()
    sc = load_scenario("test-close")
    robot = SimulatedRobot(sc, "ideal", seed=0, config=nav)
    buffers = None if method == "td3" else (None, None, None)  # never sampled: no retraining
    human = human if human is not None else (WebHuman() if method == "hitl" else None)
    return TwinRuntime(robot, sc.width, sc.height, sc.goal, StillAgent(nav),
                       TwinSettings(method=method), nav=nav, buffers=buffers,
                       human=human)  # fmt: skip


@pytest.fixture
def still_runtime():
    """Factory: ``still_runtime(method="hitl", human=None)``."""
    return _still_runtime


def need_server_extra():
    for name in ("starlette", "uvicorn", "websockets"):
        pytest.importorskip(name, reason=f"the dashboard extra ({name}) is not installed")


@pytest.fixture
def server_extra():
    need_server_extra()


@pytest.fixture(scope="session")
def policy():
    """(agent, buffers): a small untrained TD3. The page must show a retraining, and a good model
    (the shipped one) passes test-close without halting; the dashboard does not care how well
    the policy drives."""
    from twinnav.agent.config import TD3Config
    from twinnav.agent.td3 import TD3
    from twinnav.experiments.missions import rehearsal_buffers

    agent = TD3(24, 2, TD3Config(hidden=(64, 64)))
    return agent, rehearsal_buffers(agent, NavConfig(), steps=2000)


class LiveTwin:
    """A hitl mission on a simulated Husky (test-close, ideal profile) with a WebHuman and a
    dashboard, run on a thread. The loop waits at ``gate`` before each cycle until opened."""

    def __init__(self, agent, buffers, *, host: str = "127.0.0.1", token: str | None = None):
        nav = NavConfig()
        sc = load_scenario("test-close")
        self.robot = SimulatedRobot(sc, "ideal", seed=0, config=nav)
        self.human = WebHuman()
        # enough agent episodes that the retraining outlasts the keys the test holds (an untrained
        # agent collides within a few steps, and a person paces the loop at 10 Hz)
        retrain = RetrainSettings(worlds=2, max_episodes=60, max_seconds=20, episode_steps=60,
                                  human_steps=30)  # fmt: skip
        settings = TwinSettings(method="hitl", max_steps=3000, max_retrainings=3, retrain=retrain)
        self.runtime = TwinRuntime(self.robot, sc.width, sc.height, sc.goal, agent, settings,
                                   nav=nav, buffers=buffers, human=self.human)  # fmt: skip
        self.gate = threading.Event()
        self.runtime.on_cycle = lambda rt, verdict: time.sleep(CYCLE_SLEEP)
        cycle = self.runtime.cycle

        def gated_cycle():
            self.gate.wait()
            return cycle()

        self.runtime.cycle = gated_cycle  # run() looks it up on the instance
        self.dashboard = Dashboard(self.runtime, host, 0, token, quiet=True)
        self.result = None
        self.thread = threading.Thread(target=self._run, name="live-twin", daemon=True)

    def _run(self):
        self.result = self.runtime.run()

    def start(self, open_gate: bool = True) -> None:
        self.dashboard.start()
        self.thread.start()
        if open_gate:
            self.gate.set()

    def url(self, token=...) -> str:
        return self.dashboard.page_url("127.0.0.1", token)

    def state(self) -> dict:
        return self.dashboard.mailbox.latest()[1]

    def close(self) -> None:
        """End the mission soon: no more steps, retraining budget gone; then the server."""
        s = self.runtime.settings
        s.max_steps = 0
        s.retrain.max_seconds = 0.0
        s.retrain.max_episodes = 0
        self.human.teleop.hand_back()
        self.gate.set()
        self.thread.join(60)
        self.dashboard.stop()
        assert not self.thread.is_alive(), "the twin's thread did not end"


@pytest.fixture
def live_twin(policy, server_extra):
    twins = []

    def make(**kw) -> LiveTwin:
        twin = LiveTwin(*policy, **kw)
        twins.append(twin)
        return twin

    yield make
    for twin in twins:
        twin.close()


@pytest.fixture
def wait_for():
    """``wait_for(predicate, timeout, what=...)``: poll until truthy, else fail."""
    return _wait_for


def _wait_for(predicate, timeout: float, interval: float = 0.05, what: str = "condition"):
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout} s waiting for {what}")
        time.sleep(interval)
