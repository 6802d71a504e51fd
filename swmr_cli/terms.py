"""The plugin contract: base classes of constraint and cost terms, and what they evaluate on."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray
from pydantic import BaseModel, ConfigDict

from .errors import Inputs
from .expressions import Cone, Horizon, Square

Array = NDArray[np.float64]


@dataclass(frozen=True)
class Unit:
    """The unit of a term's option, as ``swmr plugins`` and the docs show it: annotate the
    field, ``max: Annotated[PositiveFloat, Unit("m/s")]`` (the description stays prose)."""

    symbol: str


class TermOptions(BaseModel):
    """Base of every term's options model: unknown keys are errors."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class Trajectory:
    """A velocity sequence with its poses, as terms evaluate it.

    A plugin receives a guarded copy (:meth:`guarded`): its arrays are read-only copies of
    the planner's or the audit's own (made when it first reads each), compared with them
    byte for byte after the call.

    Used both on a predicted horizon (by the planner's feasibility check) and on a finished plan
    (by ``swmr check``).

    Attributes:
        nu: Chassis velocities, shape (T, 3) [m/s, m/s, rad/s].
        u: Increments nu^k - nu^(k-1), shape (T, 3); like ``poses``, may be given as a
            function.
        poses: World poses at the same samples, shape (T, 3) [m, m, rad]; may be given as a
            function, computed on first use (most terms never look at poses).
        positions: Wheel positions, shape (N, 2) [m].
        tau: Step [s].
        z: Wheel velocities if already computed (see :meth:`wheels`).
        fixed_rows: Leading rows whose pose the current decision cannot change (1 in a
            predicted horizon: xi^1 follows from nu^0, already commanded). A pose-only check
            should not fail those rows in a prediction; an audit passes 0.
    """

    def __init__(
        self,
        nu: Array,
        u: Array | Callable[[], Array],
        poses: Array | Callable[[], Array],
        positions: Array,
        tau: float,
        z: Array | None = None,
        fixed_rows: int = 0,
    ):
        self.nu = nu
        self._u = u
        self._poses = poses
        self.positions = positions
        self.tau = tau
        self.z = z
        self.fixed_rows = fixed_rows

    @property
    def u(self) -> Array:
        """Increments nu^k - nu^(k-1), shape (T, 3)."""
        if callable(self._u):
            self._u = np.asarray(self._u(), dtype=float)
        return self._u

    @property
    def poses(self) -> Array:
        """World poses, shape (T, 3) [m, m, rad]."""
        if callable(self._poses):
            self._poses = np.asarray(self._poses(), dtype=float)
        return self._poses

    def guarded(self, inputs: Inputs) -> Trajectory:
        """A copy for one call of plugin code: every array a read-only copy recorded in
        ``inputs``, made when the plugin first reads it (``u`` and ``poses`` are computed
        here once, on first use, and copied); what it never reads costs nothing."""
        return _GuardedTrajectory(self, inputs)

    def wheels(self) -> Array:
        """Wheel velocities z_n = H_n nu at every row, shape (T, N, 2) [m/s]."""
        if self.z is not None:
            return self.z
        d = self.positions
        nu = self.nu
        return np.stack(
            [nu[:, 0:1] - nu[:, 2:3] * d[:, 1], nu[:, 1:2] + nu[:, 2:3] * d[:, 0]], axis=-1
        )


class _GuardedTrajectory(Trajectory):
    """:meth:`Trajectory.guarded`'s copy: each array is given (a read-only copy recorded in
    the call's :class:`~swmr_cli.errors.Inputs`) on its first read, and the same copy on
    every later one. Assigning an attribute rebinds it on this copy only."""

    def __init__(self, source: Trajectory, inputs: Inputs):  # no super(): nothing copied yet
        self._source = source
        self._inputs = inputs
        self._given: dict[str, Array | None] = {}
        self.tau = float(source.tau)
        self.fixed_rows = int(source.fixed_rows)

    def _get(self, name: str) -> Array | None:
        given = self._given
        if name not in given:
            ours = getattr(self._source, name)
            given[name] = None if ours is None else self._inputs.give("traj." + name, ours)
        return given[name]

    @property
    def nu(self) -> Array:
        out = self._get("nu")
        assert out is not None
        return out

    @nu.setter
    def nu(self, value: Array) -> None:
        self._given["nu"] = value

    @property
    def positions(self) -> Array:
        out = self._get("positions")
        assert out is not None
        return out

    @positions.setter
    def positions(self, value: Array) -> None:
        self._given["positions"] = value

    @property
    def z(self) -> Array | None:
        return self._get("z")

    @z.setter
    def z(self, value: Array | None) -> None:
        self._given["z"] = value

    @property
    def u(self) -> Array:
        out = self._get("u")
        assert out is not None
        return out

    @property
    def poses(self) -> Array:
        out = self._get("poses")
        assert out is not None
        return out


@dataclass(frozen=True)
class Evaluation:
    """One check of a term on a trajectory: feasible where ``used <= limit``.

    Attributes:
        name: What is checked, e.g. ``"wheel_speed[fl]"``.
        used: Value per row, shape (T,).
        limit: The bound the value must not exceed.
        unit: Unit of ``used`` and ``limit``, for reports.
        wheel: The wheel this check is about, or None (a check of the whole robot); optional,
            it labels the rows in the explanation of what limits a plan (``swmr plan``'s
            binding limits), which otherwise names them by ``name``.
    """

    name: str
    used: Array
    limit: float
    unit: str = ""
    wheel: str | None = None


class ConstraintTerm(ABC):
    """A convex constraint set U_j (eq. 10b) over the whole horizon.

    Subclasses set ``Options`` to their pydantic options model and implement :meth:`cones`
    (what the solver sees) and :meth:`evaluate` (what the feasibility check and the audit see).
    Both must describe the same convex set.
    """

    Options: ClassVar[type[TermOptions]] = TermOptions
    #: True (the safe default): :meth:`cones` is called every control period. Set False when the
    #: cones depend only on the layout and options (not on nu^0, u^1, poses or the reference),
    #: so they are built once; the core verifies that claim when it compiles the horizon.
    time_varying: ClassVar[bool] = True

    def __init__(self, options: TermOptions, positions: Array, wheel_names: Sequence[str]):
        self.options = options
        self.positions = positions
        self.wheel_names = list(wheel_names)

    @abstractmethod
    def cones(self, h: Horizon) -> Sequence[Cone]:
        """Cone blocks for steps 1..K, written on the handles of ``h``."""

    @abstractmethod
    def evaluate(self, traj: Trajectory) -> Sequence[Evaluation]:
        """Evaluate the constraint on every row of ``traj``."""

    def about(self, h: Horizon, nu_hat: Array) -> Sequence[Cone] | None:
        """Optional: the cones of Algorithm 1's subproblem about its iterate ``nu_hat``
        (nu^1..nu^K, shape (K, 3), a plan that passed the exact check), for a term whose set
        is not convex: a convex inner set about the iterate, as the core's steering cones
        are (every point in it meets the term, the iterate is in it). Called every iteration
        of a time-varying term that overrides it; the blocks must have the kinds and fit the
        pattern of :meth:`cones` (whose blocks stay the period's, e.g. for the small problems).
        The default, None, keeps :meth:`cones`' blocks in every iteration.
        """
        return None

    def relaxed(self, factor: float) -> ConstraintTerm | None:
        """A copy of this term with its limits ``factor`` times as loose (``factor`` > 1), or
        None when it has no limit to scale (the default: ``swmr plan --explain`` then reports
        the term as one it cannot relax).

        Optional: a plugin that overrides it lets ``--explain`` measure what relaxing it buys.
        """
        return None

    def satisfied(self, traj: Trajectory, margin: float) -> bool:
        """Whether every row meets every evaluation with a relative margin:
        ``used <= limit - margin * |limit|`` (NaN fails).

        The planner calls this on every candidate plan; the default runs :meth:`evaluate`.
        A term may override it with a faster check of exactly the same set.
        """
        rows = traj.nu.shape[0]
        for ev in self.evaluate(traj):
            used = np.asarray(ev.used, dtype=float)
            limit = float(ev.limit)
            if used.shape != (rows,) or not math.isfinite(limit):
                raise ValueError(evaluation_problem([ev], rows))
            if not used.max() <= limit - margin * abs(limit):
                # NaN from a sane trajectory is the term's fault, not the candidate's
                problem = evaluation_problem([ev], rows)
                if problem and bool(np.abs(traj.nu).max() < 1e100):
                    raise ValueError(problem)
                return False
        return True


def evaluation_problem(evaluations: Sequence[Evaluation], rows: int) -> str | None:
    """What is wrong with a term's evaluations of ``rows`` rows (None when nothing is): one
    value per row, no NaN in them, a finite limit (the one rule for the planner and the audit:
    a limit of inf or NaN is refused, never read as "no limit"; a check with nothing to bound
    returns no Evaluation, or -inf as the value of a row with nothing to check)."""
    for ev in evaluations:
        if not isinstance(ev, Evaluation):
            return f"returned {type(ev).__name__} from evaluate(), not an Evaluation"
        name = ev.name if isinstance(ev.name, str) else repr(ev.name)
        used = np.asarray(ev.used, dtype=float)
        if used.shape != (rows,):
            return f"{name}: evaluate() returned shape {used.shape} for {rows} rows"
        # -inf is allowed: "nothing to check in this row" (e.g. a pose the decision cannot move)
        if np.isnan(used).any():
            return f"{name}: evaluate() returned NaN"
        limit = float(ev.limit)
        if not math.isfinite(limit):
            return f"{name}: evaluate() returned a limit of {limit}; return a finite limit"
    return None


def plain(ev: Evaluation) -> Evaluation:
    """An evaluation (already checked by :func:`evaluation_problem`) as plain values: the
    used values a float array of its own, the limit a float, the name and unit strings."""
    wheel = None if ev.wheel is None else str(ev.wheel)
    used = np.array(ev.used, dtype=float)
    return Evaluation(str(ev.name), used, float(ev.limit), str(ev.unit), wheel)


class CostTerm(ABC):
    """A convex quadratic cost g(u) of the planner."""

    Options: ClassVar[type[TermOptions]] = TermOptions

    def __init__(self, options: TermOptions, positions: Array, wheel_names: Sequence[str]):
        self.options = options
        self.positions = positions
        self.wheel_names = list(wheel_names)

    @abstractmethod
    def squares(self, h: Horizon) -> Sequence[Square]:
        """Weighted squares whose sum is the cost over steps 1..K."""


class LayoutTerm(ABC):
    """A wheel layout: turns its options into named wheel positions (chassis frame, m)."""

    Options: ClassVar[type[TermOptions]] = TermOptions

    def __init__(self, options: TermOptions):
        self.options = options

    @abstractmethod
    def wheels(self) -> list[tuple[str, tuple[float, float]]]:
        """(name, (x, y)) per wheel, in plan column order; x forward, y left [m]."""
