"""A plan written as a Choreo `.traj` that ChoreoLib follows."""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

from ...terms import Array
from .files import SCHEMA_VERSION
from .robot import CHOREO_DEFAULTS, ChoreoRobot, modules_by_position


def config_from_layout(
    positions: Array, wheel_speed: float | None, wheel_radius: float | None
) -> dict[str, Any]:
    """A ``trajectory.config`` block for a layout.

    frontLeft/backLeft are the FL and BL wheels' positions for a 4-wheel layout with one wheel
    per quadrant, else the wheels' extents ((largest x, largest y), (smallest x, largest y)).
    ``radius`` is ``wheel_radius`` and ``vmax`` = ``wheel_speed`` * gearing / radius when
    given; every other number is Choreo's default robot; bumpers sit at the wheel extents.
    """
    d = np.asarray(positions, dtype=float)
    modules = modules_by_position(d)
    if modules is not None:
        fl = (float(d[modules["FL"], 0]), float(d[modules["FL"], 1]))
        bl = (float(d[modules["BL"], 0]), float(d[modules["BL"], 1]))
    else:
        side = float(np.max(np.abs(d[:, 1])))
        fl, bl = (float(d[:, 0].max()), side), (float(d[:, 0].min()), side)
    numbers = dict(CHOREO_DEFAULTS)
    if wheel_radius is not None:
        numbers["radius"] = float(wheel_radius)
    if wheel_speed is not None:
        numbers["vmax"] = float(wheel_speed) * numbers["gearing"] / numbers["radius"]
    return ChoreoRobot(fl, bl, numbers, {}, "layout").as_traj_config()


def sample_accelerations(t: Array, nu: Array) -> Array:
    """The chassis-frame acceleration (a_x, a_y, alpha) from each sample to the next, shape
    (T+1, 3) [m/s^2, m/s^2, rad/s^2]: (nu^(k+1) - nu^k) / dt plus the rotating frame's
    omega-bar J v-bar at the mean velocity (the discretisation of ``module_force``); zeros at
    the last sample (no step follows it)."""
    out = np.zeros_like(nu)
    if t.size > 1:
        h = np.diff(t)[:, None]
        u = np.diff(nu, axis=0)
        bar = 0.5 * (nu[1:] + nu[:-1])
        out[:-1] = u / h
        out[:-1, 0] -= bar[:, 2] * bar[:, 1]
        out[:-1, 1] += bar[:, 2] * bar[:, 0]
    return out


def traj_text(
    name: str,
    t: Array,
    poses: Array,
    nu: Array,
    config: dict[str, Any],
    forces: Array | None = None,
    modules: dict[str, int] | None = None,
) -> str:
    """A plan as a Choreo ``.traj`` (schema version 3) that ChoreoLib loads and follows.

    One sample per plan row, t from 0; (vx, vy) is the chassis velocity nu^k rotated into the
    field frame by psi_k; headings are wrapped to (-pi, pi] as Choreo writes them. With
    ``forces`` and ``modules`` (a layout with ``module_force`` and one module per quadrant,
    ``forcesAvailable`` true): fx/fy are the module forces of the step to the next sample in
    the field frame (rotated by psi_k) and Choreo's order FL, BL, BR, FR, and (ax, ay, alpha)
    the plan's own acceleration over that step (:func:`sample_accelerations`, rotated by
    psi_k), which those forces make (m a = sum F_i, I alpha = sum r_i x F_i). Without them
    fx/fy are four zeros and the accelerations are chosen so that ChoreoLib's x + v tau + a
    tau^2 / 2 from each sample reaches the next plan pose (the plan holds nu^k over the
    period, so they are zero up to rounding). ``splits`` is [0] and ``events`` is empty.

    Args:
        name: Trajectory name.
        t: Times, shape (T+1,) [s].
        poses: World poses (x, y, psi), shape (T+1, 3) [m, m, rad].
        nu: Chassis velocities, shape (T+1, 3) [m/s, m/s, rad/s].
        config: The ``trajectory.config`` block.
        forces: Per sample the chassis-frame module forces of its step, shape (T+1, N, 2) [N].
        modules: Wheel index of each of FL, BL, BR, FR (:func:`.robot.modules_by_position`).
    """
    t = np.asarray(t, dtype=float) - float(t[0])
    p = np.asarray(poses, dtype=float)
    c, s = np.cos(p[:, 2]), np.sin(p[:, 2])
    v = np.column_stack([c * nu[:, 0] - s * nu[:, 1], s * nu[:, 0] + c * nu[:, 1], nu[:, 2]])
    have = forces is not None and modules is not None
    if have:  # the plan's own accelerations, which the forces make
        a = sample_accelerations(t, np.asarray(nu, dtype=float))
        acc = np.column_stack([c * a[:, 0] - s * a[:, 1], s * a[:, 0] + c * a[:, 1], a[:, 2]])
    else:  # the position fit: ChoreoLib's x + v tau + a tau^2 / 2 reaches the next pose
        acc = np.zeros_like(v)
        if t.size > 1:
            h = np.diff(t)[:, None]
            acc[:-1] = 2 * (np.diff(p, axis=0) - v[:-1] * h) / (h * h)
    fx = np.zeros((t.size, 4))
    fy = np.zeros((t.size, 4))
    if forces is not None and modules is not None:
        order = [modules[m] for m in ("FL", "BL", "BR", "FR")]
        F = np.asarray(forces, dtype=float)[:, order]
        fx = c[:, None] * F[..., 0] - s[:, None] * F[..., 1]
        fy = s[:, None] * F[..., 0] + c[:, None] * F[..., 1]
    heading = np.remainder(p[:, 2] + math.pi, 2 * math.pi) - math.pi
    samples = [
        {
            "t": float(t[k]),
            "x": float(p[k, 0]),
            "y": float(p[k, 1]),
            "heading": float(heading[k]),
            "vx": float(v[k, 0]),
            "vy": float(v[k, 1]),
            "omega": float(v[k, 2]),
            "ax": float(acc[k, 0]),
            "ay": float(acc[k, 1]),
            "alpha": float(acc[k, 2]),
            "fx": [float(f) for f in fx[k]],
            "fy": [float(f) for f in fy[k]],
        }
        for k in range(t.size)
    ]

    def waypoint(k: int, expr: bool) -> dict[str, Any]:
        def num(v: float, unit: str) -> object:
            return {"exp": f"{float(v)!r} {unit}", "val": float(v)} if expr else float(v)

        return {
            "x": num(p[k, 0], "m"),
            "y": num(p[k, 1], "m"),
            "heading": num(heading[k], "rad"),
            "intervals": max(t.size - 1, 1),
            "split": False,
            "fixTranslation": True,
            "fixHeading": True,
            "overrideIntervals": False,
        }

    dt = float(t[1] - t[0]) if t.size > 1 else 0.0
    ends = [0, t.size - 1]
    doc = {
        "name": name,
        "version": SCHEMA_VERSION,
        "snapshot": {
            "waypoints": [waypoint(k, False) for k in ends],
            "constraints": [],
            "targetDt": dt,
        },
        "params": {
            "waypoints": [waypoint(k, True) for k in ends],
            "constraints": [],
            "targetDt": {"exp": f"{dt!r} s", "val": dt},
        },
        "trajectory": {
            "config": config,
            "sampleType": "Swerve",
            "waypoints": [float(t[k]) for k in ends],
            "samples": samples,
            "splits": [0],
            "forcesAvailable": bool(have),
        },
        "events": [],
    }
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"
