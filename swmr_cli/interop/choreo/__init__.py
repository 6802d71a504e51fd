"""Choreo's files: trajectories as references and as plans to audit, robot configs as layouts,
plans written as .traj."""
