"""Helpers the multi-process node tests share: a private rclpy context and spinning."""

import time

__all__ = ['private_node', 'spin_until']


def private_node(name):
    """
    Yield ``(node, executor)`` in a private rclpy context; clean up afterwards.

    A generator, for use as the body of a pytest fixture.
    """
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def spin_until(executor, cond, timeout, period=0.02):
    """Spin until ``cond()`` holds or ``timeout`` [s] passes; return ``cond()``."""
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=period)
    return cond()
