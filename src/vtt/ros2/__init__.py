"""The host as a ROS 2 node over DDS, without a ROS installation (docs/ros2.md).

:mod:`vtt.ros2.node` runs a task as the node, :mod:`vtt.ros2.dds` speaks DDS as
``rmw_cyclonedds_cpp`` does (the one module that imports Cyclone DDS),
:mod:`vtt.ros2.inputs` checks what the subscriptions ask, :mod:`vtt.ros2.qos` holds
each topic's QoS.
"""

from vtt.errors import require

require("cyclonedds", "ros2")  # says which extra to install, before vtt.ros2.dds needs it
