"""An operator on ROS 2: a ``geometry_msgs/Twist`` on ``twin/teleop`` steers the virtual robot.

``Ros2Human`` implements the twin's ``HumanInput`` protocol, like the keyboard operator, with the
same rules (:mod:`twinnav.human.teleop`): a moving command engages the human while retraining
allows one; each Twist refreshes the command and, when none has come for ``KEY_TIMEOUT``
(0.5 s), the command drops to zero while the human keeps the controls; ``twin/teleop/hand_back``
(``std_msgs/Empty``, or a ``std_msgs/Bool`` true on ``twin/teleop/hand_back_bool``) gives them back
to the agent. Speeds are clamped to the keys' own (``PAPER_LINEAR`` m/s, ``PAPER_ANGULAR``
rad/s), and ``linear.x``/``angular.z`` are taken in REP 103 signs, as the robot's ``cmd_vel``.

So teleop_twist_keyboard and teleop_twist_joy drive the twin when remapped:
``ros2 run teleop_twist_keyboard teleop_twist_keyboard --ros-args``
``-r cmd_vel:=/a200_0000/twin/teleop``.
The topics are under the robot's namespace; Twist QoS is ROS's default (reliable, keep last 10),
and a best-effort publisher is not heard (the reader is reliable).
"""

from __future__ import annotations

import math
import threading
import time

from twinnav.human.keys import PAPER_ANGULAR, PAPER_LINEAR
from twinnav.human.teleop import KEY_TIMEOUT, STATUS_HUMAN_ENABLED
from twinnav.robots.ros2.config import DEFAULT_QOS, Ros2Config
from twinnav.robots.ros2.messages import Twist, check_twist, twist_to_velocity
from twinnav.robots.ros2.node import MAX_IDLE_WAIT, DropLog, Node, logger
from twinnav.robots.ros2.stack_messages import Bool, Empty

TELEOP_TOPIC = "twin/teleop"
HAND_BACK_TOPIC = "twin/teleop/hand_back"
HAND_BACK_BOOL_TOPIC = "twin/teleop/hand_back_bool"
ENGAGE_THRESHOLD = 1e-3  # [m/s or rad/s] a twist below this in both does not take over


class Ros2Human:
    """A human steering over ROS 2 (a HumanInput); ``close()`` leaves the DDS domain."""

    realtime = True  # a person drives at the robot's own pace

    def __init__(
        self,
        config: Ros2Config | None = None,
        *,
        max_linear: float = PAPER_LINEAR,
        max_angular: float = PAPER_ANGULAR,
        timeout: float = KEY_TIMEOUT,
        clock=time.monotonic,
    ) -> None:
        self.config = config or Ros2Config()
        self.max_linear, self.max_angular = float(max_linear), float(max_angular)
        self.timeout = float(timeout)
        self._clock = clock
        self._lock = threading.Lock()
        self._enabled = False  # the twin enables it while retraining
        self._engaged = False
        self._last: tuple[float, float] | None = None
        self._last_time = -math.inf  # [s] clock time of the last twist
        self._human_steps = 0
        self.received = 0  # twists taken
        self.rejected = 0  # twists that came while human input was disabled
        self._status: dict = {}
        self._drops = DropLog(logger)
        self._node = Node(self.config, self._drops, name="twinnav_teleop")
        self.topics = {
            "teleop": self.config.topic(TELEOP_TOPIC),
            "hand_back": self.config.topic(HAND_BACK_TOPIC),
            "hand_back_bool": self.config.topic(HAND_BACK_BOOL_TOPIC),
        }
        self._twist = self._node.reader(self.topics["teleop"], Twist, DEFAULT_QOS)
        self._empty = self._node.reader(self.topics["hand_back"], Empty, DEFAULT_QOS)
        self._bool = self._node.reader(self.topics["hand_back_bool"], Bool, DEFAULT_QOS)
        self._closed = False
        self._thread = threading.Thread(target=self._loop, name="twinnav-ros2-teleop", daemon=True)
        self._thread.start()

    # -- HumanInput ----------------------------------------------------------------------------

    @property
    def engaged(self) -> bool:
        with self._lock:
            return self._engaged

    def command(self, now: float | None = None) -> tuple[float, float] | None:
        """The human's (v, omega) for one control step; ``None`` while the agent drives.

        Time is this operator's own clock (twists are stamped on arrival), as the keyboard's.
        """
        t = self._clock()
        with self._lock:
            if not self._engaged:
                return None
            self._human_steps += 1
            if self._last is None or t - self._last_time >= self.timeout:
                return (0.0, 0.0)
            return self._last

    def notify(self, status: dict) -> None:
        with self._lock:
            self._status = {k: v for k, v in status.items() if k != "obstacles"}
            if STATUS_HUMAN_ENABLED in status:
                self._enabled = bool(status[STATUS_HUMAN_ENABLED])
                if not self._enabled:
                    self._release()

    @property
    def human_steps(self) -> int:
        with self._lock:
            return self._human_steps

    @property
    def status(self) -> dict:
        with self._lock:
            return dict(self._status)

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._node.guard.set(True)
        self._thread.join()
        del self._twist, self._empty, self._bool
        self._node.close()

    # -- input ---------------------------------------------------------------------------------

    def take_twist(self, v: float, omega: float) -> bool:
        """One Twist's (v, omega) as received; returns whether it was taken."""
        v = min(max(v, -self.max_linear), self.max_linear)
        omega = min(max(omega, -self.max_angular), self.max_angular)
        moving = abs(v) > ENGAGE_THRESHOLD or abs(omega) > ENGAGE_THRESHOLD
        with self._lock:
            if not self._enabled:
                self.rejected += 1
                return False
            if not (self._engaged or moving):
                return False  # a zero twist (a released joystick) does not take over
            self._engaged = True
            self._last = (float(v), float(omega))
            self._last_time = self._clock()
            self.received += 1
            return True

    def hand_back(self) -> None:
        """Give the controls back to the agent (what the hand-back topics do)."""
        with self._lock:
            self._release()

    def _release(self) -> None:  # caller holds the lock
        self._engaged = False
        self._last = None
        self._last_time = -math.inf

    def _on_twist(self, msg: Twist) -> None:
        reason = check_twist(msg)
        if reason:
            self._drops.drop(f"teleop/{reason}")
            return
        self.take_twist(*twist_to_velocity(msg))

    def _on_bool(self, msg: Bool) -> None:
        if msg.data:
            self.hand_back()

    def _loop(self) -> None:
        while not self._closed:
            try:
                self._node.wait(1.0)
                if self._closed:
                    return
                self._node.drain(self._twist, "teleop", self._on_twist)
                self._node.drain(self._empty, "hand_back", lambda _msg: self.hand_back())
                self._node.drain(self._bool, "hand_back_bool", self._on_bool)
            except Exception as exc:  # keep listening whatever happens to one turn
                self._drops.drop("teleop/receive_error", repr(exc))
                time.sleep(MAX_IDLE_WAIT)
