"""rclpy nodes: thin shells that translate messages and parameters to core calls."""

__all__ = []
