"""The core (``bi3d``) never reaches ROS: no import of rclpy, bi3d_ros, bi3d_msgs or any ROS
message / middleware package, neither in its source nor transitively when imported."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import bi3d

CORE = Path(bi3d.__file__).parent
# Top-level module names of the ROS layer and of ROS 2's Python packages.
FORBIDDEN_EXACT = {"rclpy", "bi3d_ros", "bi3d_msgs", "launch", "launch_ros", "ros2cli",
                   "ament_index_python", "rosidl_runtime_py", "rpyutils"}
FORBIDDEN_SUFFIXES = ("_msgs", "_srvs", "_interfaces")


def is_ros_module(name: str) -> bool:
    top = name.split(".", 1)[0]
    return (top in FORBIDDEN_EXACT or top.endswith(FORBIDDEN_SUFFIXES)
            or top.startswith(("rcl", "rmw", "rosidl")))


def imported_modules(path: Path) -> set[str]:
    """Every module an import statement in ``path`` names, at any depth (functions too)."""
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
    return names


def test_the_rule_recognises_ros_modules():
    assert all(map(is_ros_module, ["rclpy.node", "bi3d_ros.conversions", "sensor_msgs.msg",
                                   "bi3d_msgs.msg", "rcl_interfaces.msg", "builtin_interfaces",
                                   "rosidl_parser", "ament_index_python.packages"]))
    assert not any(map(is_ros_module, ["rosbags.rosbag2", "bi3d.data.bags", "numpy", "torch",
                                       "pybullet", "ompl"]))


def test_no_core_source_file_imports_ros():
    files = sorted(CORE.rglob("*.py"))
    assert len(files) > 40
    offenders = {str(f.relative_to(CORE)): sorted(filter(is_ros_module, imported_modules(f)))
                 for f in files}
    assert {f: m for f, m in offenders.items() if m} == {}


BLOCKER = r"""
import importlib, importlib.abc, pkgutil, sys
sys.path.insert(0, {tests!r})
from test_core_boundary import is_ros_module

class BlockRos(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path=None, target=None):
        if is_ros_module(name):
            raise ImportError(f"the core imported the ROS module {{name}}")
        return None

sys.meta_path.insert(0, BlockRos())
import bi3d
modules = [m.name for m in pkgutil.walk_packages(bi3d.__path__, "bi3d.")]
for name in modules:
    importlib.import_module(name)
leaked = sorted(m for m in sys.modules if is_ros_module(m))
assert not leaked, leaked
print(len(modules))
"""


def test_every_core_module_imports_with_ros_blocked():
    """Transitively too: each module is imported in a fresh interpreter where importing any
    ROS module raises."""
    code = BLOCKER.format(tests=str(Path(__file__).parent))
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=240)
    assert out.returncode == 0, out.stderr[-3000:]
    assert int(out.stdout.split()[-1]) > 40
