"""
rclpy nodes: thin shells that translate messages and parameters to core calls.

Importing this package applies the loopback rule (``ehservo_ros.rosenv.ensure_loopback``)
before any node module imports rclpy, and makes SIGUSR1 dump every thread's stack to stderr.
"""

import faulthandler
import signal

from ehservo_ros.rosenv import ensure_loopback

ensure_loopback()
# a node that does not stop can be asked where it hangs (procs.stop sends this before SIGKILL)
try:
    faulthandler.register(signal.SIGUSR1, all_threads=True)
except (OSError, ValueError, RuntimeError):
    # stderr is not a real file (e.g. captured by pytest in-process): no stack dumps then
    pass

__all__ = []
