"""PathPlanner's robot config (``settings.json``) and its drive motor as PathPlannerLib models
it."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from ...errors import ConfigError, SwmrError
from .files import Fields, G, library, read_json

#: The modules of a PathPlanner swerve robot in PathPlannerLib's order (FL, FR, BL, BR): the
#: prefixes of its settings' fields (``flModuleX``) and the wheel names swmr gives them.
MODULES: tuple[str, ...] = ("fl", "fr", "bl", "br")

#: ``driveMotorType`` -> WPILib's ``DCMotor`` factory, as PathPlannerLib's
#: ``RobotConfig.fromGUISettings`` maps them.
MOTORS: dict[str, str] = {
    "krakenX60": "krakenX60",
    "krakenX60FOC": "krakenX60FOC",
    "falcon500": "falcon500",
    "falcon500FOC": "falcon500FOC",
    "vortex": "neoVortex",
    "NEO": "NEO",
    "CIM": "CIM",
    "miniCIM": "miniCIM",
}

#: The battery voltage PathPlannerLib's ``ModuleConfig`` takes the drive's losses at [V].
NOMINAL_VOLTAGE = 12.0


@dataclass(frozen=True)
class PathPlannerRobot:
    """A PathPlanner swerve robot config, in SI units.

    Attributes:
        modules: Module positions (x, y) [m] in the order FL, FR, BL, BR (``flModuleX``, ...).
        mass: ``robotMass`` [kg].
        moi: ``robotMOI``, the yaw moment of inertia [kg m^2].
        wheel_radius: ``driveWheelRadius`` [m].
        gearing: ``driveGearing``, motor turns per wheel turn [-].
        max_drive_speed: ``maxDriveSpeed``, the wheel's ground speed at full output [m/s].
        wheel_cof: ``wheelCOF``, wheel-carpet friction coefficient [-].
        drive_motor: ``driveMotorType`` as PathPlanner names it (a key of :data:`MOTORS`).
        current_limit: ``driveCurrentLimit``, per drive motor [A].
        source: The file.
    """

    modules: tuple[tuple[float, float], ...]
    mass: float
    moi: float
    wheel_radius: float
    gearing: float
    max_drive_speed: float
    wheel_cof: float
    drive_motor: str
    current_limit: float
    source: str

    @property
    def grip_force(self) -> float:
        """The friction limit of one module, cof * mass * g / 4 (g = :data:`G`) [N]."""
        return self.wheel_cof * self.mass * G / len(self.modules)


def read_settings(path: str | Path, error: type[SwmrError] = ConfigError) -> PathPlannerRobot:
    """The robot config of a PathPlanner project's ``settings.json``.

    Raises:
        SwmrError: of class ``error``: unreadable or malformed file, a differential robot
            (``holonomicMode`` false), a missing, non-finite or non-positive number, an unknown
            motor, or two modules at one position; naming the file and the field.
    """
    src = str(Path(path))
    f = Fields(read_json(Path(path), error), "", src, error)
    if not f.boolean("holonomicMode"):
        raise f.fail("holonomicMode", "false (a differential drive); swmr needs a swerve robot")
    numbers = {
        key: f.number(key, positive=True)
        for key in (
            "robotMass",
            "robotMOI",
            "driveWheelRadius",
            "driveGearing",
            "maxDriveSpeed",
            "wheelCOF",
            "driveCurrentLimit",
        )
    }
    motor = f.text("driveMotorType")
    if motor not in MOTORS:
        raise f.fail(
            "driveMotorType",
            f"{motor!r} is not a PathPlanner motor; use one of {', '.join(MOTORS)}",
        )
    modules = tuple((f.number(f"{m}ModuleX"), f.number(f"{m}ModuleY")) for m in MODULES)
    for i, a in enumerate(modules):
        for j in range(i):
            if a == modules[j]:
                raise f.fail(
                    f"{MODULES[i]}ModuleX",
                    f"module {MODULES[i]} sits where {MODULES[j]} does; give each its own position",
                )
    return PathPlannerRobot(
        modules=modules,
        mass=numbers["robotMass"],
        moi=numbers["robotMOI"],
        wheel_radius=numbers["driveWheelRadius"],
        gearing=numbers["driveGearing"],
        max_drive_speed=numbers["maxDriveSpeed"],
        wheel_cof=numbers["wheelCOF"],
        drive_motor=motor,
        current_limit=numbers["driveCurrentLimit"],
        source=src,
    )


@dataclass(frozen=True)
class DriveMotor:
    """One module's drive motor, from WPILib's ``DCMotor`` model that PathPlannerLib uses.

    Attributes:
        factory: The model, e.g. ``DCMotor.krakenX60(1)``.
        stall_torque: At the motor shaft [N m].
        stall_current: [A].
        free_speed: At the motor shaft [rad/s].
        kt: Torque constant [N m / A].
        torque: At the current limit, kt * min(limit, stall current), at the motor [N m].
        loss: The torque PathPlannerLib subtracts while accelerating (its model of the drive's
            losses: the torque of the current drawn at ``maxDriveSpeed`` and 12 V, at most the
            limit), at the wheel [N m].
    """

    factory: str
    stall_torque: float
    stall_current: float
    free_speed: float
    kt: float
    torque: float
    loss: float


def drive_motor(robot: PathPlannerRobot, error: type[SwmrError] = ConfigError) -> DriveMotor:
    """The robot's drive motor as PathPlannerLib models it (one motor per module).

    Raises:
        SwmrError: of class ``error`` when PathPlannerLib is not installed.
    """
    lib = library(error, robot.source)
    name = MOTORS[robot.drive_motor]
    motor = getattr(lib.config.DCMotor, name)(1)
    geared = motor.withReduction(robot.gearing)
    wheel_speed = robot.max_drive_speed / robot.wheel_radius  # [rad/s]
    drawn = min(float(geared.current(wheel_speed, NOMINAL_VOLTAGE)), robot.current_limit)
    return DriveMotor(
        factory=f"DCMotor.{name}(1)",
        stall_torque=float(motor.stallTorque),
        stall_current=float(motor.stallCurrent),
        free_speed=float(motor.freeSpeed),
        kt=float(motor.Kt),
        torque=float(motor.Kt) * min(robot.current_limit, float(motor.stallCurrent)),
        loss=max(float(geared.torque(drawn)), 0.0),
    )
