"""Shared by every test folder: the shipped model, and its marker applied by fixture use.

A test that needs the shipped pre-trained model asks for the ``shipped_model`` fixture: it skips
where the model is absent and is marked ``shipped_model`` (pyproject.toml), so
``pytest -m "not shipped_model"`` leaves it out. ``tests/test_markers.py`` checks that no test
loads the model any other way.
"""

import os

import pytest

SHIPPED_MARK = "shipped_model"


@pytest.fixture(scope="session")
def shipped_model():
    """The shipped model's folder; a test using it is marked ``shipped_model``, skips without."""
    from twinnav.experiments.pretrained import DEFAULT_MODEL

    if not (DEFAULT_MODEL / "latest").exists():
        pytest.skip(f"no shipped model at {DEFAULT_MODEL}")
    return DEFAULT_MODEL


def pytest_collection_modifyitems(items):
    for item in items:
        if SHIPPED_MARK in getattr(item, "fixturenames", ()) and not item.get_closest_marker(
            SHIPPED_MARK
        ):
            item.add_marker(SHIPPED_MARK)


@pytest.fixture
def file_error(tmp_path):
    """``check(load, error, text, *words)``: write ``text`` to a YAML file, call ``load`` on it
    and expect ``error``, one line naming the file and every word; returns the error."""

    def check(load, error, text: str, *words: str):
        path = tmp_path / "bad.yaml"
        path.write_text(text)
        with pytest.raises(error) as info:
            load(path)
        msg = str(info.value)
        assert "\n" not in msg and str(path) in msg, msg
        assert all(w in msg for w in words), (words, msg)
        return info.value

    return check


@pytest.fixture(scope="module")
def dds_uri(tmp_path_factory):
    """A loopback Cyclone DDS config for this test module, in CYCLONEDDS_URI while it runs."""
    from twinnav.robots.ros2.config import write_dds_config

    uri = write_dds_config(tmp_path_factory.mktemp("dds") / "cyclonedds.xml")
    previous = os.environ.get("CYCLONEDDS_URI")
    os.environ["CYCLONEDDS_URI"] = uri  # read by Cyclone when this domain is first created
    yield uri
    if previous is None:
        os.environ.pop("CYCLONEDDS_URI", None)
    else:
        os.environ["CYCLONEDDS_URI"] = previous
