"""Any world by the name a user or a report gives it: a built-in scenario, a world of the public
suite (``suite-FAMILY-SEED-III``, as ``eval --suite`` names it: docs/SUITE.md), or a scenario
file's path. The commands, the missions and the environments load their worlds here."""

from __future__ import annotations

import re
from pathlib import Path

from twinnav.sim import scenario as _files
from twinnav.sim.shapes import Scenario
from twinnav.sim.suite import suite_world

SUITE_NAME = re.compile(r"suite-(?P<family>[a-z]+(?:-[a-z]+)*)-(?P<seed>\d+)-(?P<index>\d+)")
HINT = "; or a suite world, suite-FAMILY-SEED-III"


def load_scenario(name_or_path: str | Path) -> Scenario:
    """The world ``name_or_path`` names (raises :class:`~twinnav.errors.ScenarioError`; an
    unknown suite family :class:`~twinnav.errors.UserError`). A file of a suite world's name
    is the file."""
    text = str(name_or_path)
    suite = SUITE_NAME.fullmatch(text)
    if suite is not None and not Path(text).exists():
        return suite_world(suite["family"], int(suite["index"]), int(suite["seed"]))
    return _files.load_scenario(name_or_path, HINT)
