"""Where a command finds the robot on ROS 2: the DDS options and the Cyclone config they imply.

``add_ros2_arguments`` adds ``--domain-id``, ``--namespace``, ``--twist-stamped``, the topic
names (``--scan-topic``, ``--odom-topic``, ``--cmd-topic``, ``--goal-topic``,
``--tf-static-topic``), ``--ros-distro``, ``--loopback``/``--interface`` and ``--peer`` to a
parser; ``ros2_setup(args)`` checks them (a
domain id outside 0..232, an interface this machine does not have, a bad namespace: one
``UserError`` line, before any DDS participant exists) and, for ``--loopback``/``--interface``,
writes the Cyclone XML and points ``CYCLONEDDS_URI`` at it.

The XML is ``twinnav-cyclonedds-<pid>-<random>.xml`` in the temp folder. It is removed when the
context exits (normally or by an exception), at interpreter exit (``atexit``), and on SIGTERM or
SIGHUP, which the context turns into ``SystemExit`` while no other handler is installed. A file
whose process died without any of these (``kill -9``) is removed by the next ``ros2_setup`` on
the machine, which deletes every such file whose pid is no longer running.

This module imports without ``cyclonedds`` (a parser can add the options on any install); the
functions that need it raise ``UserError`` naming the ``ros2`` extra when it is missing.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import os
import re
import signal
import socket
import tempfile
import threading
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TYPE_CHECKING

from twinnav.errors import UserError

if TYPE_CHECKING:  # config needs cyclonedds, an optional extra: imported where it is used
    from twinnav.robots.ros2.config import Ros2Config

XML_PREFIX = "twinnav-cyclonedds-"
MAX_DOMAIN_ID = 232  # DDS: 7400 + 250 * id + offsets must stay a valid UDP port
_XML_NAME = re.compile(rf"^{XML_PREFIX}(\d+)-[A-Za-z0-9_]+\.xml$")
_EXIT_SIGNALS = ("SIGTERM", "SIGHUP")


def add_ros2_arguments(
    parser: argparse.ArgumentParser, domain_id: Callable[[str], int] = int,
    interface: Callable[[str], str] = str,
) -> None:  # fmt: skip
    """``--domain-id``, ``--namespace``, ``--twist-stamped``, the topic names, ``--ros-distro``,
    ``--loopback``/``--interface``, ``--peer``: where the robot is on ROS 2 (``domain_id``,
    ``interface``: the values' parsers)."""
    g = parser.add_argument_group("ROS 2 / DDS")
    g.add_argument(
        "--domain-id", type=domain_id, default=None,
        help="ROS_DOMAIN_ID of the robot, 0..232 (default: $ROS_DOMAIN_ID, else 0)",
    )  # fmt: skip
    g.add_argument(
        "--namespace", default=None,
        help="the robot's ROS namespace, Clearpath's /a200_<serial> (default /a200_0000)",
    )  # fmt: skip
    g.add_argument(
        "--twist-stamped", action="store_true",
        help="cmd_vel carries geometry_msgs/TwistStamped (newer Clearpath releases), not Twist; "
        "without it the twin takes the type the robot's cmd_vel subscriber has",
    )  # fmt: skip
    for option, _field, default, what in _TOPIC_OPTIONS:
        g.add_argument(option, default=None, metavar="TOPIC",
                       help=f"the {what} topic, under the namespace unless it starts with / "
                            f"(default {default})")  # fmt: skip
    g.add_argument(
        "--ros-distro", choices=["humble", "jazzy"], default="humble",
        help="ROS 2 distribution of the other nodes: the ros_discovery_info layout that makes "
        "`ros2 node list` show this process (default humble)",
    )  # fmt: skip
    where = g.add_mutually_exclusive_group()
    where.add_argument(
        "--loopback", action="store_true",
        help="keep DDS on this host: write and use a loopback-only Cyclone config (no multicast)",
    )  # fmt: skip
    where.add_argument(
        "--interface", metavar="IFACE", type=interface,
        help="bind DDS to this network interface (eth0, wlan0), multicast discovery unless --peer",
    )  # fmt: skip
    g.add_argument(
        "--peer", action="append", default=[], metavar="ADDR",
        help="unicast discovery peer (the other machine's address); repeatable; with --interface",
    )  # fmt: skip


# option, Ros2Config field, default shown in --help, what the topic carries
_TOPIC_OPTIONS = (
    ("--scan-topic", "scan_topic", "sensors/lidar2d_0/scan", "sensor_msgs/LaserScan"),
    ("--odom-topic", "odom_topic", "platform/odom", "nav_msgs/Odometry"),
    ("--cmd-topic", "cmd_vel_topic", "cmd_vel", "velocity command"),
    ("--goal-topic", "goal_topic", "/goal_pose", "geometry_msgs/PoseStamped goal"),
    ("--tf-static-topic", "tf_static_topic", "/tf_static", "static TF (lidar mount)"),
)


def network_interfaces() -> list[str]:
    """The names of this machine's network interfaces (``lo``, ``eth0``, ...)."""
    return [name for _, name in socket.if_nameindex()]


def check_interface(name: str) -> None:
    """``UserError`` unless ``name`` is a network interface of this machine."""
    names = network_interfaces()
    if name not in names:
        raise UserError(
            f"--interface {name!r}: no such network interface on this machine"
            f" (it has: {', '.join(names) or 'none'})"
        )


def check_domain_id(domain_id: int, where: str = "--domain-id") -> int:
    """``domain_id`` if it is in 0..232, else ``UserError`` naming ``where``."""
    if isinstance(domain_id, bool) or not isinstance(domain_id, int):
        raise UserError(f"{where} must be an integer in 0..{MAX_DOMAIN_ID}, got {domain_id!r}")
    if not 0 <= domain_id <= MAX_DOMAIN_ID:
        raise UserError(f"{where} must be in 0..{MAX_DOMAIN_ID} (DDS ports), got {domain_id}")
    return domain_id


def _config_module():
    """``twinnav.robots.ros2.config``, or ``UserError`` when the ``ros2`` extra is missing."""
    try:
        from twinnav.robots.ros2 import config
    except ModuleNotFoundError as exc:
        if exc.name != "cyclonedds":
            raise
        raise UserError("ROS 2 needs cyclonedds: pip install 'twinnav[ros2]'") from None
    return config


def config_from_args(args: argparse.Namespace) -> Ros2Config:
    """The checked ``Ros2Config`` of ``add_ros2_arguments``' options (missing ones: defaults)."""
    config = _config_module()
    domain_id = getattr(args, "domain_id", None)
    if domain_id is None:
        raw = os.environ.get("ROS_DOMAIN_ID", "").strip()
        try:
            domain_id = int(raw) if raw else 0
        except ValueError:
            raise UserError(f"ROS_DOMAIN_ID={raw[:40]!r} is not an integer") from None
        check_domain_id(domain_id, "ROS_DOMAIN_ID")
    check_domain_id(domain_id)
    namespace = getattr(args, "namespace", None) or config.HUSKY_NAMESPACE
    topics = {}
    for option, field, _default, _what in _TOPIC_OPTIONS:
        value = getattr(args, option[2:].replace("-", "_"), None)
        if value is not None:
            try:
                config.resolve_topic(namespace, value)
            except ValueError as exc:
                raise UserError(f"{option} {value!r}: {exc}") from None
            topics[field] = value
    try:
        return config.Ros2Config(
            namespace=namespace, domain_id=domain_id,
            twist_stamped=True if getattr(args, "twist_stamped", False) else None,
            distro=getattr(args, "ros_distro", None) or "humble", **topics,
        )  # fmt: skip
    except ValueError as exc:
        raise UserError(f"--namespace {namespace!r}: {exc}") from None


def remove_stale_configs(folder: str | os.PathLike | None = None) -> list[Path]:
    """Delete ``twinnav-cyclonedds-<pid>-*.xml`` files of processes that no longer run.

    ``folder`` defaults to the temp folder. Returns the paths removed.
    """
    removed = []
    for path in Path(folder or tempfile.gettempdir()).glob(f"{XML_PREFIX}*.xml"):
        match = _XML_NAME.match(path.name)
        if match is None or _pid_alive(int(match.group(1))):
            continue
        with contextlib.suppress(OSError):
            path.unlink()
            removed.append(path)
    return removed


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return True  # someone else's process (or a name we did not write): leave it
    return True


def _exit_on_signal(signum, _frame) -> None:
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def _signals_exit() -> Iterator[None]:
    """While inside: SIGTERM/SIGHUP raise ``SystemExit`` (so ``finally`` runs) where unhandled."""
    installed = {}
    if threading.current_thread() is threading.main_thread():
        for name in _EXIT_SIGNALS:
            signum = getattr(signal, name, None)
            if signum is not None and signal.getsignal(signum) is signal.SIG_DFL:
                installed[signum] = signal.signal(signum, _exit_on_signal)
    try:
        yield
    finally:
        for signum, handler in installed.items():
            if signal.getsignal(signum) is _exit_on_signal:
                signal.signal(signum, handler)


@contextlib.contextmanager
def dds_config_file(interface: str, **options) -> Iterator[str]:
    """Write the Cyclone XML for ``interface`` to a per-process temp file; yields its URI.

    The file goes when the context exits, at interpreter exit, or with SIGTERM/SIGHUP (see the
    module doc); files left by dead processes are swept first.
    """
    remove_stale_configs()
    fd, name = tempfile.mkstemp(prefix=f"{XML_PREFIX}{os.getpid()}-", suffix=".xml")
    os.close(fd)
    path = Path(name)

    def remove() -> None:
        path.unlink(missing_ok=True)

    atexit.register(remove)
    try:
        with _signals_exit():
            yield _config_module().write_dds_config(path, interface, **options)
    finally:
        remove()
        atexit.unregister(remove)


@contextlib.contextmanager
def ros2_setup(args: argparse.Namespace) -> Iterator[tuple[Ros2Config, str | None]]:
    """The ``Ros2Config`` of ``add_ros2_arguments``' options, with the Cyclone config in place.

    Options missing from ``args`` take their defaults, so a parser that defines only
    ``--domain-id`` and ``--namespace`` works too. Bad values raise ``UserError`` first.

    With ``--loopback`` or ``--interface`` a Cyclone XML is written to a temporary file and
    ``CYCLONEDDS_URI`` set to it (restored, and the file removed, on exit); otherwise the
    environment's ``CYCLONEDDS_URI`` (or Cyclone's default: multicast on the default interface)
    applies. Yields ``(config, note)``, ``note`` saying which DDS config is in use. Enter it
    before the first DDS participant of the process is created.
    """
    config = config_from_args(args)
    loopback = bool(getattr(args, "loopback", False))
    interface = getattr(args, "interface", None)
    peers = list(getattr(args, "peer", None) or [])
    if peers and not interface:
        raise UserError("--peer needs --interface (with --loopback the peer is 127.0.0.1)")
    if not (loopback or interface):
        yield config, os.environ.get("CYCLONEDDS_URI") or "Cyclone default (multicast)"
        return
    interface = "lo" if loopback else interface
    check_interface(interface)
    options = {"peers": peers, "multicast": False} if peers else {}
    if interface != "lo" and not peers:
        options = {"multicast": True}
    previous = os.environ.get("CYCLONEDDS_URI")
    try:
        with dds_config_file(interface, **options) as uri:
            os.environ["CYCLONEDDS_URI"] = uri
            how = "loopback only" if interface == "lo" else f"interface {interface}"
            yield config, f"{how} ({uri})"
    finally:
        if previous is None:
            os.environ.pop("CYCLONEDDS_URI", None)
        else:
            os.environ["CYCLONEDDS_URI"] = previous
