"""rclpy layer shared by the bi3d nodes: conversions, QoS, DDS defaults, bags, runners.

``bi3d_ros.conversions`` is the only module that maps between bi3d_msgs / common
interfaces and the numpy types of ``bi3d.types``.
"""
