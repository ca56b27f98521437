"""`ros2 run sentinel_slam_ros sentinel`: the rclpy node of sentinel-slam."""

import sys


def main(argv=None):
    try:
        from sentinel_slam.apps.rclpy_node import main as node_main
        from sentinel_slam.errors import SentinelError
    except ImportError as exc:
        print(f"sentinel: cannot import sentinel_slam ({exc}); pip install 'sentinel-slam' in "
              "the Python environment ROS 2 uses", file=sys.stderr)
        return 2
    try:
        return node_main(argv)
    except SentinelError as exc:
        print(f"sentinel: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
