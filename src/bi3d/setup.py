# Metadata lives in pyproject.toml. This file adds the ament index marker and package.xml so
# colcon also builds the core (as ament_python) and `ros2 run bi3d <tool>` finds its tools;
# a plain `pip install src/bi3d` needs neither and installs no ROS package.
from setuptools import setup

setup(
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/bi3d"]),
        ("share/bi3d", ["package.xml"]),
    ],
)
