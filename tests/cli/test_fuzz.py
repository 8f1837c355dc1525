"""Fuzzing the command line in process: generated scenario, reality and TD3 config files and
argument vectors. Every run ends with exit 0, or exit 2 and exactly one line on stderr; never a
traceback. Runs that would start real work are stopped by an output check that fails (a file
option in a folder that does not exist), so each example takes a fraction of a second.
"""

from __future__ import annotations

import importlib
import json
from pathlib import Path

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from twinnav.cli import main
from twinnav.errors import RealityError
from twinnav.robots.reality import PROFILES, RealityProfile, parse_profile
from twinnav.sim.scenario import MAX_OBSTACLES

FUZZ = settings(
    max_examples=25,
    deadline=5000,  # [ms] a few seconds at most per example
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
    derandomize=True,  # the same examples on every run: a failure is reproducible
)

JUNK = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=8),
    st.lists(st.integers(-5, 5), max_size=3),
    st.dictionaries(st.text(max_size=4), st.integers(), max_size=2),
)


def mostly(good: st.SearchStrategy) -> st.SearchStrategy:
    """``good`` nine times in ten, else junk: whole files are often valid, so they also run."""
    return st.tuples(st.integers(0, 9), good, JUNK).map(lambda t: t[2] if t[0] == 7 else t[1])


SIZE = mostly(st.one_of(st.floats(2, 60), st.floats(-5, 2500), st.sampled_from([1e300, 0.0])))
COORD = mostly(st.floats(-5, 60))


def run(argv: list[str], capsys) -> tuple[int, str]:
    """``twinnav ARGV`` in process: asserts the one-line contract, returns (code, stderr)."""
    code = main(argv)
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    assert code in (0, 2), (argv, code, err)
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("twinnav: error:"), (argv, err)
    return code, err


@pytest.fixture(scope="module")
def warm():
    """Import every command module and compile the simulator once, outside the deadline."""
    for module in ("twinnav.cli.learning", "twinnav.cli.missions", "twinnav.cli.sim"):
        importlib.import_module(module)
    assert main(["sim", "--scenario", "easy", "--steps", "2"]) == 0


# -- scenario files -----------------------------------------------------------------------------


def _circle():
    return st.fixed_dictionaries(
        {"shape": st.just("circle"), "x": COORD, "y": COORD, "radius": st.floats(0.01, 3)}
    )


def _box():
    return st.fixed_dictionaries(
        {"shape": st.sampled_from(["box", "blob"]), "x": COORD, "y": COORD,
         "length": st.floats(0.01, 5), "width": st.floats(0.01, 5)},
        optional={"yaw": st.floats(-7, 7)},
    )  # fmt: skip


def _mover():
    return st.fixed_dictionaries(
        {"shape": st.just("circle"), "radius": st.floats(0.05, 1), "speed": st.floats(-1, 3)},
        optional={
            "waypoints": st.lists(st.lists(COORD, min_size=2, max_size=2), max_size=3),
            "wander": st.fixed_dictionaries({"x": st.just([1, 9]), "y": st.just([1, 9])}),
            "loop": JUNK,
        },
    )


def _inside(side) -> st.SearchStrategy:
    """A coordinate inside an arena side (0.8 m from the walls) when the side is a sane number."""
    if isinstance(side, float) and 2.0 < side <= 2500.0:
        return mostly(st.floats(0.8, side - 0.8))
    return COORD


@st.composite
def scenario_doc(draw) -> dict:
    """A scenario document: often valid, often one field wrong, sometimes an unknown key."""
    w, h = draw(SIZE), draw(SIZE)
    doc = {
        "name": draw(mostly(st.text("abcxyz-", min_size=1, max_size=6))),
        "arena": draw(mostly(st.just({"width": w, "height": h}))),
        "robot": {"x": draw(_inside(w)), "y": draw(_inside(h)), "yaw": draw(COORD)},
        "goal": {"x": draw(_inside(w)), "y": draw(_inside(h))},
    }
    optional = {
        "obstacles": mostly(st.lists(st.one_of(_circle(), _box()), max_size=6)),
        "dynamic": st.lists(_mover(), max_size=2),
        "random": st.fixed_dictionaries(
            {
                "obstacles": mostly(
                    st.one_of(st.integers(0, 20), st.integers(0, 2 * MAX_OBSTACLES))
                ),
                "robot_clearance": mostly(st.floats(0.1, 4)),
                "goal_distance": st.floats(0, 30),
            },
            optional={"goal_clearance": st.floats(0.1, 3)},
        ),  # fmt: skip
        "max_steps": mostly(st.one_of(st.integers(1, 600), st.integers(-5, 10**12))),
        "description": mostly(st.text(max_size=10)),
    }
    for key in draw(st.sets(st.sampled_from(sorted(optional)))):
        doc[key] = draw(optional[key])
    if draw(st.integers(0, 4)) == 3:
        doc.update(draw(st.dictionaries(st.text(max_size=5), JUNK, min_size=1, max_size=1)))
    return doc


SCENARIO = scenario_doc()


@FUZZ
@given(doc=SCENARIO)
def test_fuzzed_scenarios_run_or_give_one_line(doc, warm, tmp_path, capsys):
    path = tmp_path / "fuzz.yaml"
    path.write_text(yaml.safe_dump(doc))
    run(["sim", "--scenario", str(path), "--steps", "2"], capsys)


@FUZZ
@given(text=st.text(max_size=200))
def test_fuzzed_yaml_text_gives_one_line(text, warm, tmp_path, capsys):
    path = tmp_path / "fuzz.yaml"
    path.write_text(text, encoding="utf-8", errors="surrogatepass")
    code, _ = run(["sim", "--scenario", str(path), "--steps", "1"], capsys)
    assert code == 2  # no text this short is a whole valid scenario


# -- reality profiles ---------------------------------------------------------------------------

FIELDS = [f for f in RealityProfile.__dataclass_fields__]
PROFILE = st.one_of(
    st.dictionaries(
        st.one_of(st.sampled_from([*FIELDS, "base"]), st.text(max_size=6)),
        st.one_of(
            st.floats(allow_nan=True, allow_infinity=True),
            st.floats(0, 1.5),
            st.sampled_from(list(PROFILES)),
            JUNK,
        ),
        max_size=5,
    ),  # fmt: skip
    JUNK,
)


@FUZZ
@given(doc=PROFILE, command=st.sampled_from([["twin"], ["eval", "--method", "td3dt"]]))
def test_fuzzed_reality_profiles_name_themselves_or_pass(doc, command, warm, tmp_path, capsys):
    path = tmp_path / "profile.yaml"
    path.write_text(yaml.safe_dump(doc))
    blocked = tmp_path / "missing" / "report.json"  # stops a valid profile before the mission
    _, err = run([*command, "--reality", str(path), "--json", str(blocked)], capsys)
    try:
        parse_profile(doc, str(path))
    except RealityError:
        assert str(path) in err  # the profile's own error, not a later one
    else:
        assert "--json" in err


# -- TD3 config files ---------------------------------------------------------------------------

CONFIG_KEYS = ["batch_size", "discount", "tau", "policy_noise", "noise_clip", "policy_delay",
               "actor_lr", "critic_lr", "hidden", "critic", "priority_fraction", "bc_q_filter",
               "expl_noise_start", "expl_decay_steps", "max_steps", "seed"]  # fmt: skip
WRONG = st.one_of(st.text(min_size=1, max_size=5), st.dictionaries(st.text(), st.integers()))


@FUZZ
@given(
    extra=st.dictionaries(st.sampled_from(CONFIG_KEYS), JUNK, max_size=4),
    bad=st.one_of(
        st.tuples(st.sampled_from(CONFIG_KEYS), WRONG),
        st.tuples(st.text(min_size=1, max_size=8).filter(lambda k: k not in FIELDS), JUNK),
    ),
)
def test_fuzzed_td3_configs_are_one_line_and_create_nothing(extra, bad, warm, tmp_path, capsys):
    cfg = {**extra, bad[0]: bad[1]}
    path = tmp_path / "cfg.json"
    path.write_text(json.dumps(cfg))
    out = tmp_path / "run"
    code, _ = run(["train", "--out", str(out), "--config", str(path), "--episodes", "1"], capsys)
    assert code == 2 and not out.exists()


# -- argument vectors ---------------------------------------------------------------------------

VALUE = st.one_of(
    st.integers(-(2**70), 2**70).map(str),
    st.floats(allow_nan=True, allow_infinity=True).map(str),
    st.sampled_from(["nan", "inf", "-0", "1e400", "0x10", "", " ", "cuda", "lo", "nosuch0"]),
    st.text(max_size=10),
)
OPTIONS = {
    "sim": ["--scenario", "--steps", "--seed", "--policy"],
    "train": [
        "--scenario",
        "--episodes",
        "--envs",
        "--seed",
        "--device",
        "--minutes",
        "--utd",
        "--target-success",
        "--eval-every",
        "--recipe",
    ],  # fmt: skip
    "eval": [
        "--method",
        "--scenario",
        "--episodes",
        "--seed",
        "--reality",
        "--robot",
        "--retrain-seconds",
    ],  # fmt: skip
    "twin": [
        "--scenario",
        "--method",
        "--reality",
        "--seed",
        "--robot",
        "--teleop",
        "--port",
        "--domain-id",
        "--interface",
        "--retrain-seconds",
        "--host",
    ],  # fmt: skip
    "demo": ["--scenario", "--reality", "--seed", "--retrain-seconds", "--teleop"],
    "reproduce": ["--seeds", "--reality"],
    "robot-sim": [
        "--scenario",
        "--reality",
        "--seed",
        "--rate",
        "--domain-id",
        "--interface",
        "--status-every",
    ],  # fmt: skip
    "export": ["--model"],
    "bench": ["--quick"],
    "scenarios": [],
}
_MISSING = "/nonexistent-twinnav-dir/out"
BLOCK = {  # a last option that fails its check, so that no valid vector starts real work
    "sim": ["--png", _MISSING + ".png"], "train": ["--out", "/proc/version"],
    "eval": ["--json", _MISSING + ".json"], "twin": ["--json", _MISSING + ".json"],
    "demo": ["--out", "/proc/version"], "reproduce": ["--out", "/proc/version"],
    "robot-sim": ["--duration", "0"], "export": ["--onnx", _MISSING + ".onnx"],
    "bench": ["sim", "--json", _MISSING + ".json"], "scenarios": [],
}  # fmt: skip


@st.composite
def argv(draw):
    command = draw(st.sampled_from(sorted(OPTIONS)))
    words = [command]
    for _ in range(draw(st.integers(0, 4))):
        if OPTIONS[command] and draw(st.booleans()):
            words += [draw(st.sampled_from(OPTIONS[command])), draw(VALUE)]
        else:
            words.append(draw(VALUE))
    return words + BLOCK[command]


@FUZZ
@given(words=argv())
def test_fuzzed_argument_vectors_never_give_a_traceback(words, warm, capsys):
    assert not Path(_MISSING).parent.exists()
    run(words, capsys)
