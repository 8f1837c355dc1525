"""WAITING: a robot holds still for a walker that passes, and retrains only when the wait does
not resolve itself. Real twin missions with the shipped model and scripted walkers
(``MovingCircle`` paths in the simulated physical world), plus the judgement on its own."""

import pytest

from twinnav.envs.config import NavConfig
from twinnav.experiments.missions import load_pretrained
from twinnav.robots.base import Odometry
from twinnav.sim.scenario import Box, MovingCircle, Scenario
from twinnav.twin.mirror import VirtualTwin
from twinnav.twin.modes import IllegalTransition, ModeMachine
from twinnav.twin.retrain import RetrainSettings
from twinnav.twin.runtime import TwinSettings
from twinnav.twin.safety import SafetyCheck, Verdict
from twinnav.twin.waiting import Waiter, WaitSettings
from twinnav.types import Mode, Outcome, Risk

ROBOT, GOAL = (1.5, 4.0, 0.0), (10.5, 4.0)
HUSKY = NavConfig().with_drive_train("husky")  # a twin that models the Husky's ramps


def _scene(name: str, walker: MovingCircle, obstacles=()) -> Scenario:
    return Scenario(name, 12.0, 8.0, ROBOT, GOAL, tuple(obstacles), (walker,), max_steps=300)


# a walker crossing the robot's way 4 m ahead, timed to meet it (ping-pong path, 0.5 m/s)
CROSSING = MovingCircle(0.3, 0.5, 5.5, 7.5, ((5.5, 7.5), (5.5, 0.5)), False)
# a walker coming the other way, passing 1.7 m to the side of the robot's way
HEAD_ON = MovingCircle(0.3, 0.5, 10.0, 5.7, ((10.0, 5.7), (1.0, 5.7)), False)


@pytest.fixture(scope="module")
def pre(shipped_model):
    return load_pretrained(shipped_model)


def _modes(rep) -> list[str]:
    return [str(t.target) for t in rep.transitions]


def test_waiting_lies_between_autonomous_and_halted():
    m = ModeMachine(Mode.AUTONOMOUS)
    m.to(Mode.WAITING, 1.0, "a walker crosses")
    m.to(Mode.AUTONOMOUS, 2.0, "clear")
    m.to(Mode.WAITING, 3.0, "again")
    m.to(Mode.HALTED, 9.0, "waited too long")
    m.to(Mode.RETRAINING, 9.0, "retrain")
    with pytest.raises(IllegalTransition):
        m.to(Mode.WAITING, 10.0, "not from retraining")


def _twin_with(
    circles=(), boxes=(), moving=(), pose=(3.0, 4.0, 0.0), nav=None, speed=0.0
) -> VirtualTwin:
    class T:  # a track as the tracker hands it to the mirror
        def __init__(self, **kw):
            self.__dict__.update(kw)

    tracks = [T(x=c[0], y=c[1], radius=c[2], kind="circle", is_moving=False) for c in circles]
    tracks += [T(x=b.x, y=b.y, length=b.length, width=b.width, yaw=b.yaw, kind="box",
                 is_moving=False, radius=0.5) for b in boxes]  # fmt: skip
    tracks += [T(x=x, y=y, vx=vx, vy=vy, radius=0.3, kind="circle", is_moving=True)
               for x, y, vx, vy in moving]  # fmt: skip
    twin = VirtualTwin(12.0, 8.0, GOAL, nav or NavConfig())
    twin.mirror(tracks, Odometry(0.0, *pose, speed, 0.0))  # speed [m/s]: the robot rolls
    return twin


class Straight:
    """A policy that drives straight ahead at 0.8 m/s."""

    def __call__(self, obs):
        return NavConfig().twist_to_action(0.8, 0.0)


def test_a_static_risk_never_waits_even_with_a_walker_about():
    twin = _twin_with(boxes=[Box(5.0, 4.0, 0.4, 3.0, 0.0)], moving=[(8.0, 1.0, 0.0, 0.5)])
    check, waiter = SafetyCheck(), Waiter()
    verdict = check.check(twin.core, Straight(), 0.0, 0.1)
    assert verdict.kind == Risk.PREDICTED_COLLISION
    decision = waiter.judge(twin, verdict, Straight(), 0.0, 0.1)
    assert not decision.wait and "not only from movers" in decision.reason


def test_a_walker_crossing_ahead_is_waited_for_and_one_standing_in_the_way_is_not():
    check, waiter = SafetyCheck(), Waiter()
    crossing = _twin_with(moving=[(4.8, 5.5, 0.0, -0.6)])
    verdict = check.check(crossing.core, Straight(), 0.0, 0.1)
    assert verdict.risk is not None
    assert waiter.judge(crossing, verdict, Straight(), 0.0, 0.1).wait
    waiter = Waiter()
    standing = _twin_with(moving=[(4.9, 4.0, 0.02, 0.0)])
    verdict = check.check(standing.core, Straight(), 0.0, 0.1)
    decision = waiter.judge(standing, verdict, Straight(), 0.0, 0.1)
    assert not decision.wait and "stopped in the way" in decision.reason


def test_a_walker_crossing_beyond_the_look_ahead_is_waited_for_early():
    check = SafetyCheck()
    # crossing 2.5 m ahead, to meet the robot in about 2.3 s: after the 1.5 s look-ahead
    twin = _twin_with(moving=[(5.5, 6.0, 0.0, -0.6)], nav=HUSKY)
    assert check.check(twin.core, Straight(), 0.0, 0.1).risk is None
    waiter = Waiter()
    early = waiter.ahead(twin, Straight(), 0.0, 0.1)
    assert early is not None and early.wait and early.twist == (0.0, 0.0)
    seconds = float(early.reason.split("predicted collision in ")[1].split(" s")[0])
    assert check.settings.horizon_s < seconds <= waiter.settings.hold_horizon_s
    assert waiter.waiting and waiter.waits == 1
    assert Waiter(WaitSettings(early=False)).ahead(twin, Straight(), 0.0, 0.1) is None


def test_a_walker_coming_along_the_way_is_not_waited_for_early():
    # on the robot's own line 3.5 m ahead, coming at it: standing still only lets it come on
    twin = _twin_with(moving=[(6.5, 4.0, -0.5, 0.0)], nav=HUSKY)
    assert SafetyCheck().check(twin.core, Straight(), 0.0, 0.1).risk is None
    waiter = Waiter()
    assert not waiter.clear(twin, Straight(), 0.1)  # its rollout meets the walker in 3 s ...
    assert waiter.ahead(twin, Straight(), 0.0, 0.1) is None  # ... but the robot drives on
    assert not waiter.waiting


def test_no_early_wait_for_a_static_risk_ahead_or_after_a_wait_timed_out():
    box = Box(5.8, 4.0, 0.4, 3.0, 0.0)  # in the way beyond the look-ahead, a walker about
    twin = _twin_with(boxes=[box], moving=[(5.5, 7.0, 0.0, -0.6)], nav=HUSKY)
    assert SafetyCheck().check(twin.core, Straight(), 0.0, 0.1).risk is None
    waiter = Waiter()  # the 3 s rollout meets the box, with the walker and without it
    assert waiter._far_look(twin.core, Straight(), 0.1).risk is not None
    assert waiter._far_look(waiter._static_world(twin), Straight(), 0.1).risk is not None
    assert waiter.ahead(twin, Straight(), 0.0, 0.1) is None
    crossing = _twin_with(moving=[(5.5, 6.0, 0.0, -0.6)], nav=HUSKY)
    waiter = Waiter()
    assert waiter.ahead(crossing, Straight(), 0.0, 0.1) is not None
    timeout = waiter.settings.timeout_s
    near = Verdict("a mover is still in the way", [], 1.0, False, Risk.PREDICTED_COLLISION)
    assert not waiter.judge(crossing, near, Straight(), timeout + 0.1, 0.1).wait  # timed out
    waiter.end(timeout + 0.1, resolved=False)
    assert waiter.ahead(crossing, Straight(), timeout + 0.2, 0.1) is None  # quiet a while
    assert waiter.ahead(crossing, Straight(), 2 * timeout + 0.2, 0.1) is not None


def test_a_wait_that_outlasts_its_timeout_ends():
    check, waiter = SafetyCheck(), Waiter()
    twin = _twin_with(moving=[(4.8, 5.5, 0.0, -0.6)])
    verdict = check.check(twin.core, Straight(), 0.0, 0.1)
    assert waiter.judge(twin, verdict, Straight(), 0.0, 0.1).wait
    late = waiter.judge(twin, verdict, Straight(), waiter.settings.timeout_s + 0.1, 0.1)
    assert not late.wait and "waited" in late.reason


def test_a_walker_coming_straight_at_the_robot_is_sidestepped_where_standing_is_not_safe():
    check = SafetyCheck()
    # 2.6 m ahead on the robot's own line, coming at it: standing still is hit within 5 s
    twin = _twin_with(moving=[(5.6, 4.0, -0.5, 0.0)], nav=HUSKY)
    verdict = check.check(twin.core, Straight(), 0.0, 0.1)
    assert verdict.kind == Risk.PREDICTED_COLLISION
    stand_only = WaitSettings(yield_speeds=(0.0,), hold_horizon_s=5.0, sidestep_speeds=())
    decision = Waiter(stand_only).judge(twin, verdict, Straight(), 0.0, 0.1)
    assert not decision.wait and "not safe" in decision.reason
    assert decision.unsafe_hold  # a twin on the Husky's ramps: brake, then look again
    sidestep = WaitSettings(yield_speeds=(0.0,), hold_horizon_s=5.0)
    decision = Waiter(sidestep).judge(twin, verdict, Straight(), 0.0, 0.1)
    assert decision.wait and "sidestepping" in decision.reason
    v, omega = decision.twist
    assert abs(omega) > 0.5  # it turns out of the walker's line first
    assert abs(v) < 0.3
    # a twin on instant wheels cannot predict how the ramped robot gets into a sidestep
    instant = _twin_with(moving=[(5.6, 4.0, -0.5, 0.0)])
    verdict = check.check(instant.core, Straight(), 0.0, 0.1)
    decision = Waiter(sidestep).judge(instant, verdict, Straight(), 0.0, 0.1)
    assert not decision.wait and "not safe" in decision.reason
    assert not decision.unsafe_hold  # it stands already: no brake to look again from
    # given the robot's own wheels, it judges its holds on them: the sidestep is there again
    decision = Waiter(sidestep, wheels=HUSKY).judge(instant, verdict, Straight(), 0.0, 0.1)
    assert decision.wait and "sidestepping" in decision.reason


def test_standing_is_an_exact_zero_twist_the_runtime_e_stops_on():
    """The hold "waiting" is judged as the e-stop (wheels zero at once); the twist it hands
    the runtime must be exactly zero, or the robot gets a velocity command of -7e-9 m/s and
    rolls on along its ramp while the twin thinks it stands (seen in test-dynamic)."""
    check = SafetyCheck()
    for nav in (NavConfig(), HUSKY):
        twin = _twin_with(moving=[(4.8, 5.5, 0.0, -0.6)], nav=nav)
        verdict = check.check(twin.core, Straight(), 0.0, 0.1)
        decision = Waiter().judge(twin, verdict, Straight(), 0.0, 0.1)
        assert decision.wait and decision.reason.startswith("waiting")
        assert decision.twist == (0.0, 0.0)


def test_a_sidestep_is_never_into_a_static_obstacle():
    check = SafetyCheck()
    # walls of boxes 1.3 m either side: no room to step out of the walker's line
    walls = [Box(4.0, 2.7, 6.0, 0.2, 0.0), Box(4.0, 5.3, 6.0, 0.2, 0.0)]
    twin = _twin_with(boxes=walls, moving=[(5.6, 4.0, -0.5, 0.0)], nav=HUSKY)
    verdict = check.check(twin.core, Straight(), 0.0, 0.1)
    sidestep = WaitSettings(yield_speeds=(0.0,), hold_horizon_s=5.0)
    decision = Waiter(sidestep).judge(twin, verdict, Straight(), 0.0, 0.1)
    assert not decision.wait and "not safe" in decision.reason  # the same walker in the open
    # is sidestepped (the test above): here every sidestep's rollout meets a wall


@pytest.mark.parametrize("planner", ["astar", "none"])
def test_a_walker_crossing_in_front_is_waited_for_without_retraining(pre, planner):
    from twinnav.experiments.missions import run_mission

    rep = run_mission(_scene("crossing", CROSSING), "td3dt", pre, reality="default", seed=0,
                      settings=TwinSettings(planner=planner))  # fmt: skip
    assert rep.outcome == Outcome.SUCCESS
    assert rep.physical_collisions == 0
    assert Mode.WAITING in _modes(rep)
    # the wait resolved itself: the twin that models the Husky's ramps yields from speed; the
    # paper's twin on instant wheels e-stops, looks again from standstill and backs off
    assert rep.retrainings == []
    assert rep.waits_resolved >= 1
    assert rep.waiting_time_s > 0.0
    assert rep.mission_time_s >= rep.travel_time_s + rep.waiting_time_s - 1e-9
    assert "waiting" in rep.summary()


def test_a_wait_of_one_cycle_is_not_announced(pre, capfd):
    from twinnav.experiments.missions import run_mission

    rep = run_mission(_scene("crossing", CROSSING), "td3dt", pre, reality="default", seed=0)
    lines = [ln.removeprefix("twin: ") for ln in capfd.readouterr().err.splitlines()]
    said = [ln for ln in lines if ln.startswith(("waiting", "yielding"))]
    cleared = [ln for ln in lines if ln.startswith("the way is clear")]
    waits = [t for t in rep.transitions if t.target == Mode.WAITING]
    assert rep.outcome == Outcome.SUCCESS and said and len(waits) > len(said)
    for message in cleared:  # a wait said is one that lasted two cycles or more
        assert float(message.split("after waiting ")[1].split(" s")[0]) >= 0.2 - 1e-9
    assert len(cleared) <= len(said)


def test_a_walker_coming_the_other_way_is_passed_without_collision(pre):
    from twinnav.experiments.missions import run_mission

    rep = run_mission(_scene("head-on", HEAD_ON), "td3dt", pre, reality="default", seed=0)
    assert rep.outcome == Outcome.SUCCESS
    assert rep.physical_collisions == 0
    assert all(r["episodes"] == 0 for r in rep.retrainings)  # nothing had to be learnt


def _waits(rep) -> list[float]:
    """How long each WAITING lasted [s], from the mode transitions."""
    ts = rep.transitions
    return [
        b.time - a.time for a, b in zip(ts[:-1], ts[1:], strict=True) if a.target == Mode.WAITING
    ]


def test_a_wait_that_does_not_resolve_in_time_halts_and_retrains(pre):
    from twinnav.experiments.missions import run_mission
    from twinnav.twin.waiting import WaitSettings

    # the walker needs about 1.6 s to pass: a 0.5 s timeout runs out first
    # (no early wait: one that times out while the look-ahead is safe drives on, not halts)
    st = TwinSettings(wait=WaitSettings(timeout_s=0.5, early=False), max_retrainings=1,
                      planner="astar",
                      retrain=RetrainSettings(max_updates=40, worlds=2))  # fmt: skip
    rep = run_mission(_scene("crossing", CROSSING), "td3dt", pre, reality="default", seed=0,
                      settings=st)  # fmt: skip
    modes = _modes(rep)
    k = modes.index(Mode.WAITING)
    # the wait may pass through an e-stop ("stopping for a mover") and a sidestep; it ends
    # when its timeout runs out, in a halt that says so, and the retraining follows
    ts = rep.transitions
    end = next(i for i in range(k + 1, len(ts)) if ts[i].target != Mode.WAITING
               and "stopping for a mover" not in ts[i].reason)  # fmt: skip
    assert modes[end] == Mode.HALTED and "waited" in ts[end].reason
    assert ts[end].time - ts[k].time <= 0.5 + 0.35  # the timeout, and a cycle or three
    assert modes[end + 1] == Mode.RETRAINING and rep.retrainings
    assert rep.physical_collisions == 0


def test_a_walker_that_stops_in_the_way_is_not_waited_for_beyond_the_timeout(pre):
    from twinnav.experiments.missions import MissionHooks, run_mission

    def stop_the_walker(rt, verdict):  # the scripted walker halts on the robot's way
        world = rt.robot.true_world.world
        if world.circles[0, world.dyn_first[0], 1] < 4.4:
            world.speed[0, 0] = 0.0

    st = TwinSettings(retrain=RetrainSettings(max_updates=400, worlds=4), max_retrainings=2)
    rep = run_mission(_scene("stopper", CROSSING), "td3dt", pre, reality="default", seed=0,
                      settings=st, hooks=MissionHooks(on_cycle=stop_the_walker))  # fmt: skip
    assert rep.physical_collisions == 0
    assert Mode.WAITING in _modes(rep)
    assert max(_waits(rep)) <= st.wait.timeout_s + 0.2  # halted, retrained or went round it
    assert rep.waiting_time_s <= rep.waits * (st.wait.timeout_s + 0.2)


class Ahead:
    """A policy that drives straight ahead at the Husky's top speed."""

    def __call__(self, obs):
        return NavConfig().twist_to_action(1.0, 0.0)


def _passing(nav: NavConfig) -> VirtualTwin:
    """The robot at 1 m/s passing ahead of a walker crossing its way (test-dynamic seed 1 at
    9.7 s): 0.9 m off it, under the paper's 1 m; the walker comes on at 0.5 m/s."""
    return _twin_with(moving=[(7.0, 5.12, 0.0, -0.5)], pose=(6.7, 3.8, -0.25), nav=nav,
                      speed=1.0)  # fmt: skip


def test_a_robot_passing_a_walker_under_the_threshold_drives_on_where_no_hold_is_safe():
    check = SafetyCheck()
    twin = _passing(HUSKY)
    assert check.settings.retrain_clearance - 0.15 < twin.clearance < 1.0
    verdict = check.check(twin.core, Ahead(), 0.0, 0.1)
    assert verdict.kind == Risk.CLEARANCE  # the look-ahead passed: only the 1 m rule fires
    assert verdict.predicted_min_clearance > NavConfig().collision_distance
    waiter = Waiter()
    decision = waiter.judge(twin, verdict, Ahead(), 0.0, 0.1)
    assert not decision.wait and decision.unsafe_hold  # standing there is walked into
    assert waiter.drives_past(twin, verdict)  # so the robot drives on past the walker
    # never for a predicted collision, nor where waiting is off
    near = Verdict("predicted collision in 0.4 s", [], 0.6, False, Risk.PREDICTED_COLLISION)
    assert not waiter.drives_past(twin, near)
    assert not Waiter(WaitSettings(enabled=False)).drives_past(twin, verdict)
    # the paper's twin on instant wheels cannot tell how the ramped robot gets past: it halts
    instant = _passing(NavConfig())
    verdict = check.check(instant.core, Ahead(), 0.0, 0.1)
    assert verdict.kind == Risk.CLEARANCE
    assert not Waiter(wheels=HUSKY).drives_past(instant, verdict)


def test_the_planner_twin_drives_on_past_a_walker_it_would_have_halted_in_front_of(pre):
    """test-dynamic seed 1: at 9.7 s the clearance rule fired from a walker the robot was
    passing, and the halt left it in the walker's way (every retraining episode from there
    ended within four steps: 4,000 updates, operator needed). Now it drives on."""
    from twinnav.experiments.missions import MissionHooks, run_mission

    seen = {}
    hooks = MissionHooks(on_runtime=lambda rt: seen.update(rt=rt))
    # a small budget for what comes later (the wanderer at 23 s): only the first walker counts
    st = TwinSettings(planner="astar", max_steps=130, retrain=RetrainSettings(max_updates=200))
    rep = run_mission("test-dynamic", "td3dt", pre, reality="default", seed=1, settings=st,
                      hooks=hooks)  # fmt: skip
    passed = [e for e in seen["rt"].events if "driving on past it" in e["message"]]
    assert passed, [e["message"] for e in seen["rt"].events]
    t = passed[0]["time_s"]
    assert not [r for r in rep.retrainings if r["time_s"] <= t + 1.0]
    assert rep.physical_collisions == 0
    assert rep.min_clearance_m > NavConfig().collision_distance
