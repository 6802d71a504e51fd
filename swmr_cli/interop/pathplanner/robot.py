"""The layout ``swmr init --from-pathplanner`` writes for a PathPlanner robot config."""

from __future__ import annotations

import json
import tomllib
from typing import Any

from ...errors import ConfigError
from .files import G
from .settings import MODULES, DriveMotor, PathPlannerRobot

#: The constraint type of the force model.
MODULE_FORCE = "module_force"


def _n(v: float) -> str:
    return repr(float(v))


def layout_from_settings(
    name: str, robot: PathPlannerRobot, motor: DriveMotor, steer_rate: float
) -> str:
    """A commented layout TOML for a PathPlanner robot: wheels fl, fr, bl, br, its limits.

    Args:
        name: Robot name.
        robot: The ``settings.json`` config.
        motor: Its drive motor as PathPlannerLib models it (:func:`.settings.drive_motor`).
        steer_rate: omega_max [rad/s] (PathPlanner does not know it).

    Raises:
        ConfigError: the layout does not load (a bad ``--steer-rate`` names the option).
    """
    r = robot.wheel_radius
    motor_force = motor.torque * robot.gearing / r
    lines = [
        f"# swmr layout for {name!r}, from the PathPlanner robot config in {robot.source}.",
        f"# Plan with: swmr plan {name}.toml --ref deploy/pathplanner/paths/PATH.path",
        "# Frames: x forward, y left, angles counter-clockwise (REP-103, WPILib).",
        "",
        "[robot]",
        f"name = {json.dumps(name)}",
        f"wheel_radius = {_n(r)}  # m: driveWheelRadius",
        "",
    ]
    for wheel, (x, y) in zip(MODULES, robot.modules, strict=True):
        lines += [
            "[[robot.wheels]]",
            f'name = "{wheel}"',
            f"position = [{_n(x)}, {_n(y)}]  # m: {wheel}ModuleX, {wheel}ModuleY",
            "",
        ]
    lines += [
        "[limits]",
        f"steer_rate = {_n(steer_rate)}  # rad/s: --steer-rate (PathPlanner has no steering limit)",
        "",
        "[planner]",
        "tau = 0.01  # s: swmr's default control period",
        "horizon = 6",
        "max_iterations = 3",
        "",
        "[cost]",
        'type = "tracking"',
        "q = [30.0, 30.0, 1.0]",
        "r = [0.3, 0.3, 0.3]",
        "",
        "# Wheel speed: PathPlanner's maxDriveSpeed, the module's ground speed at full output.",
        "[[constraints]]",
        'type = "wheel_speed"',
        f"max = {_n(robot.max_drive_speed)}  # m/s: maxDriveSpeed",
        "",
        "# Module force: at most motor_torque * gearing / wheel_radius per module",
        f"# = {motor.torque:.6g} N m * {robot.gearing:.6g} / {r:.6g} m = {motor_force:.6g} N, "
        "capped by friction cof * mass * g / 4",
        f"# = {robot.wheel_cof:.6g} * {robot.mass:.6g} kg * {G:g} m/s^2 / 4 = "
        f"{robot.grip_force:.6g} N (g as PathPlannerLib takes it).",
        "# motor_torque = Kt * min(driveCurrentLimit, stall current) = "
        f"{motor.kt:.6g} N m/A * min({robot.current_limit:.6g} A, {motor.stall_current:.6g} A):",
        f"# driveMotorType {robot.drive_motor!r} as WPILib's {motor.factory} models it, the "
        "motor model",
        f"# PathPlannerLib uses (stall torque {motor.stall_torque:.6g} N m at "
        f"{motor.stall_current:.6g} A).",
        "# Not modelled: the torque falling with speed (back-EMF), and the loss PathPlannerLib",
        f"# subtracts while accelerating ({motor.loss:.6g} N m at the wheel, {motor.loss / r:.6g} "
        "N: the torque",
        "# drawn at maxDriveSpeed and 12 V). PathPlannerLib limits cornering by friction alone,",
        "# so its own trajectories can need more than this cap where they turn fast.",
        "[[constraints]]",
        f'type = "{MODULE_FORCE}"',
        f"mass = {_n(robot.mass)}  # kg: robotMass",
        f"moi = {_n(robot.moi)}  # kg m^2: robotMOI",
        f"motor_torque = {_n(motor.torque)}  # N m: per drive motor at driveCurrentLimit",
        f"gearing = {_n(robot.gearing)}  # -: driveGearing",
        f"cof = {_n(robot.wheel_cof)}  # -: wheelCOF",
        "",
    ]
    text = "\n".join(lines)
    _check_loads(text)
    return text


def _check_loads(text: str) -> None:
    """Build the layout, as ``swmr plan`` would."""
    from ...model.build import build_model
    from ...model.config import parse_config

    doc: dict[str, Any] = tomllib.loads(text)
    try:
        build_model(parse_config(doc, "<from-pathplanner>"))
    except ConfigError as e:
        if e.field == "limits.steer_rate":
            e.source, e.field = None, "--steer-rate"
        raise
