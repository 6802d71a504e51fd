"""Turn a validated config into the planner's model: numbers, plugin terms and settings."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np
from pydantic import ValidationError

from .config import Config, TermSpec, Wheel, format_validation_error, wheel_problem
from .errors import STOPPING, ConfigError, PluginError
from .kinematics import characteristic_matrices
from .registry import find, resolve
from .terms import (
    Array,
    ConstraintTerm,
    CostTerm,
    Evaluation,
    LayoutTerm,
    Trajectory,
    evaluation_problem,
)


@dataclass(frozen=True)
class Model:
    """Everything the planner needs, independent of files.

    Attributes:
        name: Robot name.
        wheel_names: Wheel names in layout order.
        positions: Wheel positions d_n, shape (N, 2) [m].
        H: Characteristic matrices of eq. (3), shape (N, 2, 3).
        steer_rate: omega_max [rad/s].
        tau: Step [s].
        K: Horizon.
        rho: Proximal weight of eq. (17).
        max_iterations: Iteration cap of Algorithm 1.
        tolerance: Step-size stopping threshold of Algorithm 1.
        time_budget_ms: Wall-clock budget per step [ms], or None.
        costs: The cost terms; g is their sum.
        constraints: Convex constraint terms U_j.
        initial_velocity: nu^0 of the default start [m/s, m/s, rad/s].
        initial_angles: Steering angles of the default start [rad], or None (aligned).
        constraint_refs: Per constraint term, (field in the file, "plugin 'x' from dist v"),
            so errors found later while compiling still name their origin.
        cost_refs: The same for the cost terms.
        contraction: Convex inner approximation of the steering cones for k >= 2: ``cone``
            (a second-order cone tangent at the iterate) or ``ball`` (Prop. 1's ball).
        step_extension: Longest step tried along an accepted answer's direction (1: none).
        cost_tolerance: Stop when an iteration lowers g by less than this fraction of g.
        solver_tolerance: Gap and feasibility tolerance of the subproblems' solver.
        plant: The integrator the robot's motion follows (:data:`swmr_cli.motion.PLANTS`):
            ``exact`` (the SE(2) exponential, what a rigid chassis holding a twist does) or
            ``euler`` (the paper's simulation); the closed loop moves by it and the pose
            handles of the constraint terms follow it.
        prediction: The tracking cost's prediction, ``first_order`` (eq. 19) or ``exact``
            (the plant's integrator, linearised about every iterate).
        reversible: A wheel may take the cone about either direction of its line (eq. 12 on
            the line, not the direction): it reverses its drive instead of steering through pi.
        warnings: One line each about the layout that loads but may not be what was meant.
    """

    name: str
    wheel_names: tuple[str, ...]
    positions: Array
    H: Array
    steer_rate: float
    tau: float
    K: int
    rho: float
    max_iterations: int
    tolerance: float
    time_budget_ms: float | None
    costs: tuple[CostTerm, ...]
    constraints: tuple[ConstraintTerm, ...]
    initial_velocity: Array
    initial_angles: Array | None
    constraint_refs: tuple[tuple[str, str], ...] = ()
    cost_refs: tuple[tuple[str, str], ...] = ()
    contraction: str = "ball"
    step_extension: float = 4.0
    cost_tolerance: float = 1e-4
    solver_tolerance: float = 1e-6
    plant: str = "exact"
    prediction: str = "exact"
    reversible: bool = False
    warnings: tuple[str, ...] = ()

    @property
    def N(self) -> int:
        """Number of wheels."""
        return len(self.wheel_names)

    @property
    def cost(self) -> CostTerm:
        """The first cost term (the only one in most layouts)."""
        return self.costs[0]

    @cached_property
    def wheel_map(self) -> Array:
        """All H_n stacked and transposed, shape (3, 2N): ``nu @ wheel_map`` is every z_n."""
        return np.ascontiguousarray(self.H.reshape(-1, 3).T)

    @property
    def delta(self) -> float:
        """delta_omega = omega_max * tau of eq. (11) [rad]."""
        return self.steer_rate * self.tau

    def blame(self, kind: str, index: int, problem: str) -> PluginError:
        """A plugin-contract error naming the term's table and plugin (see ``*_refs``).

        Args:
            kind: ``constraint`` or ``cost``.
            index: The term's index in :attr:`constraints` or :attr:`costs`.
            problem: What the term did wrong.
        """
        refs = self.constraint_refs if kind == "constraint" else self.cost_refs
        terms: tuple[object, ...] = self.constraints if kind == "constraint" else self.costs
        field, origin = (
            refs[index] if index < len(refs) else (f"{kind}[{index}]", type(terms[index]).__name__)
        )
        return PluginError(f"{origin} {problem}; fix or update that plugin", field=field)

    def evaluate(self, index: int, traj: Trajectory) -> list[Evaluation]:
        """Constraint term ``index`` evaluated on ``traj``; a plugin that fails is named."""
        try:
            evaluations = list(self.constraints[index].evaluate(traj))
        except BaseException as err:  # a plugin may fail in any way, sys.exit() included
            if isinstance(err, STOPPING):
                raise
            problem = f"failed in evaluate(): {type(err).__name__}: {err}"
            raise self.blame("constraint", index, problem) from None
        wrong = evaluation_problem(evaluations, traj.nu.shape[0])
        if wrong is not None:
            raise self.blame("constraint", index, wrong)
        return evaluations

    def with_settings(self, **changes: object) -> Model:
        """A copy with some settings replaced (e.g. ``K``, ``max_iterations``, ``rho``).

        Raises:
            ConfigError: a ``prediction``, ``plant`` or ``contraction`` that does not exist.
        """
        from dataclasses import replace

        from .motion import PLANTS, PREDICTIONS

        for name, allowed in (
            ("prediction", PREDICTIONS),
            ("plant", PLANTS),
            ("contraction", ("ball", "cone")),
        ):
            if name in changes and changes[name] not in allowed:
                raise ConfigError(
                    f"{changes[name]!r} is not a {name}; use one of {', '.join(allowed)}",
                    field=f"planner.{name}",
                )
        return replace(self, **changes)  # type: ignore[arg-type]


def _term(
    spec: TermSpec,
    group: str,
    base: type,
    field: str,
    source: str,
    positions: Array,
    names: tuple[str, ...],
) -> object:
    found, cls_obj = resolve(group, spec.type)
    if not (isinstance(cls_obj, type) and issubclass(cls_obj, base)):
        raise PluginError(
            f"plugin {spec.type!r} from {found.distribution} {found.version} is not a "
            f"{base.__name__} subclass; fix the entry point",
            source=source,
            field=field,
        )
    cls: Any = cls_obj
    try:
        options = cls.Options.model_validate(spec.options)
    except ValidationError as err:
        loc, msg = format_validation_error(err)
        raise ConfigError(msg, source=source, field=f"{field}.{loc}" if loc else field) from None
    try:
        return cls(options, positions, names)
    except ValueError as err:  # the plugin's own word on options that do not fit this robot
        raise ConfigError(str(err), source=source, field=field) from None
    except BaseException as err:  # a plugin may fail in any way, sys.exit() included
        if isinstance(err, STOPPING):
            raise
        raise PluginError(
            f"plugin {spec.type!r} from {found.distribution} {found.version} failed to start: "
            f"{type(err).__name__}: {err}; fix or reinstall that package",
            source=source,
            field=field,
        ) from None


def _layout_wheels(config: Config, source: str) -> list[Wheel]:
    robot = config.robot
    if robot.wheels is not None:
        return list(robot.wheels)
    assert robot.layout is not None
    spec = robot.layout
    try:
        found, cls_obj = resolve("swmr.layouts", spec.type)
    except PluginError as err:
        raise PluginError(err.message, source=source, field="robot.layout.type") from None
    if not (isinstance(cls_obj, type) and issubclass(cls_obj, LayoutTerm)):
        raise PluginError(
            f"plugin {spec.type!r} from {found.distribution} {found.version} is not a "
            "LayoutTerm subclass; fix the entry point",
            source=source,
            field="robot.layout.type",
        )
    cls: Any = cls_obj
    try:
        options = cls.Options.model_validate(spec.options)
    except ValidationError as err:
        loc, msg = format_validation_error(err)
        raise ConfigError(msg, source=source, field=f"robot.layout.{loc}") from None
    try:
        wheels = [Wheel(name=n, position=p) for n, p in cls(options).wheels()]
    except ValidationError as err:
        loc, msg = format_validation_error(err)
        raise PluginError(
            f"layout {spec.type!r} from {found.distribution} {found.version} returned a bad "
            f"wheel ({loc}: {msg}); fix the plugin",
            source=source,
            field="robot.layout",
        ) from None
    except BaseException as err:  # a plugin may fail in any way, sys.exit() included
        if isinstance(err, STOPPING):
            raise
        raise PluginError(
            f"layout {spec.type!r} from {found.distribution} {found.version} failed: "
            f"{type(err).__name__}: {err}",
            source=source,
            field="robot.layout",
        ) from None
    problem = wheel_problem(wheels)
    if problem:
        raise ConfigError(problem, source=source, field="robot.layout")
    return wheels


def build_model(config: Config, source: str = "<config>") -> Model:
    """Compile a config into a :class:`Model`, loading its plugins.

    Raises:
        ConfigError: invalid plugin options (field path included).
        PluginError: unknown or broken plugin.
    """
    wheels = _layout_wheels(config, source)
    names = tuple(w.name for w in wheels)
    positions = np.array([w.position for w in wheels], dtype=float)
    angles = config.initial.angles
    if angles is not None and len(angles) != len(wheels):
        raise ConfigError(
            f"{len(angles)} entries for {len(wheels)} wheels; give one angle per wheel, "
            "in wheel order",
            source=source,
            field="initial.angles",
        )

    def origin(spec: TermSpec, group: str) -> str:
        found = [f for f in find(group) if f.name == spec.type]
        return f"plugin {spec.type!r} from {found[0].distribution} {found[0].version}"

    def term(spec: TermSpec, group: str, base: type, field: str) -> object:
        try:
            return _term(spec, group, base, field, source, positions, names)
        except PluginError as err:
            raise PluginError(err.message, source=source, field=f"{field}.type") from None

    cost_specs = config.cost if isinstance(config.cost, list) else [config.cost]
    if not cost_specs:
        raise ConfigError("no cost given; add a [cost] table", source=source, field="cost")
    cost_fields = ["cost" if len(cost_specs) == 1 else f"cost[{i}]" for i in range(len(cost_specs))]
    costs = tuple(
        term(c, "swmr.costs", CostTerm, f) for c, f in zip(cost_specs, cost_fields, strict=True)
    )
    constraints = tuple(
        term(c, "swmr.constraints", ConstraintTerm, f"constraints[{i}]")
        for i, c in enumerate(config.constraints)
    )
    constraint_refs = tuple(
        (f"constraints[{i}]", origin(c, "swmr.constraints"))
        for i, c in enumerate(config.constraints)
    )
    cost_refs = tuple(
        (f, origin(c, "swmr.costs")) for c, f in zip(cost_specs, cost_fields, strict=True)
    )
    p = config.planner
    warnings = []
    # a chassis acceleration limit bounds every wheel's too (||H_n u|| <= ||H_n|| ||u||)
    if config.robot.reversible and not any(
        c.type in ("wheel_acceleration", "acceleration") for c in config.constraints
    ):
        warnings.append(
            f"{source}: robot.reversible = true and no wheel_acceleration (or acceleration) "
            "limit: a wheel could flip from +v to -v in one period; add a [[constraints]] "
            'table with type = "wheel_acceleration" or set reversible = false'
        )
    return Model(
        name=config.robot.name,
        wheel_names=names,
        positions=positions,
        H=characteristic_matrices(positions),
        steer_rate=config.limits.steer_rate,
        tau=p.tau,
        K=p.horizon,
        rho=p.rho,
        max_iterations=p.max_iterations,
        tolerance=p.tolerance,
        time_budget_ms=p.time_budget_ms,
        contraction=p.contraction,
        step_extension=p.step_extension,
        cost_tolerance=p.cost_tolerance,
        solver_tolerance=p.solver_tolerance,
        costs=costs,  # type: ignore[arg-type]
        constraints=constraints,  # type: ignore[arg-type]
        initial_velocity=np.array(config.initial.velocity, dtype=float),
        initial_angles=None if angles is None else np.array(angles, dtype=float),
        constraint_refs=constraint_refs,
        cost_refs=cost_refs,
        prediction=p.prediction,
        reversible=config.robot.reversible,
        warnings=tuple(warnings),
    )
