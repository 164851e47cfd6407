"""tyre_ros: physical brush and Magic Formula tyre models for ROS 2."""

__version__ = '0.1.0'
