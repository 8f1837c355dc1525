"""Fixtures shared by the ROS 2 tests."""

import os

import pytest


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
