"""Run logs: what the twin saw, commanded and decided, as ROS 2-typed MCAP that Foxglove opens.

- ``RunLog``: writes one run incrementally, chunked and zstd-compressed, every mission on one
  wall-clock timeline (``start_mission``): ``/scan``, ``/odom``, ``/tf``, ``/cmd_vel``,
  ``/twin/obstacles``, ``/twin/mode``, ``/twin/events``, ``/twin/lookahead`` and, when used,
  ``/twin/world``, ``/twin/map``, ``/twin/path``, ``/twin/retraining``, ``/twin/teleop``,
  ``/twin/clearance``, ``/twin/virtual_pose``; closing writes the summary and footer.
- ``read_log`` / ``read_raw``: read a log back, decoded or as MCAP records, cut files included.
- ``repair_log``: rewrite a cut log (a kill -9) as a complete, indexed one.

Modules: ``writer`` (``RunLog``), ``reader`` (reading and repair), ``markers`` (twin data as
ROS 2 messages, shared with the live topics), ``schemas`` (the message types), ``info``
(``twinnav log info|repair|layout``; ``LAYOUT``, the shipped Foxglove layout), ``preview``
(``twinnav log preview``, matplotlib); ``mcap_log`` re-exports the old names. docs/FOXGLOVE.md.

Needs the ``log`` extra (``mcap``, ``mcap-ros2-support``, ``zstandard``) and the ``ros2`` extra
(``cyclonedds``).
"""

from twinnav.runlog.reader import read_log, read_raw, repair_log
from twinnav.runlog.writer import RunLog

__all__ = ["RunLog", "read_log", "read_raw", "repair_log"]
