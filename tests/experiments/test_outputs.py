"""Bad output paths and report folders that hold a report: one line, exit 2, before any work."""

import json

import pytest

from twinnav.cli import main


def one_line_error(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("twinnav: error:"), captured.err
    assert "Traceback" not in captured.err
    return lines[0]


def eval_args(model, *extra):
    return ["eval", "--method", "td3", "--scenario", "easy", "--episodes", "1"] + [
        "--model",
        str(model),
        *extra,
    ]


@pytest.mark.parametrize(
    "make, expected",
    [
        (lambda d: d, "names a folder"),  # the folder itself
        (lambda d: d / "no" / "such" / "r.json", "does not exist"),  # a missing parent
        (lambda d: d / "a-file" / "r.json", "is not a folder"),  # a parent that is a file
    ],
)
def test_eval_json_path_is_checked_before_the_evaluation(
    tiny_model, tmp_path, capsys, make, expected
):
    (tmp_path / "a-file").write_text("x")
    target = make(tmp_path)
    rc = main(eval_args(tiny_model, "--json", str(target)))
    line = one_line_error(capsys)
    assert rc == 2 and "--json" in line and expected in line
    out = capsys.readouterr().out
    assert "method td3" not in out  # the table of a finished evaluation was never printed


def test_twin_gif_and_log_paths_are_checked_before_the_mission(tiny_model, tmp_path, capsys):
    for option in ("--gif", "--log"):
        rc = main(["twin", "--model", str(tiny_model), option, str(tmp_path)])
        line = one_line_error(capsys)
        assert rc == 2 and option in line and "names a folder" in line


def test_export_onnx_into_a_folder_is_one_line(tiny_model, tmp_path, capsys):
    rc = main(["export", "--model", str(tiny_model), "--onnx", str(tmp_path)])
    assert rc == 2 and "--onnx" in one_line_error(capsys)


@pytest.mark.parametrize("command", ["eval", "twin"])
def test_a_bad_reality_profile_is_one_line(tiny_model, command, capsys):
    argv = ["twin"] if command == "twin" else eval_args(tiny_model)
    rc = main(argv + ["--model", str(tiny_model), "--reality", "ludicrous"])
    assert rc == 2 and "ludicrous" in one_line_error(capsys)


def test_reproduce_with_a_bad_reality_is_one_line_not_a_broken_pool(tiny_model, tmp_path, capsys):
    out = tmp_path / "repro"
    rc = main(
        ["reproduce", "--out", str(out), "--model", str(tiny_model), "--reality", "ludicrous"]
    )
    line = one_line_error(capsys)
    assert rc == 2 and "ludicrous" in line and "BrokenProcessPool" not in line
    assert not (out / "results.json").exists()


def test_reproduce_with_a_bad_model_is_one_line(tmp_path, capsys):
    rc = main(["reproduce", "--out", str(tmp_path / "r"), "--model", str(tmp_path / "nothing")])
    assert rc == 2 and "nothing" in one_line_error(capsys)


def test_reproduce_refuses_a_folder_that_holds_a_report(tiny_model, tmp_path, capsys):
    (tmp_path / "results.json").write_text(json.dumps({"mine": 1}))
    (tmp_path / "README.md").write_text("my results\n")
    rc = main(["reproduce", "--out", str(tmp_path), "--model", str(tiny_model), "--quick"])
    line = one_line_error(capsys)
    assert rc == 2 and "already holds a report" in line and "--force" in line
    assert json.loads((tmp_path / "results.json").read_text()) == {"mine": 1}
    assert (tmp_path / "README.md").read_text() == "my results\n"


def test_demo_refuses_a_folder_that_holds_a_demo(tiny_model, tmp_path, capsys):
    (tmp_path / "summary.md").write_text("an earlier demo\n")
    rc = main(["demo", "--out", str(tmp_path), "--model", str(tiny_model)])
    line = one_line_error(capsys)
    assert rc == 2 and "summary.md" in line and "--force" in line
    assert (tmp_path / "summary.md").read_text() == "an earlier demo\n"


def test_a_report_folder_that_is_a_file_is_one_line(tiny_model, tmp_path, capsys):
    f = tmp_path / "taken"
    f.write_text("x")
    rc = main(["demo", "--out", str(f), "--model", str(tiny_model)])
    assert rc == 2 and "names a file" in one_line_error(capsys)


@pytest.mark.parametrize(
    "argv",
    [
        ["sim", "--steps", "5", "--png"],
        ["sim", "--steps", "5", "--gif"],
        ["bench", "twin", "--json"],
    ],
)
def test_sim_and_bench_output_paths_are_checked_first(tmp_path, capsys, argv):
    rc = main(argv + [str(tmp_path)])
    line = one_line_error(capsys)
    assert rc == 2 and argv[-1] in line and "names a folder" in line
