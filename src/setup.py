# Metadata lives in pyproject.toml. This file adds the ament index marker and package.xml
# so colcon builds the package as ament_python and `ros2 run bi3d <tool>` finds its tools.
from setuptools import setup

setup(
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/bi3d"]),
        ("share/bi3d", ["package.xml"]),
    ],
)
