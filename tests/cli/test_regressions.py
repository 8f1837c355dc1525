"""The bad inputs of issue #14, each one line on stderr and exit code 2, before any work."""

from __future__ import annotations

import os
import signal
import socket
import time

import pytest
import yaml
from PIL import Image

from twinnav.cli import main, run_guarded


def one_line_error(argv: list[str], capsys) -> str:
    """Run ``twinnav ARGV`` in process; assert exit 2 with one stderr line; return that line."""
    rc = main(argv)
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert rc == 2, err
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith("twinnav: error:")
    return lines[0]


@pytest.mark.parametrize(
    ("argv", "names"),
    [
        (["train", "--out", "r", "--envs", "0"], "--envs"),
        (["train", "--out", "r", "--envs", "-3"], "--envs"),
        (["train", "--out", "r", "--envs", "100000"], "--envs"),
        (["train", "--out", "r", "--episodes", "-5"], "--episodes"),
        (["train", "--out", "r", "--utd", "nan"], "--utd"),
        (["train", "--out", "r", "--utd", "0"], "--utd"),
        (["train", "--out", "r", "--minutes", "inf"], "--minutes"),
        (["train", "--out", "r", "--target-success", "1.5"], "--target-success"),
        (["sim", "--seed", "-1"], "--seed"),
        (["eval", "--seed", "-1"], "--seed"),
        (["twin", "--seed", "-1"], "--seed"),
        (["sim", "--seed", str(2**64)], "--seed"),
        (["sim", "--seed", "9" * 5000], "--seed"),  # beyond Python's int-from-text limit
        (["sim", "--steps", str(10**12)], "--steps"),
        (["twin", "--domain-id", "300"], "--domain-id"),
        (["twin", "--port", "-1"], "--port"),
        (["twin", "--port", "70000"], "--port"),
        (["twin", "--retrain-seconds", "-5"], "--retrain-seconds"),
        (["eval", "--retrain-seconds", "nan"], "--retrain-seconds"),
        (["demo", "--retrain-seconds", "1e400"], "--retrain-seconds"),
        (["reproduce", "--out", "r", "--seeds", "0"], "--seeds"),
        (["twin", "--interface", "nosuch0"], "nosuch0"),
        (["robot-sim", "--interface", "nosuch0"], "nosuch0"),
        (["robot-sim", "--seed", "-1"], "--seed"),
        (["robot-sim", "--domain-id", "300"], "--domain-id"),
        (["sim", "--no-such-option"], "--no-such-option"),
    ],
)
def test_a_bad_value_is_one_line_naming_the_option(argv, names, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert names in one_line_error(argv, capsys)
    assert not (tmp_path / "r").exists()


def test_a_device_this_machine_lacks_is_refused(tmp_path, capsys):
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has a CUDA device")
    line = one_line_error(["train", "--out", str(tmp_path / "r"), "--device", "cuda"], capsys)
    assert "no CUDA device" in line
    line = one_line_error(["train", "--out", str(tmp_path / "r"), "--device", "meta"], capsys)
    assert "--device meta" in line
    assert not (tmp_path / "r").exists()


def test_a_dashboard_port_in_use_is_one_line(capsys):
    with socket.socket() as held:
        held.bind(("127.0.0.1", 0))
        held.listen()
        port = held.getsockname()[1]
        line = one_line_error(["twin", "--dashboard", "--port", str(port)], capsys)
    assert f"--port {port}" in line and "in use" in line


# -- output paths -------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("command", "option"),
    [
        (["sim"], "--png"),
        (["sim"], "--gif"),
        (["eval", "--method", "td3"], "--json"),
        (["eval", "--method", "td3"], "--log"),
        (["twin"], "--json"),
        (["twin"], "--gif"),
        (["twin"], "--log"),
        (["export"], "--onnx"),
        (["bench", "sim"], "--json"),
    ],
)
def test_an_output_file_naming_a_folder_or_a_missing_folder_is_refused_first(
    command, option, tmp_path, capsys
):
    line = one_line_error([*command, option, str(tmp_path)], capsys)
    assert f"{option} {tmp_path}" in line and "folder" in line
    missing = tmp_path / "no" / "such" / "out.file"
    line = one_line_error([*command, option, str(missing)], capsys)
    assert "does not exist" in line
    assert not (tmp_path / "no").exists()


def test_an_unwritable_output_folder_is_refused(tmp_path, capsys):
    # /proc is not writable even for root: a real probe, not a permission-bit guess
    line = one_line_error(["sim", "--png", "/proc/twinnav.png"], capsys)
    assert "cannot write in /proc" in line


def test_train_out_naming_a_file_is_one_line(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("keep me")
    line = one_line_error(["train", "--out", str(f), "--episodes", "1"], capsys)
    assert "names a file, not a folder" in line and f.read_text() == "keep me"


@pytest.mark.parametrize("command", [["demo"], ["reproduce"]])
def test_an_output_folder_that_is_a_file_is_refused(command, tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert "names a file" in one_line_error([*command, "--out", str(f)], capsys)


# -- reality profiles ---------------------------------------------------------------------------


BAD_PROFILES = {
    "wrong type": "range_noise: abc\n",
    "nan": "range_noise: .nan\n",
    "probability": "dropout_prob: 1.5\n",
    "unknown key": "ludicrous_speed: 1\n",
    "not a mapping": "- 1\n- 2\n",
    "bad base": "base: plaid\n",
    "endless latency": "command_latency: 1.0e+300\n",
    "no scans": "scan_rate: 1.0e-300\n",
}


@pytest.mark.parametrize(
    "command",
    [["twin"], ["eval", "--method", "td3"], ["reproduce", "--out", "OUT"], ["demo"]],
)
def test_every_bad_profile_is_one_reality_line_from_every_command(command, tmp_path, capsys):
    command = [str(tmp_path / "rep") if a == "OUT" else a for a in command]
    profiles = {"name": "ludicrous", "folder": str(tmp_path), "missing": str(tmp_path / "n.yaml")}
    for name, text in BAD_PROFILES.items():
        path = tmp_path / f"{name.replace(' ', '-')}.yaml"
        path.write_text(text)
        profiles[name] = str(path)
    for name, profile in profiles.items():
        line = one_line_error([*command, "--reality", profile], capsys)
        assert profile in line, (name, line)
    assert not (tmp_path / "rep").exists()


# -- scenario bounds ----------------------------------------------------------------------------


def _scenario(tmp_path, **changes) -> str:
    doc = {
        "name": "t", "arena": {"width": 20.0, "height": 15.0}, "robot": {"x": 2.0, "y": 7.5},
        "goal": {"x": 17.0, "y": 7.5},
    }  # fmt: skip
    doc.update(changes)
    path = tmp_path / "scenario.yaml"
    path.write_text(yaml.safe_dump(doc))
    return str(path)


def _random(n) -> dict:
    return {"obstacles": n, "robot_clearance": 2.0, "goal_distance": 3.0}


@pytest.mark.parametrize(
    ("changes", "key"),
    [
        ({"random": _random(300)}, "random.obstacles"),
        ({"random": _random(1_000_000)}, "random.obstacles"),
        ({"random": _random(10**30)}, "random.obstacles"),
        ({"arena": {"width": 1e7, "height": 15.0}}, "arena.width"),
        ({"arena": {"width": 20.0, "height": 1e300}}, "arena.height"),
        ({"max_steps": 10**9}, "max_steps"),
        (
            {
                "dynamic": [
                    {
                        "shape": "circle",
                        "radius": 0.3,
                        "speed": 1e300,
                        "waypoints": [[5, 2], [5, 13]],
                    }
                ]
            },
            "dynamic[0].speed",
        ),  # fmt: skip
        ({"obstacles": [{"shape": "circle", "x": 10, "y": 2, "radius": 0.01}] * 1001}, "obstacles"),
    ],
)
def test_a_scenario_beyond_the_bounds_is_one_line(changes, key, tmp_path, capsys):
    path = _scenario(tmp_path, **changes)
    line = one_line_error(["sim", "--scenario", path, "--steps", "1"], capsys)
    assert f"{path}: {key}:" in line


def test_a_scenario_file_too_large_to_parse_quickly_is_refused_unread(tmp_path, capsys):
    path = tmp_path / "huge.yaml"
    path.write_text("obstacles:\n" + "  - {shape: circle, x: 5, y: 5, radius: 0.1}\n" * 60_000)
    assert "at most" in one_line_error(["sim", "--scenario", str(path)], capsys)


def test_a_kilometre_arena_is_drawn_scaled_down(tmp_path, capsys):
    path = _scenario(
        tmp_path, arena={"width": 1000.0, "height": 500.0}, goal={"x": 900.0, "y": 400.0}
    )
    png = tmp_path / "big.png"
    assert main(["sim", "--scenario", path, "--steps", "2", "--png", str(png)]) == 0
    assert max(Image.open(png).size) <= 2000


# -- signals ------------------------------------------------------------------------------------


def _killed_by(signum):
    def command(_args):
        os.kill(os.getpid(), signum)
        time.sleep(5)  # the handler interrupts this at once
        return 0

    return command


@pytest.mark.parametrize(("signum", "code"), [(signal.SIGTERM, 143), (signal.SIGHUP, 129)])
def test_sigterm_and_sighup_stop_like_ctrl_c(signum, code, capsys):
    before = signal.getsignal(signum)
    assert run_guarded(_killed_by(signum), None) == code
    err = capsys.readouterr().err
    assert f"stopped ({signal.Signals(signum).name})" in err
    assert signal.getsignal(signum) == before  # the handler is put back afterwards


def test_a_command_that_handles_the_interrupt_itself_exits_with_the_signal_code():
    def command(_args):
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except KeyboardInterrupt:
            return 130  # e.g. the trainer, after its last checkpoint
        return 0

    assert run_guarded(command, None) == 143


def test_a_user_error_is_exit_2_and_a_clean_return_is_its_code(capsys):
    from twinnav.errors import UserError

    def bad(_args):
        raise UserError("--thing: wrong")

    assert run_guarded(bad, None) == 2
    assert capsys.readouterr().err.strip() == "twinnav: error: --thing: wrong"
    assert run_guarded(lambda _a: 0, None) == 0
