"""Bridges to other robotics software, each an optional extra imported only when used.

- :mod:`curvefield.integrations.rotorpy`: fly a field with RotorPy's multirotor simulator
  (``pip install curvefield[rotorpy]``).
- :mod:`curvefield.integrations.ros2`: a ROS 2 guidance node, ``curvefield ros2 CURVE``
  (``pip install curvefield[ros2]``).

Importing a bridge module never imports its package; the first function that needs the
package does, and raises an ImportError naming the extra to install when it is missing.
"""

__all__ = ["rotorpy", "ros2"]
