"""Strict JSON: what twinnav writes parses in a reader that rejects NaN and Infinity."""

import json
import math

import numpy as np
import pytest

from twinnav.io import dumps_strict, to_strict_json, write_json


def _strict_loads(text: str):
    return json.loads(text, parse_constant=lambda c: pytest.fail(f"non-standard JSON {c}"))


def test_non_finite_numbers_become_null_and_numpy_becomes_json():
    data = {
        "max_pose_error_m": float("nan"),
        "nested": [{"inf": math.inf, "ninf": -np.inf}, (np.float32(0.5), np.int64(3))],
        "array": np.array([1.0, np.nan]),
        "ok": True,
        "text": "NaN",
    }
    back = _strict_loads(dumps_strict(data))
    assert back == {
        "max_pose_error_m": None,
        "nested": [{"inf": None, "ninf": None}, [0.5, 3]],
        "array": [1.0, None],
        "ok": True,
        "text": "NaN",
    }
    assert math.isnan(data["max_pose_error_m"])  # the input is not modified
    assert to_strict_json(2.5) == 2.5


def test_write_json_is_strict_and_keeps_the_old_file_on_unserialisable_data(tmp_path):
    path = tmp_path / "report.json"
    write_json(path, {"x": float("inf")})
    assert _strict_loads(path.read_text()) == {"x": None}
    with pytest.raises(TypeError):
        write_json(path, {"x": object()})
    assert _strict_loads(path.read_text()) == {"x": None}
    assert [p.name for p in tmp_path.iterdir()] == ["report.json"]  # no temp file left
