"""The backend-neutral conic program, the solver protocol and its typed result."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]


class ConeKind(StrEnum):
    """Kinds of cone a program's rows belong to (``A x + s = b``, ``s`` in the cone)."""

    ZERO = "zero"
    NONNEG = "nonneg"
    SOC = "soc"


@dataclass(frozen=True)
class ConeSpec:
    """One cone of a program: its kind and number of rows.

    For ``SOC`` the first row is the bound t of ``||v|| <= t``.
    """

    kind: ConeKind
    dim: int


@dataclass(frozen=True)
class ConicProgram:
    """``min 1/2 x' P x + q' x  s.t.  A x + s = b, s in K`` (the rows of K in ``cones`` order).

    Attributes:
        P: Upper triangle of the quadratic cost, scipy CSC, shape (n, n).
        q: Linear cost, shape (n,).
        A: Constraint matrix, scipy CSC, shape (m, n). Its sparsity pattern is what a backend
            sets up once; :meth:`SolverSession.update` may replace its values (``A.data``
            order) but never the pattern.
        b: Right-hand side, shape (m,).
        cones: Cones in row order; their dims add up to m.
    """

    P: Any
    q: Array
    A: Any
    b: Array
    cones: tuple[ConeSpec, ...]

    @property
    def n(self) -> int:
        """Number of variables."""
        return int(self.A.shape[1])

    @property
    def m(self) -> int:
        """Number of constraint rows."""
        return int(self.A.shape[0])


@dataclass(frozen=True)
class SolverOptions:
    """Settings every backend understands (a backend maps them onto its own).

    None leaves the backend's own default.

    Attributes:
        tolerance: Feasibility and duality-gap tolerance (absolute and relative).
        refinement_tolerance: Tolerance of the iterative refinement of the KKT solves.
        refinement: Refine the KKT solves iteratively at all.
        presolve: Let the backend drop or merge rows (off when the pattern must stay fixed for
            ``update``).
    """

    tolerance: float | None = None
    refinement_tolerance: float | None = None
    refinement: bool | None = None
    presolve: bool | None = None


class SolveStatus(StrEnum):
    """How a solve ended, independent of the backend."""

    SOLVED = "solved"
    ALMOST_SOLVED = "almost_solved"
    MAX_ITERATIONS = "max_iterations"
    MAX_TIME = "max_time"
    PRIMAL_INFEASIBLE = "primal_infeasible"
    DUAL_INFEASIBLE = "dual_infeasible"
    NUMERICAL_ERROR = "numerical_error"
    INSUFFICIENT_PROGRESS = "insufficient_progress"
    UNSOLVED = "unsolved"

    @property
    def infeasible(self) -> bool:
        """The backend claims there is no solution (the answer is a certificate, not a point)."""
        return self in (SolveStatus.PRIMAL_INFEASIBLE, SolveStatus.DUAL_INFEASIBLE)


@dataclass(frozen=True)
class SolveResult:
    """A backend's answer.

    Attributes:
        status: How the solve ended.
        x: Primal point, shape (n,), or None when the backend gave none or one of the wrong
            shape or with a non-finite entry (checked here, once, for every backend).
        iterations: The backend's own iterations (interior-point steps for Clarabel).
        solve_time: Wall time of the update and solve calls [s].
        z_raw: The dual variables as the backend gave them, or a function returning them
            (see :attr:`z`).
        m: Number of constraint rows (the expected size of ``z``).
    """

    status: SolveStatus
    x: Array | None
    iterations: int
    solve_time: float
    z_raw: Any = None
    m: int = 0

    @staticmethod
    def checked(
        status: SolveStatus,
        x: Any,
        z: Any,
        n: int,
        m: int,
        iterations: int,
        solve_time: float,
    ) -> SolveResult:
        """A result whose ``x`` is kept only when finite and of the right shape."""
        return SolveResult(status, _vector(x, n), max(int(iterations), 0), solve_time, z, m)

    @property
    def z(self) -> Array | None:
        """Dual variables of the constraint rows, shape (m,), or None when missing, of the
        wrong shape or not finite (converted on first use: the hot path never reads them)."""
        raw = self.z_raw() if callable(self.z_raw) else self.z_raw
        return _vector(raw, self.m)

    @property
    def usable(self) -> bool:
        """A finite primal point that is worth checking (any status but a certificate)."""
        return self.x is not None and not self.status.infeasible


def _vector(v: Any, size: int) -> Array | None:
    if v is None:
        return None
    try:
        arr = np.array(v, dtype=float)  # a copy: some backends hand out views of their buffers
    except (TypeError, ValueError):
        return None
    if arr.shape != (size,) or not math.isfinite(float(arr.sum())):  # finite iff every entry is
        return None
    return arr


def primal_violation(program: ConicProgram, x: Array) -> float:
    """How far ``x`` is from feasible for ``program``: the largest cone violation of
    ``s = b - A x`` (0 when every cone holds), to tell an answer from garbage."""
    s = program.b - program.A @ x
    worst = 0.0
    row = 0
    for cone in program.cones:
        part = s[row : row + cone.dim]
        if cone.kind is ConeKind.ZERO:
            worst = max(worst, float(np.abs(part).max(initial=0.0)))
        elif cone.kind is ConeKind.NONNEG:
            worst = max(worst, float(-part.min(initial=0.0)))
        else:
            worst = max(worst, float(np.linalg.norm(part[1:]) - part[0]))
        row += cone.dim
    return worst


class SolverSession(Protocol):
    """A solver set up for one program pattern, refreshed with new numbers."""

    def update(
        self, *, A_data: Array | None = None, b: Array | None = None, q: Array | None = None
    ) -> None:
        """Replace numbers of the program (``A_data`` in ``A.data`` order; pattern unchanged)."""

    def solve(self, time_limit: float | None = None) -> SolveResult:
        """Solve with the current numbers within ``time_limit`` seconds (None: no limit).

        Raises:
            SolverError: the backend failed (its exception, whatever it was, is wrapped).
        """


class Backend(Protocol):
    """A conic solver: one file under ``swmr_cli/backends/`` implements this."""

    name: str

    def setup(self, program: ConicProgram, options: SolverOptions) -> SolverSession:
        """Set the solver up for ``program``'s pattern (the expensive part, done once).

        Raises:
            SolverError: the backend failed to set up.
        """


def solve_once(
    backend: Backend,
    program: ConicProgram,
    options: SolverOptions,
    time_limit: float | None = None,
) -> SolveResult:
    """Set up and solve a program that is used only once (e.g. a small phase-1 problem)."""
    return backend.setup(program, options).solve(time_limit)
