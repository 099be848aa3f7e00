"""Shared test setup. ROS-free: the core's tests (tests/unit) run without any ROS wheel;
tests/ros and tests/integration set up DDS in their own conftest."""
