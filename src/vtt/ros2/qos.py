"""The ROS 2 QoS of each topic of the node, as data (docs/ros2.md prints this table).

Each profile is what a ROS 2 Jazzy node on ``rmw_cyclonedds_cpp`` would use for
that topic, so that ROS tools match it with their defaults: the default publisher
profile (reliable, volatile, keep-last 10) for the robot's state, tf2's
broadcaster (keep-last 100) for ``/tf``, ROS's clock publisher (best effort,
keep-last 1) for ``/clock``, and rmw's own ``ros_discovery_info`` profile
(reliable, transient local, keep-last 1).
"""

from __future__ import annotations

from typing import NamedTuple


class Profile(NamedTuple):
    """One QoS profile.

    Attributes:
        reliable: Reliable (True) or best effort (False).
        depth: Keep-last history depth [samples].
        transient_local: Late joiners get the last ``depth`` samples (else volatile).
    """

    reliable: bool
    depth: int
    transient_local: bool = False

    def describe(self) -> str:
        return (
            f"{'reliable' if self.reliable else 'best effort'}, "
            f"{'transient local' if self.transient_local else 'volatile'}, keep-last {self.depth}"
        )


#: rclcpp's default publisher and subscription profile.
DEFAULT = Profile(reliable=True, depth=10)
#: tf2_ros's TransformBroadcaster.
TF = Profile(reliable=True, depth=100)
#: ROS's clock publisher (rclcpp TimeSource's ClockQoS).
CLOCK = Profile(reliable=False, depth=1)
#: rmw_cyclonedds_cpp's ros_discovery_info writer.
DISCOVERY = Profile(reliable=True, depth=1, transient_local=True)


def profile(topic: str) -> Profile:
    """The profile of ROS topic ``topic`` (``/tf``, ``/clock``, anything else the default)."""
    return {"/tf": TF, "/clock": CLOCK}.get(topic, DEFAULT)
