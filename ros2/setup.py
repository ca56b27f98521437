"""colcon / ament_python package wrapping the sentinel-slam rclpy node.

The sentinel-slam Python package itself is installed with pip (it is not a ROS package):
    pip install 'sentinel-slam'        # in the Python environment ROS 2 uses
"""

from glob import glob

from setuptools import setup

package_name = "sentinel_slam_ros"

setup(
    name=package_name,
    version="0.1.0",
    packages=[package_name],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/launch", glob("launch/*.launch.py")),
        (f"share/{package_name}/config", glob("config/*.yaml")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="sentinel-slam maintainers",
    maintainer_email="sentinel-slam@example.org",
    description="SENTINEL scan gating before slam_toolbox (rclpy node)",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sentinel = sentinel_slam_ros.node:main",
        ],
    },
)
