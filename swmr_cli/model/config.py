"""Pydantic models of the layout TOML and the loader that turns its errors into one line."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import (
    BaseModel,
    ConfigDict,
    Field,
    PositiveFloat,
    StrictBool,
    ValidationError,
    model_validator,
)

from ..bounds import MAX_HEADING, MAX_SPEED
from ..errors import ConfigError

Finite = Annotated[float, Field(allow_inf_nan=False)]


#: A physical magnitude of a robot: finite and far from overflow in squares and products.
Physical = Annotated[float, Field(allow_inf_nan=False, ge=-1e6, le=1e6)]


#: A wheel angle [rad] and a velocity component [m/s or rad/s], within :mod:`swmr_cli.bounds`.
Angle = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_HEADING, le=MAX_HEADING)]


Speed = Annotated[float, Field(allow_inf_nan=False, ge=-MAX_SPEED, le=MAX_SPEED)]


class Strict(BaseModel):
    """Base model: unknown keys fail loudly, values are immutable and finite."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Wheel(Strict):
    """One steerable wheel.

    Attributes:
        name: Column prefix in plans, e.g. ``fl``.
        position: Mounting point d_n in the chassis frame (x forward, y left) [m].
    """

    name: Annotated[str, Field(pattern=r"^[A-Za-z][A-Za-z0-9_]*$")]
    position: tuple[Physical, Physical]


class TermSpec(BaseModel):
    """A cost or constraint table: ``type`` names the entry point, the rest are its options."""

    model_config = ConfigDict(extra="allow", frozen=True)

    type: str

    @property
    def options(self) -> dict[str, Any]:
        """The table without ``type``."""
        return dict(self.model_extra or {})


def wheel_problem(wheels: list[Wheel]) -> str | None:
    """Why a wheel list cannot be a chassis, or None."""
    if len(wheels) < 2:
        return "a chassis needs at least 2 wheels; add [[robot.wheels]] tables"
    names = [w.name for w in wheels]
    if len(set(names)) != len(names):
        return f"wheel names must be unique, got {names}"
    if len({w.position for w in wheels}) < 2:
        return "wheels must not all share one position"
    return None


class Robot(Strict):
    """The robot: a name and its wheels, in plan column order.

    Give either ``[[robot.wheels]]`` tables or a ``[robot.layout]`` table whose ``type`` names a
    ``swmr.layouts`` plugin (e.g. ``rectangle``, ``regular_polygon``).

    Attributes:
        wheel_radius: Drive wheel radius [m], optional; ``swmr plan --format ros`` needs it to
            turn ground speeds into wheel angular speeds.
        reversible: The drives roll both ways, so a wheel's next velocity may lie within delta
            of either direction of its line (the cone about +a or about -a of eq. 12): it
            reverses its drive instead of steering through pi. False: the directional cone
            only (the paper's setting).
    """

    name: str = "robot"
    wheels: list[Wheel] | None = None
    layout: TermSpec | None = None
    wheel_radius: Annotated[float, Field(gt=0.0, le=1e3, allow_inf_nan=False)] | None = None
    reversible: StrictBool = True  # TOML has booleans: "yes" or 1 is a mistake

    @model_validator(mode="after")
    def _wheels(self) -> Robot:
        if (self.wheels is None) == (self.layout is None):
            raise ValueError("give either [[robot.wheels]] tables or a [robot.layout] table")
        if self.wheels is not None:
            problem = wheel_problem(self.wheels)
            if problem:
                raise ValueError(problem)
        return self


class Limits(Strict):
    """Actuator limits that the core itself enforces.

    Attributes:
        steer_rate: omega_max of eq. (5) [rad/s].
    """

    steer_rate: PositiveFloat


class PlannerSettings(Strict):
    """Settings of Algorithm 1.

    Attributes:
        tau: Control period and prediction step [s].
        horizon: K, steps in the horizon.
        max_iterations: Most contraction iterations per control period.
        rho: Proximal weight of eq. (17); the default was chosen by measurement (docs/theory.md).
        tolerance: Stop iterating when ||u_(m+1) - u_(m)|| falls below this.
        time_budget_ms: Wall-clock budget per control period [ms]; the best feasible iterate so
            far is returned when it runs out (anytime property of Theorem 2).
        contraction: Convex subset of the steering cones for steps 2..K in each subproblem:
            ``ball`` (Prop. 1) or ``cone`` (the second-order cone tangent at the iterate,
            which does not bound the step); see docs/theory.md.
        step_extension: Longest step tried along each accepted answer's direction, in units
            of that answer's step (the exact minimiser of g on the ray, if the exact check
            passes there); 1 turns it off.
        cost_tolerance: Stop iterating when an iteration lowered g by less than this
            fraction of g (0: only ``tolerance`` and ``max_iterations`` stop).
        solver_tolerance: The subproblems' gap and feasibility tolerance in the solver (every
            answer is checked exactly and backed off anyway; a looser one takes fewer
            interior-point iterations).
        prediction: The tracking cost's pose prediction: ``first_order`` (eq. 19, the heading
            frozen at psi(t_0)) or ``exact`` (the plant's integrator along the iterate's
            headings, re-linearised every iteration); the default was chosen by measurement
            (docs/theory.md).
        backend: The subproblems' solver: ``native`` (the compiled interior-point solver,
            built at install time when a C compiler is present), ``clarabel``, or ``auto``
            (native when built, else Clarabel; ``swmr version`` says which).
    """

    tau: PositiveFloat = 0.01
    # K = 1 cannot steer: with eq. (19) nu^1 first moves the pose at step 2
    horizon: Annotated[int, Field(ge=2, le=500)] = 6
    max_iterations: Annotated[int, Field(ge=1, le=10_000)] = 3
    rho: PositiveFloat = 0.01
    tolerance: Annotated[float, Field(ge=0.0, allow_inf_nan=False)] = 1e-6
    time_budget_ms: PositiveFloat | None = None
    contraction: Literal["ball", "cone"] = "ball"
    step_extension: Annotated[float, Field(ge=1.0, le=100.0, allow_inf_nan=False)] = 4.0
    cost_tolerance: Annotated[float, Field(ge=0.0, lt=1.0, allow_inf_nan=False)] = 1e-4
    solver_tolerance: Annotated[float, Field(ge=1e-10, le=1e-2, allow_inf_nan=False)] = 1e-6
    prediction: Literal["first_order", "exact"] = "exact"
    backend: Literal["auto", "native", "clarabel"] = "auto"


class Initial(Strict):
    """Initial state; the default is rest with every wheel at angle 0.

    Attributes:
        velocity: nu^0 = (vx, vy, omega) [m/s, m/s, rad/s].
        angles: Steering angle per wheel in layout order [rad]; default aligned with the
            velocity (0 at rest).
    """

    velocity: tuple[Speed, Speed, Speed] = (0.0, 0.0, 0.0)
    angles: list[Angle] | None = None


class Config(Strict):
    """A whole layout file."""

    robot: Robot
    limits: Limits
    planner: PlannerSettings = PlannerSettings()
    cost: TermSpec | list[TermSpec] = TermSpec(type="tracking")
    constraints: list[TermSpec] = []
    initial: Initial = Initial()

    def inconsistency(self) -> tuple[str, str] | None:
        """First cross-field problem as ``(field, message)``, or None."""
        delta = self.limits.steer_rate * self.planner.tau
        if delta >= math.pi / 2:
            return "limits.steer_rate", (
                f"steer_rate * planner.tau = {delta:.4g} rad must be below pi/2 (eq. 11); "
                "lower planner.tau or limits.steer_rate"
            )
        return None


def format_validation_error(err: ValidationError) -> tuple[str, str]:
    """First error of a pydantic ValidationError as ``(field.path, message)``."""
    errors = err.errors()
    first = next((e for e in errors if e.get("type") == "extra_forbidden"), errors[0])
    loc = ".".join(
        f"[{p}]" if isinstance(p, int) else str(p) for p in first.get("loc", ())
    ).replace(".[", "[")
    msg = first.get("msg", "invalid value")
    if first.get("type") == "extra_forbidden":
        msg = "unknown key; check the spelling or remove it"
    elif first.get("type") == "missing":
        msg = "field required; add it"
    msg = msg.removeprefix("Value error, ")
    return loc, msg


def parse_config(data: dict[str, Any], source: str) -> Config:
    """Validate a TOML document already read into a dict.

    Raises:
        ConfigError: naming the source, the field and the fix.
    """
    try:
        config = Config.model_validate(data)
    except ValidationError as err:
        loc, msg = format_validation_error(err)
        raise ConfigError(msg, source=source, field=loc or None) from None
    problem = config.inconsistency()
    if problem:
        raise ConfigError(problem[1], source=source, field=problem[0])
    return config


def read_toml(path: str | Path) -> dict[str, Any]:
    """A TOML file as a dict (a layout, a sweep file).

    Raises:
        ConfigError: missing or unreadable file, malformed TOML.
    """
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8")
    except FileNotFoundError:
        raise ConfigError("file not found; check the path", source=str(p)) from None
    except (OSError, UnicodeDecodeError) as err:
        raise ConfigError(f"cannot read: {err}", source=str(p)) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise ConfigError(f"malformed TOML: {err}", source=str(p)) from None


def load_config(path: str | Path) -> Config:
    """Read and validate a layout TOML file.

    Raises:
        ConfigError: missing file, malformed TOML, or invalid fields.
    """
    return parse_config(read_toml(path), str(Path(path)))
