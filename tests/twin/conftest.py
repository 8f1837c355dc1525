"""Makes tests/twin/synth.py (exact synthetic lidar scans) importable as
``twinnav_tests_twin_synth``: the tests are not a package, and a private name keeps it from
clashing with anything installed."""

import importlib.util
import sys
from pathlib import Path

_NAME = "twinnav_tests_twin_synth"
if _NAME not in sys.modules:
    _spec = importlib.util.spec_from_file_location(_NAME, Path(__file__).with_name("synth.py"))
    _module = importlib.util.module_from_spec(_spec)
    sys.modules[_NAME] = _module
    _spec.loader.exec_module(_module)
