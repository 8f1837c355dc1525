"""ROS 2 link over Cyclone DDS, without a ROS install (needs the ``ros2`` extra: ``cyclonedds``).

- ``Ros2Robot``: the twin's side, a ``twinnav.robots.base.Robot`` reached over ROS 2 topics.
- ``RobotServer``: the robot's side (publishes scans and odometry, obeys cmd_vel, watchdog).
- ``Ros2Config``: topics (Clearpath Husky defaults), domain, QoS; ``write_dds_config`` writes the
  Cyclone XML (loopback-only by default) that ``CYCLONEDDS_URI`` must name before the first
  participant is created.
- ``messages``: the ROS 2 message structs and their conversions; ``bench``: a latency benchmark.
- ``setup``: the CLI's DDS options and their checks; ``node``: what both sides share (and the
  ``ros_discovery_info`` that makes each participant a node ``ros2 node list`` shows).
- ``stack``: what the twin takes from the robot's own stack (``/tf_static``, ``goal_pose``,
  ``/map``, the discovered ``cmd_vel`` type); ``tf``: static frames and scans brought into
  ``base_link``; ``stack_messages``: those message types.
"""

import importlib

# cyclonedds is an optional extra: the names below load on first use, so that
# ``twinnav.robots.ros2.setup`` (the CLI options) imports without it.
_HOMES = {
    "Ros2Robot": "client",
    "RobotBody": "server",
    "RobotServer": "server",
    "Ros2Config": "config",
    "dds_config_xml": "config",
    "domain_id_for_process": "config",
    "use_dds_config": "config",
    "write_dds_config": "config",
}


def __getattr__(name: str):
    if name not in _HOMES:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    return getattr(importlib.import_module(f"{__name__}.{_HOMES[name]}"), name)


__all__ = [
    "RobotBody",
    "RobotServer",
    "Ros2Config",
    "Ros2Robot",
    "dds_config_xml",
    "domain_id_for_process",
    "use_dds_config",
    "write_dds_config",
]
