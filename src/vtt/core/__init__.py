"""Core: the backend seam, its typed records, the runner, the logs and the ROS 2 message layer."""
