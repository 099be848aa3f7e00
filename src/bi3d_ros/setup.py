# Metadata and entry points live in setup.cfg; this adds the ament index marker and
# package.xml so colcon builds the package as ament_python.
from setuptools import setup

setup(data_files=[
    ("share/ament_index/resource_index/packages", ["resource/bi3d_ros"]),
    ("share/bi3d_ros", ["package.xml"]),
])
