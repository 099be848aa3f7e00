"""Before any rclpy context: DDS on loopback and a ROS domain of this test run's own."""

from bi3d_ros.dds import apply_test_defaults

apply_test_defaults()
