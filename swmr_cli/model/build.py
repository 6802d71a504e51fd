"""Turn a validated config into the planner's model: numbers, plugin terms and settings."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from ..errors import ConfigError, Inputs, PluginError, plugin_call
from ..kinematics import characteristic_matrices
from ..terms import (
    Array,
    ConstraintTerm,
    CostTerm,
    Evaluation,
    Trajectory,
    evaluation_problem,
    plain,
)
from .config import Config, TermSpec
from .loading import layout_wheels, load_term
from .registry import find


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
        constraint_types, cost_types: Per term, the plugin's name (its table's ``type``).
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
        backend: The subproblems' solver backend by name (``auto``: the compiled one when
            built, else Clarabel).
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
    constraint_types: tuple[str, ...] = ()
    cost_types: tuple[str, ...] = ()
    contraction: str = "ball"
    step_extension: float = 4.0
    cost_tolerance: float = 1e-4
    solver_tolerance: float = 1e-6
    plant: str = "exact"
    prediction: str = "exact"
    reversible: bool = False
    warnings: tuple[str, ...] = ()
    backend: str = "auto"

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
    def tail_scale(self) -> float | None:
        """Under a force limit (``module_force``), the scale 1 - 1/J of the first step of the
        braking profile it checks ahead of every plan (J steps to rest), the smallest over
        such terms; else None (see :func:`swmr_cli.planner.starts.moving.warm_brake`)."""
        steps = [
            int(t.brake_steps(self.tau))  # type: ignore[attr-defined]
            for t in self.constraints
            if callable(getattr(t, "brake_steps", None))
        ]
        return 1.0 - 1.0 / min(steps) if steps else None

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
        err = PluginError(f"{origin} {problem}; fix or update that plugin", field=field)
        types = self.constraint_types if kind == "constraint" else self.cost_types
        err.plugin = types[index] if index < len(types) else type(terms[index]).__name__
        return err

    def evaluate(self, index: int, traj: Trajectory) -> list[Evaluation]:
        """Constraint term ``index`` evaluated on a guarded copy of ``traj``; a plugin that
        fails, breaks the contract (:func:`~swmr_cli.terms.evaluation_problem`) or changes
        its input is named. The evaluations are the plugin's, as plain float arrays."""
        term = self.constraints[index]
        inputs = Inputs()
        mine = traj.guarded(inputs)
        rows = traj.nu.shape[0]

        def run() -> list[Evaluation] | str:
            evaluations = list(term.evaluate(mine))
            wrong = evaluation_problem(evaluations, rows)
            return wrong if wrong is not None else [plain(ev) for ev in evaluations]

        out = plugin_call(run, self._blamer("constraint", index), "evaluate()", inputs)
        if isinstance(out, str):
            raise self.blame("constraint", index, out)
        return out

    def _blamer(self, kind: str, index: int) -> Callable[[str], PluginError]:
        """:meth:`blame` for one term, as :func:`~swmr_cli.errors.plugin_call` takes it."""
        return lambda problem: self.blame(kind, index, problem)

    @cached_property
    def satisfied_calls(
        self,
    ) -> tuple[tuple[ConstraintTerm, Callable[[str], PluginError], str], ...]:
        """Per constraint term: the term, its :meth:`_blamer` and the name of the method
        its ``satisfied`` runs (``evaluate()`` when it keeps the base class's), made once
        for the exact check's every call."""
        return tuple(
            (
                term,
                self._blamer("constraint", t),
                "evaluate()" if type(term).satisfied is ConstraintTerm.satisfied else "satisfied()",
            )
            for t, term in enumerate(self.constraints)
        )

    def spin_ceiling(self) -> float:
        """The fastest turn in place [rad/s], either way round, every constraint term allows
        (held over a period, bisected on the terms' own evaluations); inf when no term
        bounds it.
        For warnings only (a reference in degrees): the planner never relies on it."""
        from ..terms import Trajectory

        def allowed(omega: float) -> bool:  # either way round
            for spin in (omega, -omega):
                nu = np.array([[0.0, 0.0, spin]])
                traj = Trajectory(nu, np.zeros((1, 3)), np.zeros((1, 3)), self.positions, self.tau)
                if all(
                    float(np.max(ev.used)) <= ev.limit
                    for index in range(len(self.constraints))
                    for ev in self.evaluate(index, traj)
                ):
                    return True
            return False

        hi = 1e3  # bounds.MAX_SPEED [rad/s]
        if allowed(hi) or not allowed(0.0):  # nothing bounds it, or the terms say nothing
            return math.inf
        lo = 0.0
        for _ in range(30):  # 1e3 / 2^30: far below any spin that matters here
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if allowed(mid) else (lo, mid)
        return lo

    def with_settings(self, **changes: object) -> Model:
        """A copy with some settings replaced (e.g. ``K``, ``max_iterations``, ``rho``).

        Raises:
            ConfigError: a ``prediction``, ``plant`` or ``contraction`` that does not exist.
        """
        from dataclasses import replace

        from ..motion import PLANTS, PREDICTIONS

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


def build_model(config: Config, source: str = "<config>") -> Model:
    """Compile a config into a :class:`Model`, loading its plugins.

    Raises:
        ConfigError: invalid plugin options (field path included).
        PluginError: unknown or broken plugin.
    """
    wheels = layout_wheels(config, source)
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
            return load_term(spec, group, base, field, source, positions, names)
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
    for i, t in enumerate(constraints):  # a term that reads the robot's table (module_force)
        uses_robot = getattr(t, "uses_robot", None)
        problem = uses_robot(config.robot.wheel_radius) if callable(uses_robot) else None
        if problem:
            at, _, fix = problem.partition(": ")
            raise ConfigError(fix, source=source, field=f"constraints[{i}].{at}")
    constraint_refs = tuple(
        (f"constraints[{i}]", origin(c, "swmr.constraints"))
        for i, c in enumerate(config.constraints)
    )
    cost_refs = tuple(
        (f, origin(c, "swmr.costs")) for c, f in zip(cost_specs, cost_fields, strict=True)
    )
    p = config.planner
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
        constraint_types=tuple(c.type for c in config.constraints),
        cost_types=tuple(c.type for c in cost_specs),
        prediction=p.prediction,
        reversible=config.robot.reversible,
        warnings=_warnings(config, source),
        backend=p.backend,
    )


def _warnings(config: Config, source: str) -> tuple[str, ...]:
    """One line each about a layout that loads but may not be what was meant."""
    out = []
    # a chassis acceleration limit bounds every wheel's too (||H_n u|| <= ||H_n|| ||u||); a
    # module force limit bounds the wrench, so the chassis' acceleration and every wheel's
    if config.robot.reversible and not any(
        c.type in ("wheel_acceleration", "acceleration", "module_force") for c in config.constraints
    ):
        out.append(
            f"{source}: robot.reversible = true and no wheel_acceleration (or acceleration, "
            "module_force) limit: a wheel could flip from +v to -v in one period; add a "
            "[[constraints]] "
            'table with type = "wheel_acceleration" or set reversible = false'
        )
    return tuple(out)
