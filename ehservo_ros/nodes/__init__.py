"""
rclpy nodes: thin shells that translate messages and parameters to core calls.

Importing this package applies the loopback rule (``ehservo_ros.rosenv.ensure_loopback``)
before any node module imports rclpy.
"""

from ehservo_ros.rosenv import ensure_loopback

ensure_loopback()

__all__ = []
