"""ROS 2 shapes of a plan: trajectory_msgs/JointTrajectory and nav_msgs/Path as JSON."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..terms import Array

#: Version of the JSON document :func:`ros_text` writes.
ROS_FORMAT = 1


def stamp(seconds: float) -> dict[str, int]:
    """builtin_interfaces/Duration (or Time) ``{sec, nanosec}`` for ``seconds`` >= 0."""
    ns = round(float(seconds) * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def joint_names(wheel_names: Sequence[str]) -> list[str]:
    """``<wheel>_steer`` for every wheel, then ``<wheel>_drive`` for every wheel."""
    return [f"{w}_steer" for w in wheel_names] + [f"{w}_drive" for w in wheel_names]


def ros_text(
    t: Array,
    poses: Array,
    angles: Array,
    speeds: Array,
    wheel_names: Sequence[str],
    wheel_radius: float,
    frame_id: str = "odom",
    base_frame_id: str = "base_link",
) -> str:
    """A plan as ROS 2 message-shaped JSON.

    ``joint_trajectory`` is a trajectory_msgs/JointTrajectory: per plan row one point with
    positions = steer angles [rad] then drive wheel rotation angles [rad] (0 at the start,
    integrated from speed / wheel_radius, each speed held over its period), velocities = steer
    rates (angle_(k+1) - angle_k) / tau then wheel angular speeds speed_k / wheel_radius
    [rad/s] (both over the period that starts at the point; 0 steer rate at the last point),
    time_from_start from the first row. ``path`` is a nav_msgs/Path of the chassis poses in
    ``frame_id``, stamped with the same times from the start, orientation a yaw quaternion.

    Args:
        t: Times, shape (T+1,) [s].
        poses: World poses (x, y, psi), shape (T+1, 3) [m, m, rad].
        angles: Steering angles, shape (T+1, N) [rad].
        speeds: Signed wheel ground speeds, shape (T+1, N) [m/s].
        wheel_names: Wheel names in layout order.
        wheel_radius: Drive wheel radius [m].
        frame_id: Frame of the path (world-fixed).
        base_frame_id: Frame of the joint trajectory (the robot).
    """
    t = np.asarray(t, dtype=float) - float(t[0])
    h = np.diff(t)
    spin = np.asarray(speeds, dtype=float) / wheel_radius
    drive = np.zeros_like(spin)
    drive[1:] = np.cumsum(spin[:-1] * h[:, None], axis=0)
    steer_rate = np.zeros_like(spin)
    steer_rate[:-1] = np.diff(angles, axis=0) / h[:, None]
    positions = np.hstack([angles, drive])
    velocities = np.hstack([steer_rate, spin])
    points = [
        {
            "positions": positions[k].tolist(),
            "velocities": velocities[k].tolist(),
            "accelerations": [],
            "effort": [],
            "time_from_start": stamp(t[k]),
        }
        for k in range(t.size)
    ]
    poses_out: list[dict[str, Any]] = []
    for k in range(t.size):
        x, y, psi = (float(v) for v in poses[k])
        poses_out.append(
            {
                "header": {"stamp": stamp(t[k]), "frame_id": frame_id},
                "pose": {
                    "position": {"x": x, "y": y, "z": 0.0},
                    "orientation": {
                        "x": 0.0,
                        "y": 0.0,
                        "z": math.sin(psi / 2),
                        "w": math.cos(psi / 2),
                    },
                },
            }
        )
    doc = {
        "swmr_ros": ROS_FORMAT,
        "wheel_radius": float(wheel_radius),
        "joint_trajectory": {
            "header": {"stamp": stamp(0.0), "frame_id": base_frame_id},
            "joint_names": joint_names(wheel_names),
            "points": points,
        },
        "path": {"header": {"stamp": stamp(0.0), "frame_id": frame_id}, "poses": poses_out},
    }
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"
