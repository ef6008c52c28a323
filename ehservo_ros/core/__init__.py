"""
Functional core: physics, control laws, signals, metrics and identification.

Only numpy and scipy are used here: no rclpy, no message types, no ROS logging.
"""

__all__ = []
