"""Plan files: the writer (CSV, JSON), the header, the formats (Choreo .traj, ROS 2), and the
closed loop into a file that swmr plan runs."""
