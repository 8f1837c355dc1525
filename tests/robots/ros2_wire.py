"""Helpers of the ROS 2 stack tests: an independent reader, a map on disk, a child process.

``RawReader`` matches a topic through Cyclone DDS (the transport: a reader needs a type to match
with), takes each sample's raw CDR bytes and decodes them with rosbags' own typestore, so what is
checked is what a ROS 2 node would receive. ``write_map`` writes a map_server YAML + PGM the way
map_saver does. ``Child`` runs a Python snippet as a subprocess on the test's DDS domain.
The tests are not a package: a test module puts this folder on ``sys.path`` and imports it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
from cyclonedds._clayer import ddspy_take  # the raw (bytes, info) take under DataReader.take
from cyclonedds.core import InstanceState, SampleState, ViewState
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from PIL import Image
from rosbags.typesys import Stores, get_typestore

from twinnav.robots.ros2.config import QosProfile

TIMEOUT = 20.0  # [s] generous bound for a child's start-up and discovery on a loaded machine
HUMBLE = get_typestore(Stores.ROS2_HUMBLE)
_ANY = SampleState.Any | ViewState.Any | InstanceState.Any


def wait_for(predicate, timeout=TIMEOUT, poll=0.01):
    deadline = time.monotonic() + timeout
    while not (value := predicate()):
        if time.monotonic() > deadline:
            raise AssertionError("timed out waiting for a condition")
        time.sleep(poll)
    return value


class RawReader:
    """A DDS reader of ``dds_name`` whose samples are decoded by rosbags as ``ros_type``."""

    def __init__(self, participant, dds_name: str, idl_type, ros_type: str, qos: QosProfile,
                 store=HUMBLE) -> None:  # fmt: skip
        self._reader = DataReader(participant, Topic(participant, dds_name, idl_type),
                                  qos=qos.to_dds())  # fmt: skip
        self.ros_type, self.store = ros_type, store
        self.messages: list = []

    def poll(self) -> list:
        """Take what has arrived; returns every message decoded so far."""
        taken = ddspy_take(self._reader._ref, _ANY, 64)
        for data, info in taken if isinstance(taken, list) else []:
            if info.valid_data:
                self.messages.append(self.store.deserialize_cdr(bytes(data), self.ros_type))
        return self.messages

    def wait(self, predicate=lambda msgs: msgs, timeout=TIMEOUT):
        """Poll until ``predicate(messages)`` holds; returns the messages."""
        wait_for(lambda: predicate(self.poll()), timeout)
        return self.messages


def write_map(folder: Path, cells: np.ndarray, resolution: float, origin, name="room") -> Path:
    """A map_saver map: ``name.pgm`` (254 free, 0 occupied, 205 unknown; top row = far edge)
    and ``name.yaml``; ``cells`` rows start at the origin (-1 unknown, 0 free, 100 occupied)."""
    grey = np.full(cells.shape, 205, np.uint8)
    grey[cells == 0] = 254
    grey[cells == 100] = 0
    Image.fromarray(grey[::-1]).save(folder / f"{name}.pgm")
    yaml = folder / f"{name}.yaml"
    yaml.write_text(
        f"image: {name}.pgm\nmode: trinary\nresolution: {resolution}\n"
        f"origin: [{origin[0]}, {origin[1]}, 0.0]\nnegate: 0\noccupied_thresh: 0.65\n"
        "free_thresh: 0.196\n"  # map_saver's 205 for unknown sits just above it
    )
    return yaml


def room_cells(cols: int, rows: int, pillar: tuple[int, int, int, int] | None = None) -> np.ndarray:
    """A free room walled by one cell all round, unknown beyond; a pillar (r0, c0, r, c)."""
    cells = np.full((rows + 4, cols + 4), -1, np.int8)
    cells[1:-1, 1:-1] = 100
    cells[2:-2, 2:-2] = 0
    if pillar is not None:
        r0, c0, r, c = pillar
        cells[r0 : r0 + r, c0 : c0 + c] = 100
    return cells


class Child:
    """A Python subprocess (``code``) on the test's DDS config; stdout and stderr collected."""

    def __init__(self, code: str, dds_uri: str, *, env: dict | None = None) -> None:
        full_env = dict(os.environ, CYCLONEDDS_URI=dds_uri, **(env or {}))
        self.proc = subprocess.Popen([sys.executable, "-c", code], env=full_env, text=True,
                                     stdout=subprocess.PIPE, stderr=subprocess.PIPE)  # fmt: skip
        self.out: list[str] = []
        self.err: list[str] = []
        threading.Thread(target=lambda: self.out.extend(self.proc.stdout), daemon=True).start()
        threading.Thread(target=lambda: self.err.extend(self.proc.stderr), daemon=True).start()

    def finish(self, timeout=TIMEOUT * 3) -> int:
        try:
            return self.proc.wait(timeout)
        finally:
            self.kill()

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(TIMEOUT)

    def text(self) -> str:
        return "".join(self.out) + "".join(self.err)
