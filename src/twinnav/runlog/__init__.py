"""Run logs: what the twin saw, commanded and decided, as ROS 2-typed MCAP that Foxglove opens.

- ``RunLog``: writes one run incrementally (``/scan``, ``/odom``, ``/tf``, ``/cmd_vel``,
  ``/twin/obstacles``, ``/twin/mode``, ``/twin/events``, ``/twin/lookahead``); a killed run
  leaves a file readable up to the kill.
- ``read_log`` / ``read_raw``: read a log back, decoded or as MCAP records, cut files included.
- ``repair_log``: rewrite a cut log as a complete, indexed one.

Modules: ``writer`` (``RunLog``), ``reader`` (reading and repair), ``markers`` (twin data as
ROS 2 messages), ``schemas`` (the message types); ``mcap_log`` re-exports them by the old name.

Needs the ``log`` extra (``mcap``, ``mcap-ros2-support``) and the ``ros2`` extra (``cyclonedds``).
"""

from twinnav.runlog.reader import read_log, read_raw, repair_log
from twinnav.runlog.writer import RunLog

__all__ = ["RunLog", "read_log", "read_raw", "repair_log"]
