"""Operator construction, public for every command that hands the twin a human."""

import pytest

from twinnav.human.operators import ScriptedHuman, make_operator
from twinnav.sim.scenario import load_scenario
from twinnav.twin.retrain import HumanInput


@pytest.mark.parametrize("method", ["td3", "td3dt"])
def test_only_hitl_gets_an_operator(method):
    assert make_operator(method, "scripted", "test-close") is None


def test_the_scripted_operator_fits_the_twin_protocol_and_the_arena():
    human = make_operator("hitl", "scripted", "test-static", seed=3)
    assert isinstance(human, ScriptedHuman) and isinstance(human, HumanInput)
    assert human.realtime is False and not human.engaged
    sc = load_scenario("test-static")
    same = make_operator("hitl", "scripted", sc, seed=3)  # a loaded scenario does as well
    assert (same.operator.arena_w, same.operator.arena_h) == (sc.width, sc.height)
    assert (human.operator.arena_w, human.operator.arena_h) == (20.0, 15.0)


def test_an_unknown_operator_is_refused():
    with pytest.raises(ValueError, match="operator must be one of"):
        make_operator("hitl", "telepathy", "test-close")
