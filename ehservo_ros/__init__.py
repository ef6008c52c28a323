"""ehservo_ros: a ROS 2 stack for a valve-controlled rotary electro-hydraulic servo motor."""

__all__ = ['__version__']

__version__ = '0.1.0'
