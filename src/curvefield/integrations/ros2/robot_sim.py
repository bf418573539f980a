"""A small robot simulator node for the guidance node's tests and examples (rclpy).

Three robots, each publishing its state at ``rate`` (50-100 Hz) and applying the last
command it received (held between commands, as a motor driver does):

- ``holonomic``: ``x' = v``, ``v`` the Twist's linear part (2-D or 3-D); state on
  nav_msgs/Odometry;
- ``unicycle``: ``x' = v cos theta``, ``y' = v sin theta``, ``theta' = omega``, from the
  Twist's ``linear.x`` and ``angular.z``; state on nav_msgs/Odometry (heading in the
  orientation's quaternion);
- ``joints``: ``q' = qdot``, from a std_msgs/Float64MultiArray; state on
  sensor_msgs/JointState.

Each step integrates exactly over the elapsed time (the command is constant between
steps: the integrator is exact, the unicycle is integrated by its closed-form arc).

Run it alone (``python -m curvefield.integrations.ros2.robot_sim --robot unicycle
--x0=2,0,0``) or in a process of one's own (:class:`RobotSim`, as the tests do).
"""

from __future__ import annotations

import argparse
import math
import threading
import time

import numpy as np
import rclpy
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

__all__ = ["unicycle_step", "RobotSim", "main"]

_MAX_STEP = 0.1  # s: a longer gap between steps (a stalled process) is integrated as this


def unicycle_step(x: float, y: float, theta: float, v: float, omega: float, dt: float):
    """The unicycle's exact motion over ``dt`` at constant ``(v, omega)`` (an arc, or a line).

    Examples
    --------
    A quarter turn on the unit circle from (1, 0) heading up:

    >>> [round(c, 12) for c in unicycle_step(1.0, 0.0, math.pi / 2, 1.0, 1.0, math.pi / 2)]
    [0.0, 1.0, 3.14159265359]
    """
    if abs(omega) < 1e-9:
        return x + v * dt * math.cos(theta), y + v * dt * math.sin(theta), theta
    th = theta + omega * dt
    r = v / omega
    return x + r * (math.sin(th) - math.sin(theta)), y - r * (math.cos(th) - math.cos(theta)), th


class RobotSim(Node):
    """The simulated robot. ``state`` (a copy) is its position (and heading for the unicycle).

    Attributes read by tests: ``commands`` (the commands received, with their monotonic
    times, capped at the newest ``keep``), ``publishing`` (False pauses the state
    messages, to starve the guidance node).
    """

    def __init__(self, robot: str, x0, *, rate: float = 50.0, odom: str = "/odom", cmd: str = "/cmd_vel",
                 frame: str = "odom", joint_names=(), keep: int = 20_000, name: str = "robot_sim", context=None):
        super().__init__(name, context=context)
        if robot not in ("holonomic", "unicycle", "joints"):
            raise ValueError(f"robot must be 'holonomic', 'unicycle' or 'joints', got {robot!r}")
        if not 1.0 <= rate <= 1000.0:
            raise ValueError(f"rate must be in [1, 1000] Hz, got {rate!r}")
        self.robot = robot
        self._x = np.array(x0, dtype=float)
        if robot == "unicycle" and self._x.shape != (3,):
            raise ValueError(f"x0 of a unicycle is (x, y, theta), got {self._x.tolist()}")
        if robot == "joints" and len(joint_names) != self._x.size:
            raise ValueError(f"joint_names must name the {self._x.size} joints of x0, got {list(joint_names)}")
        self._u = np.zeros(2 if robot == "unicycle" else self._x.size)
        self._frame = frame
        self._joint_names = list(joint_names)
        self._lock = threading.Lock()
        self._keep = keep
        self.commands: list[tuple[float, np.ndarray]] = []
        self.publishing = True
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        if robot == "joints":
            self._pub = self.create_publisher(JointState, odom, qos)
            self.create_subscription(Float64MultiArray, cmd, self._on_joints, qos)
        else:
            self._pub = self.create_publisher(Odometry, odom, qos)
            self.create_subscription(Twist, cmd, self._on_twist, qos)
        self._t = time.monotonic()
        self.create_timer(1.0 / rate, self._step)

    @property
    def state(self) -> np.ndarray:
        with self._lock:
            return self._x.copy()

    def last_command(self):
        with self._lock:
            return None if not self.commands else (self.commands[-1][0], self.commands[-1][1].copy())

    def command_times(self) -> list[float]:
        with self._lock:
            return [t for t, _ in self.commands]

    def _record(self, u: np.ndarray) -> None:
        with self._lock:
            self._u = u
            self.commands.append((time.monotonic(), u))
            if len(self.commands) > self._keep:
                del self.commands[: len(self.commands) - self._keep]

    def _on_twist(self, msg: Twist) -> None:
        if self.robot == "unicycle":
            self._record(np.array([msg.linear.x, msg.angular.z]))
        else:
            self._record(np.array([msg.linear.x, msg.linear.y, msg.linear.z])[: self._x.size])

    def _on_joints(self, msg: Float64MultiArray) -> None:
        u = np.array(msg.data, dtype=float)
        if u.shape == self._x.shape:  # a command of the wrong length is ignored, as a controller does
            self._record(u)

    def _step(self) -> None:
        now = time.monotonic()
        with self._lock:
            dt = min(now - self._t, _MAX_STEP)
            self._t = now
            if self.robot == "unicycle":
                self._x = np.array(unicycle_step(self._x[0], self._x[1], self._x[2], self._u[0], self._u[1], dt))
            else:
                self._x = self._x + dt * self._u
            x = self._x.copy()
        if self.publishing:
            self._publish(x)

    def _publish(self, x: np.ndarray) -> None:
        if self.robot == "joints":
            msg = JointState()
            msg.header.stamp = self.get_clock().now().to_msg()
            msg.name = self._joint_names
            msg.position = x.tolist()
            self._pub.publish(msg)
            return
        msg = Odometry()
        msg.header.stamp = self.get_clock().now().to_msg()
        msg.header.frame_id = self._frame
        p = msg.pose.pose.position
        if self.robot == "unicycle":
            p.x, p.y = float(x[0]), float(x[1])
            msg.pose.pose.orientation.z, msg.pose.pose.orientation.w = math.sin(x[2] / 2), math.cos(x[2] / 2)
        else:
            p.x, p.y = float(x[0]), float(x[1])
            p.z = float(x[2]) if x.size == 3 else 0.0
            msg.pose.pose.orientation.w = 1.0
        self._pub.publish(msg)


def main(argv=None) -> int:
    """``python -m curvefield.integrations.ros2.robot_sim``: run one simulated robot until Ctrl-C."""
    parser = argparse.ArgumentParser(prog="python -m curvefield.integrations.ros2.robot_sim",
                                     description="A simulated robot for curvefield's guidance node.")
    parser.add_argument("--robot", choices=("holonomic", "unicycle", "joints"), default="holonomic")
    parser.add_argument("--x0", required=True, help="the start: x,y[,z]; unicycle x,y,theta; joints q1,q2,...")
    parser.add_argument("--rate", type=float, default=50.0, help="state messages per second (default: 50)")
    parser.add_argument("--odom", default=None, help="state topic (default: /odom; joints: /joint_states)")
    parser.add_argument("--cmd", default=None, help="command topic (default: /cmd_vel; joints: "
                                                    "/velocity_controller/commands)")
    parser.add_argument("--frame", default="odom")
    parser.add_argument("--joint-names", default="", help="joints: a,b,...")
    args = parser.parse_args(argv)
    joints = args.robot == "joints"
    x0 = [float(v) for v in args.x0.split(",")]
    rclpy.init()
    node = RobotSim(args.robot, x0, rate=args.rate, odom=args.odom or ("/joint_states" if joints else "/odom"),
                    cmd=args.cmd or ("/velocity_controller/commands" if joints else "/cmd_vel"), frame=args.frame,
                    joint_names=[n for n in args.joint_names.split(",") if n])
    try:
        rclpy.spin(node)
    except KeyboardInterrupt:
        pass
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
