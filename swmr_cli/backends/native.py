"""The compiled backend ("native"): an interior-point solver in C that exploits the planner's
structure, built ahead of time from ``_native.c`` (see ``setup.py``; optional: without a C
compiler the package installs without it and :func:`available` is False).

What it solves: ``min 1/2 x'Px + q'x  s.t.  A x + s = b, s in K`` with K made of ZERO,
NONNEG and SOC cones, by the homogeneous self-dual embedding with Nesterov-Todd scaling and
Mehrotra's predictor-corrector (the method of Clarabel), on normal equations factorised as a
dense or banded ("envelope") LDL'. Infeasibility is reported only from a certificate that
meets Clarabel's tests (1e-8).

Each set-up takes a *plan* of the program's pattern from :mod:`.native_plan` (this
backend's private analysis: the substitution of equality-defined variables, the full path's
banded ordering, the cone blocks; cached by pattern), so that every solve only gathers
numbers and iterates, allocation-free. The substituted path (dense normal equations of the
variables left) is taken when the pattern allows it and the block E is invertible at
set-up; otherwise, and at any solve where E turns singular, the full path.

The contract with the planner (as Clarabel's backend keeps it): a time limit is checked at
the start of each interior-point iteration on the monotonic clock (MAX_TIME, with the current
iterate, when one more iteration as long as the last would pass the deadline and the
tolerances are not met yet); SIGINT and SIGTERM during a budgeted solve in the main thread
are recorded by a C handler chained to Python's, stop the solve at the next iteration and
are handled by Python after it returns; a non-finite or malformed number is a SolverError
at set-up or update, which then changes nothing.

Handover: a program without equality rows goes to Clarabel inside this backend (see
:class:`NativeBackend`): the planner's "small problems" are such programs, dense, of a new
size at every call and solved once, where Clarabel's set-up (0.1-0.2 ms) costs less than
this analysis (about 1 ms); every subproblem of the planner has its dynamics' equalities.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import SolverError
from .base import (
    Array,
    ConeKind,
    ConicProgram,
    SolveResult,
    SolverOptions,
    SolverSession,
    SolveStatus,
)
from .native_pattern import f64
from .native_plan import Plan, block_ok, cached_plan

try:
    from . import _native  # type: ignore[attr-defined]

    BUILD_ERROR: str | None = None
except ImportError as _err:  # no compiler at install time (setup.py builds it optionally)
    _native = None
    BUILD_ERROR = f"{type(_err).__name__}: {_err}"

#: Status codes of ``_native.c`` (its enum) in order.
_STATUS = (
    SolveStatus.SOLVED,
    SolveStatus.ALMOST_SOLVED,
    SolveStatus.MAX_ITERATIONS,
    SolveStatus.MAX_TIME,
    SolveStatus.PRIMAL_INFEASIBLE,
    SolveStatus.DUAL_INFEASIBLE,
    SolveStatus.NUMERICAL_ERROR,
    SolveStatus.INSUFFICIENT_PROGRESS,
)
#: The C code's answer when the substitution's block E is singular at the current numbers.
_SUBSTITUTION_FAILED = 8

#: Interior-point iterations before MAX_ITERATIONS (Clarabel's default is 200; the
#: planner's subproblems take 6-14).
MAX_ITERATIONS = 100


def available() -> bool:
    """The compiled extension was built and imports."""
    return _native is not None


_MAIN_THREAD = threading.main_thread()


@dataclass(frozen=True)
class _Settings:
    """The solver's settings from the backend-neutral options (Clarabel's defaults where an
    option is None)."""

    tol: float
    ref_tol: float
    ref_abs: float
    refine_max: int

    @staticmethod
    def of(options: SolverOptions) -> _Settings:
        tol = 1e-8 if options.tolerance is None else float(options.tolerance)
        rt = options.refinement_tolerance
        ref_tol = 1e-13 if rt is None else float(rt)
        ref_abs = 1e-12 if rt is None else float(rt)
        refine = 0 if options.refinement is False else 10
        if not (0.0 < tol < 1.0) or not (ref_tol > 0.0 and ref_abs > 0.0):
            raise SolverError(f"native: bad tolerances {options}")
        return _Settings(tol, ref_tol, ref_abs, refine)

    def opts(self, equalities: bool) -> tuple[float | int, ...]:
        """The C code's ``opts`` tuple (its order in ws_init)."""
        tol = self.tol
        return (
            tol,  # gap, absolute
            tol,  # gap, relative
            tol,  # feasibility
            1e-8,  # infeasibility certificate, absolute (Clarabel's default)
            1e-8,  # infeasibility certificate, relative
            10.0 * tol,  # kappa / tau
            max(5e-5, tol),  # reduced gap of ALMOST_SOLVED (Clarabel's)
            max(1e-4, tol),  # reduced feasibility of ALMOST_SOLVED
            self.ref_tol,
            self.ref_abs,
            # static regularisation: Clarabel's 1e-8 where equality rows make the KKT system
            # quasi-definite; the normal equations alone (positive semidefinite) take 1e-12,
            # small enough that there is nothing for refinement to correct
            1e-8 if equalities else 1e-12,
            2e-7,  # dynamic regularisation's replacement pivot (Clarabel's)
            MAX_ITERATIONS,
            self.refine_max,
        )


def _checked(program: ConicProgram) -> tuple[list[ConeKind], list[int]]:
    """The program's cones, after checking its shapes (SolverError if malformed)."""
    A, P = program.A, program.P
    try:
        m, n = (int(d) for d in A.shape)
        if A.format != "csc" or P.format != "csc" or P.shape != (n, n):
            raise ValueError("A and P must be scipy CSC matrices, P of shape (n, n)")
        nnz = len(A.data)
        if len(A.indptr) != n + 1 or A.indptr[0] != 0 or A.indptr[-1] != nnz:
            raise ValueError("A's CSC arrays are inconsistent")
        if len(A.indices) != nnz:
            raise ValueError("A's CSC arrays are inconsistent")
        if np.shape(program.q) != (n,) or np.shape(program.b) != (m,):
            raise ValueError(f"q must have {n} entries and b {m}")
    except (AttributeError, TypeError, ValueError) as err:
        raise SolverError(f"native: malformed program: {err}") from None
    kinds, dims = [], []
    for c in program.cones:
        try:
            kind, dim = ConeKind(c.kind), int(c.dim)
        except (AttributeError, TypeError, ValueError):
            raise SolverError(f"native: bad cone {c!r}") from None
        if dim < (1 if kind is ConeKind.SOC else 0) or dim != c.dim:
            raise SolverError(f"native: bad cone {c!r}")
        kinds.append(kind)
        dims.append(dim)
    if sum(dims) != m:
        raise SolverError(f"native: the cones cover {sum(dims)} rows, A has {m}")
    return kinds, dims


class _Core:
    """The C workspace of one plan."""

    def __init__(self, plan: Plan, settings: _Settings):
        assert _native is not None
        self.plan = plan
        try:
            self.ws = _native.Workspace(
                plan.dims, settings.opts(plan.equalities), plan.arrays + plan.floats
            )
        except (ValueError, MemoryError, TypeError) as err:
            raise SolverError(f"native: set-up failed: {err}") from None


class NativeSession:
    """A compiled solver kept across solves; ``update`` copies numbers in (checked finite).

    The session keeps references to the latest numbers it was given (no copy: the planner
    builds new arrays for every update), which the full path reads if the substitution's
    block turns singular at some solve.
    """

    def __init__(self, program: ConicProgram, options: SolverOptions):
        self._n, self._m = program.n, program.m
        self._settings = _Settings.of(options)
        self._program = program
        self._kinds, self._dims = _checked(program)
        A, b, q = f64(program.A.data), f64(program.b), f64(program.q)
        plan = cached_plan(program, self._kinds, self._dims, substitute=True)
        if plan.substituted and not (np.isfinite(A).all() and block_ok(plan, A)):
            plan = cached_plan(program, self._kinds, self._dims, substitute=False)
        self._core = _Core(plan, self._settings)
        self._full: _Core | None = None if plan.substituted else self._core
        self._A, self._b, self._q = A, b, q
        self._send(self._core.ws, A, b, q)

    @property
    def substituted(self) -> bool:
        """The equality-defined variables are substituted out (the dense reduced path)."""
        return self._core.plan.substituted

    @staticmethod
    def _send(ws: Any, A: Any, b: Any, q: Any) -> None:
        try:
            ws.update(A, b, q)
        except (ValueError, TypeError, BufferError):  # not float64 or not contiguous
            try:
                ws.update(f64(A), f64(b), f64(q))
            except (ValueError, TypeError, RuntimeError, BufferError) as err:
                raise SolverError(f"native: bad update: {err}") from None
        except RuntimeError as err:
            raise SolverError(f"native: bad update: {err}") from None

    def update(
        self, *, A_data: Array | None = None, b: Array | None = None, q: Array | None = None
    ) -> None:
        """Replace numbers (``A_data`` in ``A.data`` order); a non-finite one is a SolverError
        and changes nothing."""
        self._send(self._core.ws, A_data, b, q)
        if A_data is not None:
            self._A = A_data
        if b is not None:
            self._b = b
        if q is not None:
            self._q = q

    def _full_core(self) -> _Core:
        """The full path's workspace (built at the first singular block E), with the
        latest numbers."""
        if self._full is None:
            plan = cached_plan(self._program, self._kinds, self._dims, substitute=False)
            self._full = _Core(plan, self._settings)
        self._send(self._full.ws, self._A, self._b, self._q)
        return self._full

    def solve(self, time_limit: float | None = None) -> SolveResult:
        """Solve with the current numbers within ``time_limit`` seconds of wall time (checked
        at the start of each interior-point iteration, as Clarabel's callback does)."""
        started = time.perf_counter()
        limit = math.inf if time_limit is None else float(time_limit)
        # SIGINT/SIGTERM are deferred (in C) during a budgeted solve in the main thread
        defer = limit != math.inf and threading.current_thread() is _MAIN_THREAD
        x = np.empty(self._n)
        z = np.empty(self._m)
        try:
            # the budget counts from this call: what is left of it when the C code starts
            left = limit - (time.perf_counter() - started)
            code, iterations, caught, wrote = self._core.ws.solve(left, defer, x, z)
            if code == _SUBSTITUTION_FAILED:
                left = limit - (time.perf_counter() - started)
                code, iterations, caught, wrote = self._full_core().ws.solve(left, defer, x, z)
        except (ValueError, TypeError, RuntimeError, MemoryError) as err:
            raise SolverError(f"native: solve failed: {type(err).__name__}: {err}") from None
        if caught:
            _after_signal(caught)
        elapsed = time.perf_counter() - started
        status = _STATUS[code] if 0 <= code < len(_STATUS) else SolveStatus.NUMERICAL_ERROR
        return SolveResult.checked(
            status, x if wrote in (0, 2) else None, z if wrote in (0, 1) else None,
            self._n, self._m, iterations, elapsed,
        )  # fmt: skip


def _after_signal(signum: int) -> None:
    """A signal came during the solve: its Python handler (queued by the C handler chained
    to Python's) runs when this returns; one left at SIG_DFL is raised again now, so that
    its default action (terminating) happens after the solve rather than inside it."""
    try:
        handler = signal.getsignal(signum)
    except (ValueError, OSError):  # pragma: no cover - only SIGINT/SIGTERM come here
        return
    if handler == signal.SIG_DFL:
        signal.raise_signal(signum)


def has_equalities(program: ConicProgram) -> bool:
    """The program has an equality (ZERO cone) row."""
    return any(c.kind is ConeKind.ZERO and c.dim > 0 for c in program.cones)


class NativeBackend:
    """The compiled interior-point solver (see the module docstring).

    Args:
        handover: Programs without equality rows (the planner's small problems, each solved
            once) go to Clarabel, whose set-up costs less there than this backend's pattern
            analysis; False serves every program here (tests, benchmarks).

    Raises:
        SolverError: at set-up, when the extension was not built (see :func:`available`).
    """

    name = "native"

    def __init__(self, handover: bool = True):
        self.handover = handover

    def setup(self, program: ConicProgram, options: SolverOptions) -> SolverSession:
        """Analyse ``program``'s pattern (or take the cached plan) and set the C workspace
        up for it."""
        if _native is None:
            raise SolverError(f"native backend not built ({BUILD_ERROR})")
        if self.handover and not has_equalities(program):
            from .clarabel_ import ClarabelSession

            return ClarabelSession(program, options)
        return NativeSession(program, options)
