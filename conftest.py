"""Collection rules for the whole tree (the doctests of src/ and tests/)."""

import importlib.util

# The ROS 2 node's modules import rclpy at the top (they run only inside a ROS 2 process);
# without the ros2 extra there is nothing to collect in them.
collect_ignore_glob = ([] if importlib.util.find_spec("rclpy") is not None else
                       ["src/curvefield/integrations/ros2/node.py", "src/curvefield/integrations/ros2/robot_sim.py"])
