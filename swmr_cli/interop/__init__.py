"""Readers and writers of other tools' files: Choreo trajectories and configs, ROS 2 messages."""
