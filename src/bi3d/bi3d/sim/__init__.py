"""ROS-free bimanual simulator: scene, cameras, tasks, scripted experts."""
