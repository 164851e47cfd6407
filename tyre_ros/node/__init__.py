"""The ROS 2 node of tyre_ros (``tyre_node``): thin adapters around ``tyre_ros.core``."""
