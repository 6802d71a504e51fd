"""Choreo robot configs (`.traj` or `.chor`), and the layout `swmr init --from-choreo` writes."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ...errors import ConfigError
from ...terms import Array
from .files import G, _check_version, _finite, _read_json

#: Choreo's default robot (150 lb, 2 in wheels, 6000 RPM, ...), for numbers a layout lacks.
CHOREO_DEFAULTS: dict[str, float] = {
    "mass": 68.0388555,
    "inertia": 6.0,
    "gearing": 6.5,
    "radius": 0.0508,
    "vmax": 628.3185307179587,
    "tmax": 1.2,
    "cof": 1.5,
}


#: Numbers of a Choreo robot config that swmr reads, besides the module positions.
CONFIG_NUMBERS: tuple[str, ...] = ("mass", "inertia", "gearing", "radius", "vmax", "tmax", "cof")


@dataclass(frozen=True)
class ChoreoRobot:
    """A Choreo robot config, in SI units.

    Attributes:
        front_left: Front-left module (x, y) [m]; the right side is its mirror.
        back_left: Back-left module (x, y) [m].
        numbers: ``mass`` [kg], ``inertia`` [kg m^2], ``gearing``, ``radius`` [m], ``vmax``
            (motor) [rad/s], ``tmax`` (motor) [N m], ``cof``.
        exprs: Choreo's expression of each number as the user typed it (``.chor`` files and
            ``params``), e.g. ``{"vmax": "6000 RPM"}``; empty where the file holds numbers.
        source: The file and the field the config came from.
    """

    front_left: tuple[float, float]
    back_left: tuple[float, float]
    numbers: dict[str, float]
    exprs: dict[str, str]
    source: str

    @property
    def wheel_speed(self) -> float:
        """Largest wheel ground speed, vmax / gearing * radius [m/s]."""
        n = self.numbers
        return n["vmax"] / n["gearing"] * n["radius"]

    @property
    def force_limits(self) -> tuple[float, float, float]:
        """(force, motor limit tmax*gearing/radius, friction limit cof*mass*g/4) per module [N]."""
        n = self.numbers
        motor = n["tmax"] * n["gearing"] / n["radius"]
        grip = n["cof"] * n["mass"] * G / 4
        return min(motor, grip), motor, grip

    def as_traj_config(self) -> dict[str, Any]:
        """The config as a ``.traj`` file's ``trajectory.config`` holds it (plain numbers)."""
        fl, bl = self.front_left, self.back_left
        side = max(abs(fl[1]), abs(bl[1]))
        return {
            "frontLeft": {"x": fl[0], "y": fl[1]},
            "backLeft": {"x": bl[0], "y": bl[1]},
            **{k: self.numbers[k] for k in CONFIG_NUMBERS},
            "bumper": {"front": fl[0], "side": side, "back": -bl[0]},
            "differentialTrackWidth": 2 * side,
        }


def _value(node: object) -> tuple[float | None, str | None]:
    """A number, or a ``{exp, val}`` object: (value, expression)."""
    if isinstance(node, dict):
        exp = node.get("exp")
        return _finite(node.get("val")), exp if isinstance(exp, str) else None
    return _finite(node), None


def read_robot(path: str | Path) -> ChoreoRobot:
    """The robot config of a ``.traj`` (``trajectory.config``) or ``.chor`` (``config``) file.

    ``.chor`` files hold ``{exp, val}`` objects (``val`` in SI units) and their own version
    numbering; ``.traj`` files must be schema version 3.

    Raises:
        ConfigError: unreadable file, no config, a missing, non-finite or non-positive number,
            modules not on the left (y > 0) or the front module not ahead of the back one.
    """
    p = Path(path)
    src = str(p)
    doc = _read_json(p, ConfigError)
    if p.suffix.lower() == ".chor":
        if doc.get("type") == "Differential":
            raise ConfigError(
                "a Differential (tank drive) project; swmr needs a Swerve robot",
                source=src,
                field="type",
            )
        config, where = doc.get("config"), "config"
    else:
        _check_version(doc, src, ConfigError)
        traj = doc.get("trajectory")
        if isinstance(traj, dict) and traj.get("sampleType") == "Differential":
            raise ConfigError(
                "a Differential (tank drive) trajectory; swmr needs a Swerve robot",
                source=src,
                field="trajectory.sampleType",
            )
        config = traj.get("config") if isinstance(traj, dict) else None
        where = "trajectory.config"
    if not isinstance(config, dict):
        raise ConfigError(
            "no robot config; save the file in Choreo with a robot config",
            source=src,
            field=where,
        )
    numbers: dict[str, float] = {}
    exprs: dict[str, str] = {}
    for key in CONFIG_NUMBERS:
        v, e = _value(config.get(key))
        if v is None or v <= 0:
            raise ConfigError(
                f"{config.get(key)!r}; {key} must be a positive number",
                source=src,
                field=f"{where}.{key}",
            )
        numbers[key] = v
        if e:
            exprs[key] = e
    corners: list[tuple[float, float]] = []
    for key in ("frontLeft", "backLeft"):
        module = config.get(key)
        xy = [_value(module.get(c)) if isinstance(module, dict) else (None, None) for c in "xy"]
        x, y = xy[0][0], xy[1][0]
        if x is None or y is None:
            raise ConfigError("needs finite x and y [m]", source=src, field=f"{where}.{key}")
        if not y > 0:
            raise ConfigError(
                f"y = {y!r}; a left module has y > 0 (y left)", source=src, field=f"{where}.{key}.y"
            )
        for c, (_, e) in zip("xy", xy, strict=True):
            if e:
                exprs[f"{key}.{c}"] = e
        corners.append((x, y))
    if not corners[0][0] > corners[1][0]:
        raise ConfigError(
            f"frontLeft.x = {float(corners[0][0])!r} is not ahead of backLeft.x = "
            f"{float(corners[1][0])!r}",
            source=src,
            field=f"{where}.frontLeft.x",
        )
    return ChoreoRobot(corners[0], corners[1], numbers, exprs, f"{src} ({where})")


def _toml_number(v: float) -> str:
    return repr(float(v))


def layout_from_robot(name: str, robot: ChoreoRobot, steer_rate: float) -> str:
    """A commented layout TOML for a Choreo robot: wheels fl, fr, bl, br, its limits.

    Args:
        name: Robot name.
        robot: The Choreo config.
        steer_rate: omega_max [rad/s] (Choreo does not know it).
    """
    n = robot.numbers
    fl, bl = robot.front_left, robot.back_left

    def said(key: str) -> str:
        e = robot.exprs.get(key)
        return f" ({e})" if e else ""

    force, motor, grip = robot.force_limits
    wheels = [
        ("fl", fl, "Choreo frontLeft" + said("frontLeft.x")),
        ("fr", (fl[0], -fl[1]), "frontLeft mirrored (y -> -y)"),
        ("bl", bl, "Choreo backLeft" + said("backLeft.x")),
        ("br", (bl[0], -bl[1]), "backLeft mirrored (y -> -y)"),
    ]
    lines = [
        f"# swmr layout for {name!r}, from the Choreo robot config in {robot.source}.",
        f"# Plan with: swmr plan {name}.toml --ref PATH.traj -o plan.traj",
        "# Frames: x forward, y left, angles counter-clockwise (REP-103, WPILib).",
        "",
        "[robot]",
        f"name = {json.dumps(name)}",
        f"wheel_radius = {_toml_number(n['radius'])}  # m: Choreo radius{said('radius')}",
        "",
    ]
    for wheel, (x, y), why in wheels:
        lines += [
            "[[robot.wheels]]",
            f'name = "{wheel}"',
            f"position = [{_toml_number(x)}, {_toml_number(y)}]  # m: {why}",
            "",
        ]
    lines += [
        "[limits]",
        f"steer_rate = {_toml_number(steer_rate)}  "
        "# rad/s: --steer-rate (Choreo has no steering limit)",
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
        "# Wheel speed: Choreo vmax / gearing * radius = "
        f"{n['vmax']:.6g} rad/s{said('vmax')} / {n['gearing']:.6g} * {n['radius']:.6g} m.",
        "[[constraints]]",
        'type = "wheel_speed"',
        f"max = {_toml_number(robot.wheel_speed)}  # m/s",
        "",
        "# Module force, as Choreo's generator models it: per module at most the motor's",
        f"# tmax * gearing / radius = {n['tmax']:.6g} N m{said('tmax')} * {n['gearing']:.6g} / "
        f"{n['radius']:.6g} m = {motor:.6g} N,",
        f"# capped by friction cof * mass * 9.8 / 4 = {n['cof']:.6g} * {n['mass']:.6g} kg"
        f"{said('mass')} * 9.8 / 4 = {grip:.6g} N",
        f"# (so {force:.6g} N), with force and torque balance about the robot's mass and inertia.",
        "[[constraints]]",
        'type = "module_force"',
        f"mass = {_toml_number(n['mass'])}  # kg: Choreo mass",
        f"moi = {_toml_number(n['inertia'])}  # kg m^2: Choreo inertia{said('inertia')}",
        f"motor_torque = {_toml_number(n['tmax'])}  # N m: Choreo tmax",
        f"gearing = {_toml_number(n['gearing'])}  # -: Choreo gearing",
        f"cof = {_toml_number(n['cof'])}  # -: Choreo cof",
        "",
    ]
    text = "\n".join(lines)
    import tomllib

    from ...model.build import build_model
    from ...model.config import parse_config

    try:  # what we write must load
        build_model(parse_config(tomllib.loads(text), "<from-choreo>"))
    except ConfigError as e:
        if e.field == "limits.steer_rate":
            e.source, e.field = None, "--steer-rate"
        raise
    return text


def modules_by_position(positions: Array) -> dict[str, int] | None:
    """Wheel index of each Choreo module (FL: x > 0, y > 0; FR: x > 0, y < 0; BL: x < 0,
    y > 0; BR: x < 0, y < 0), or None unless exactly one wheel sits in each quadrant."""
    d = np.asarray(positions, dtype=float)
    quadrants = {
        "FL": (d[:, 0] > 0) & (d[:, 1] > 0),
        "FR": (d[:, 0] > 0) & (d[:, 1] < 0),
        "BL": (d[:, 0] < 0) & (d[:, 1] > 0),
        "BR": (d[:, 0] < 0) & (d[:, 1] < 0),
    }
    if d.shape[0] != 4 or any(int(m.sum()) != 1 for m in quadrants.values()):
        return None
    return {k: int(np.flatnonzero(m)[0]) for k, m in quadrants.items()}
