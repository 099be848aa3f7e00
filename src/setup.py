# Shim so colcon's setup.py-based Python package support builds this package too;
# all metadata lives in pyproject.toml.
from setuptools import setup

setup()
