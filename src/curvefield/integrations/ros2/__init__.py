"""ROS 2: the guidance node ``curvefield_guidance`` (``curvefield ros2 CURVE``).

- :mod:`~curvefield.integrations.ros2.laws`: the pure parts, without rclpy: the
  unicycle law, the yaw of a quaternion, the layout of ``~/state``, latency percentiles.
- :mod:`~curvefield.integrations.ros2.node`: the node (rclpy).
- :mod:`~curvefield.integrations.ros2.robot_sim`: a small robot simulator node (a
  holonomic integrator, a unicycle, joint integrators) for tests and examples.
- :mod:`~curvefield.integrations.ros2.command`: the arguments of ``curvefield ros2``.

Importing this package never imports rclpy (``pip install curvefield[ros2]``); the node
and the simulator do. :func:`loopback_profile` is the Fast DDS profile that keeps every
socket on 127.0.0.1, for tests, examples and CI.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["loopback_profile", "NODE_NAME"]

#: The guidance node's name: its topics ``~/path`` and ``~/state`` are under it.
NODE_NAME = "curvefield_guidance"


def loopback_profile() -> Path:
    """The path of the loopback-only Fast DDS profile shipped with the package.

    Point ``FASTDDS_DEFAULT_PROFILES_FILE`` at it (and pick a random ``ROS_DOMAIN_ID``)
    before a process starts ROS 2: every socket is then bound to 127.0.0.1 and discovery
    is unicast on loopback, so nothing leaves the machine. A real robot leaves the
    variable unset, or points it at its own profile.

    Examples
    --------
    >>> loopback_profile().name, loopback_profile().is_file()
    ('fastdds_loopback.xml', True)
    """
    return Path(__file__).with_name("fastdds_loopback.xml")
