"""The MCAP run log by its old name: re-exports of ``writer``, ``reader`` and ``markers``.

``RunLog`` (writing) lives in ``twinnav.runlog.writer``, ``read_log`` / ``read_raw`` /
``repair_log`` in ``twinnav.runlog.reader``, the message builders in ``twinnav.runlog.markers``.
"""

from twinnav.runlog.markers import (
    FAR_COLOR,
    NEAR_COLOR,
    NEAR_DISTANCE,
    OBSTACLE_HEIGHT,
    OBSTACLE_NAMESPACE,
    UNKNOWN_COLOR,
    event_json,
    lookahead_path,
    obstacle_markers,
    odom_transform,
    stamp_to_nanoseconds,
)
from twinnav.runlog.reader import MCAP_MAGIC, complete_length, read_log, read_raw, repair_log
from twinnav.runlog.writer import (
    DEFAULT_CHUNK_SIZE,
    TOPIC_CMD_VEL,
    TOPIC_EVENTS,
    TOPIC_LOOKAHEAD,
    TOPIC_MODE,
    TOPIC_OBSTACLES,
    TOPIC_ODOM,
    TOPIC_SCAN,
    TOPIC_TF,
    TOPIC_TYPES,
    RunLog,
)

__all__ = [
    "DEFAULT_CHUNK_SIZE",
    "FAR_COLOR",
    "MCAP_MAGIC",
    "NEAR_COLOR",
    "NEAR_DISTANCE",
    "OBSTACLE_HEIGHT",
    "OBSTACLE_NAMESPACE",
    "TOPIC_CMD_VEL",
    "TOPIC_EVENTS",
    "TOPIC_LOOKAHEAD",
    "TOPIC_MODE",
    "TOPIC_OBSTACLES",
    "TOPIC_ODOM",
    "TOPIC_SCAN",
    "TOPIC_TF",
    "TOPIC_TYPES",
    "UNKNOWN_COLOR",
    "RunLog",
    "complete_length",
    "event_json",
    "lookahead_path",
    "obstacle_markers",
    "odom_transform",
    "read_log",
    "read_raw",
    "repair_log",
    "stamp_to_nanoseconds",
]
