"""
package.xml is a valid format-3 manifest of an ament_python package with its real dependencies.

rosdep and colcon read it; colcon silently builds a broken manifest as a plain Python package.
"""
from pathlib import Path

import pytest

catkin_pkg = pytest.importorskip('catkin_pkg.package', reason='catkin_pkg comes with colcon-ros')

MANIFEST = Path(__file__).resolve().parent.parent / 'package.xml'


def test_manifest_is_format_3_ament_python():
    package = catkin_pkg.parse_package(str(MANIFEST))
    assert package.name == 'arm_ftc' and package.package_format == 3
    assert package.get_build_type() == 'ament_python'
    run = {d.name for d in package.exec_depends}
    assert {'rclpy', 'sensor_msgs', 'std_msgs', 'rosgraph_msgs', 'builtin_interfaces',
            'python3-numpy', 'python3-yaml', 'python3-matplotlib'} <= run
    assert 'python3-pytest' in {d.name for d in package.test_depends}
