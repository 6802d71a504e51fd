"""A PathPlanner path as a reference for ``swmr plan`` and as a plan for ``swmr check``: the
trajectory PathPlannerLib generates for it, sampled on the planner's grid."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from ...audit.planfile import PlanData
from ...errors import PlanError, ReferenceFileError
from ...model.build import Model
from ...terms import Array
from ..choreo.traj_plan import _steering_notes, plan_columns
from .trajectory import IdealTrajectory, ideal_trajectory


def reference_samples(path: str | Path, tau: float, settings: str | Path) -> Array:
    """A ``.path`` as a reference: (t, x, y, psi) every tau of PathPlannerLib's own trajectory
    of it (see :func:`.trajectory.ideal_trajectory`), the heading unwrapped.

    Returns:
        Array of shape (T+1, 4) [s, m, m, rad].

    Raises:
        ReferenceFileError: PathPlannerLib missing, an unusable path or settings file.
    """
    ideal = ideal_trajectory(path, settings, tau, ReferenceFileError)
    return np.asarray(ideal.samples[:, 0:4], dtype=float)


def _euler_note(ideal: IdealTrajectory) -> str:
    """How well each sample's velocity, held over the period, reaches the next sample."""
    s = ideal.samples
    if s.shape[0] < 2:
        return "pose: one sample; the trajectory's motion is not checked"
    h = np.diff(s[:, 0])[:, None]
    miss = s[1:, 1:4] - s[:-1, 1:4] - s[:-1, 4:7] * h
    lin = float(np.max(np.hypot(miss[:, 0], miss[:, 1])))
    ang = float(np.max(np.abs(miss[:, 2])))
    return (
        f"pose: holding each sample's velocity over the period reaches the next sample within "
        f"{lin:.3g} m and {ang:.3g} rad (PathPlannerLib interpolates between its states); "
        "information only: a foreign trajectory is not held to swmr's Euler step"
    )


def _constraints_note(ideal: IdealTrajectory) -> str:
    c = ideal.path.constraints
    return (
        f"the path's own constraints (PathPlanner's degrees in radians): {c.max_velocity:.4g} "
        f"m/s, {c.max_acceleration:.4g} m/s^2, {c.max_angular_velocity:.4g} rad/s "
        f"({math.degrees(c.max_angular_velocity):.4g} deg/s), "
        f"{c.max_angular_acceleration:.4g} rad/s^2; the robot's maxDriveSpeed "
        f"{ideal.robot.max_drive_speed:.4g} m/s"
    )


def load_path_plan(
    path: str | Path, model: Model, settings: str | Path, initial_angles: Array | None = None
) -> PlanData:
    """PathPlannerLib's trajectory of a ``.path`` as a plan for ``swmr check``, as a robot at
    the layout's tau runs it.

    Each t_k = k * tau is the library's own ``sample(t_k)``; its field-frame velocity is
    rotated into the chassis frame by the sampled heading; wheel angles follow the audit's
    rule (heading modulo pi nearest the previous one, held while stopped) from
    ``initial_angles`` or, without them, from each wheel's first moving sample, as for a
    Choreo file. The audit's Euler pose check is replaced by a note.

    Raises:
        PlanError: PathPlannerLib missing, an unusable path or settings file.
    """
    ideal = ideal_trajectory(path, settings, model.tau, PlanError)
    state = ideal.samples
    cols, angles, start = plan_columns(state, model, initial_angles)
    t = cols["t"]
    notes = [
        f"{Path(path).name}: PathPlannerLib's ideal trajectory for the robot of "
        f"{settings} ({ideal.states} states, {ideal.duration:.6g} s) read every tau = "
        f"{model.tau:g} s by its own sample() ({t.size} rows)",
        _constraints_note(ideal),
        "wheel angles derived from the field-frame velocities rotated into the chassis frame, "
        f"starting {start}",
        *_steering_notes(model.wheel_names, t, angles, model.steer_rate),
        _euler_note(ideal),
    ]
    return PlanData(
        path=str(path),
        columns=cols,
        header={"pathplanner": ideal.path.name},
        notes=tuple(notes),
        pose_check=False,
    )
