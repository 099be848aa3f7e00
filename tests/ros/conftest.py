"""Before any rclpy context: DDS on loopback and a ROS domain of this test run's own."""

from bi3d_ros.dds import apply_isolated_run_defaults

apply_isolated_run_defaults()
