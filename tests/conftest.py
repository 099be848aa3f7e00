"""Shared test setup: DDS stays on loopback and each test run gets its own ROS domain."""

from __future__ import annotations

import os

from bi3d_ros.dds import apply_network_defaults

# Before any rclpy context exists: the same defaults the scripts and nodes apply.
apply_network_defaults()
# A domain of our own, so concurrent test runs on this machine never see each other.
os.environ.setdefault("ROS_DOMAIN_ID", str(100 + os.getpid() % 100))
