"""Test-session rules: DDS on loopback and a private ROS domain per test run."""

import os

import pytest
from rosutil import private_node

# Before anything can import rclpy: loopback discovery, unless the caller chose otherwise.
os.environ.setdefault('ROS_AUTOMATIC_DISCOVERY_RANGE', 'LOCALHOST')
if not os.environ.get('ROS_DOMAIN_ID'):
    # 1..101 (valid for Fast DDS on one host); the pid keeps parallel runs apart.
    os.environ['ROS_DOMAIN_ID'] = str(1 + os.getpid() % 101)


@pytest.fixture
def ros():
    """Yield a test node and its executor in a private rclpy context."""
    yield from private_node('test_driver')
