"""The Clarabel backend: the only module that imports clarabel."""

from __future__ import annotations

import math
import signal
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import clarabel
import numpy as np

from ..errors import SolverError
from .base import Array, ConeKind, ConicProgram, SolveResult, SolverOptions, SolveStatus

_STATUS = {
    "Solved": SolveStatus.SOLVED,
    "AlmostSolved": SolveStatus.ALMOST_SOLVED,
    "MaxIterations": SolveStatus.MAX_ITERATIONS,
    "MaxTime": SolveStatus.MAX_TIME,
    "CallbackTerminated": SolveStatus.MAX_TIME,  # only the time limit's callback stops it
    "PrimalInfeasible": SolveStatus.PRIMAL_INFEASIBLE,
    "AlmostPrimalInfeasible": SolveStatus.PRIMAL_INFEASIBLE,
    "DualInfeasible": SolveStatus.DUAL_INFEASIBLE,
    "AlmostDualInfeasible": SolveStatus.DUAL_INFEASIBLE,
    "NumericalError": SolveStatus.NUMERICAL_ERROR,
    "InsufficientProgress": SolveStatus.INSUFFICIENT_PROGRESS,
}


def _wrap(what: str, err: BaseException) -> SolverError:
    return SolverError(f"Clarabel failed in {what}: {type(err).__name__}: {err}")


def _cone(kind: ConeKind, dim: int) -> Any:
    if kind is ConeKind.ZERO:
        return clarabel.ZeroConeT(dim)
    if kind is ConeKind.NONNEG:
        return clarabel.NonnegativeConeT(dim)
    return clarabel.SecondOrderConeT(dim)


def _settings(options: SolverOptions) -> Any:
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    if options.presolve is not None:
        settings.presolve_enable = options.presolve
    if options.tolerance is not None:
        for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
            setattr(settings, name, options.tolerance)
        settings.tol_ktratio = 10 * options.tolerance
    if options.refinement is not None:
        settings.iterative_refinement_enable = options.refinement
    if options.refinement_tolerance is not None:
        settings.iterative_refinement_reltol = options.refinement_tolerance
        settings.iterative_refinement_abstol = options.refinement_tolerance
    return settings


class _Watch:
    """Clarabel's termination callback, called as each interior-point iteration begins: stop
    when one more iteration, as long as the last one, would end past the deadline (unless
    the iterate already meets the tolerances: Clarabel then reports it solved), or when a
    signal came during the solve.

    It refers to nothing but its numbers: the Rust solver holds it, and a reference back to
    the session would make a cycle the collector cannot see (Clarabel's solver type does not
    take part in garbage collection).
    """

    __slots__ = ("_feas", "_gap_abs", "_gap_rel", "deadline", "last", "signal")

    def __init__(self, settings: Any):
        self.deadline = math.inf  # perf_counter() value the current solve must end by
        self.last = 0.0  # when the last iteration began
        self.signal: tuple[signal.Signals, Any] | None = None  # deferred during a solve
        self._feas = float(settings.tol_feas)
        self._gap_abs = float(settings.tol_gap_abs)
        self._gap_rel = float(settings.tol_gap_rel)

    def __call__(self, info: Any) -> bool:
        if self.signal is not None:
            return True
        now = time.perf_counter()
        gap, self.last = now - self.last, now
        if now + gap <= self.deadline:
            return False
        # converged already: let Clarabel's own test (after this callback) say so
        converged = info.res_primal <= self._feas and info.res_dual <= self._feas
        return not (converged and (info.gap_abs <= self._gap_abs or info.gap_rel <= self._gap_rel))


#: Signals whose Python handlers would run inside the callback, where pyo3 prints and swallows
#: an exception (KeyboardInterrupt) or exits the process on SystemExit (errors.Terminated)
#: without unwinding: during a budgeted solve they are recorded, then handled after it.
_DEFERRED = (signal.SIGINT, signal.SIGTERM)


@contextmanager
def _signals_deferred(watch: _Watch) -> Iterator[None]:
    """Record SIGINT and SIGTERM while Clarabel solves (the callback then stops it), and pass
    them to their own handlers once it has returned (main thread only: Python runs signal
    handlers there, so elsewhere none can land in the callback)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def record(signum: int, frame: Any) -> None:
        watch.signal = (signal.Signals(signum), frame)

    previous = {sig: signal.signal(sig, record) for sig in _DEFERRED}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        caught, watch.signal = watch.signal, None
        if caught is not None:
            handler = previous[caught[0]]
            if callable(handler):
                handler(*caught)
            elif handler == signal.SIG_DFL:
                signal.raise_signal(caught[0])


class ClarabelSession:
    """A Clarabel solver kept across solves; ``update`` refreshes numbers in place."""

    def __init__(self, program: ConicProgram, options: SolverOptions):
        self._n, self._m = program.n, program.m
        self._settings = _settings(options)
        self._settings.input_sparse_dropzeros = False  # the pattern must survive for update()
        # A time limit is kept on the wall clock by a callback between interior-point
        # iterations, not by Clarabel's time_limit: Clarabel's own clock ran 0.2-0.5 ms ahead
        # of the wall time of our solves (more than the setup), cutting 1 ms budgets in half.
        self._watch = _Watch(self._settings)
        self._watching = False  # the callback is installed (at the first finite limit)
        cones: list[Any] = []
        # consecutive second-order cones of one size are the common case: build them in a run
        for spec in program.cones:
            cones.append(_cone(spec.kind, spec.dim))
        try:
            self._solver = clarabel.DefaultSolver(
                program.P, program.q, program.A, program.b, cones, self._settings
            )
        except BaseException as err:
            if isinstance(err, KeyboardInterrupt | SystemExit):
                raise
            raise _wrap("setup", err) from None
        self._pending: dict[str, Any] = {}
        self._A_sent = np.array(program.A.data, dtype=float)  # A's values as Clarabel has them

    def update(
        self, *, A_data: Array | None = None, b: Array | None = None, q: Array | None = None
    ) -> None:
        """Queue new numbers; they reach Clarabel with the next solve (one update call)."""
        if A_data is not None:
            self._pending["A"] = A_data
        if b is not None:
            self._pending["b"] = b
        if q is not None:
            self._pending["q"] = q

    def _data(self) -> tuple[dict[str, Any], tuple[Any, Any] | None]:
        """The queued numbers as Clarabel's update takes them fastest, and the A entries to
        record as sent once it has: pyo3 reads a list several times faster than an array,
        and of A only the entries that changed are sent (a period changes about a tenth of
        them): the same numbers in a third of the time."""
        data: dict[str, Any] = {}
        sent = None
        for name, values in self._pending.items():
            if name == "A":
                changed = np.flatnonzero(values != self._A_sent)
                if changed.size:
                    sent = changed, values[changed]
                    data["A"] = (changed.tolist(), sent[1].tolist())
            else:
                data[name] = values.tolist()
        return data, sent

    def solve(self, time_limit: float | None = None) -> SolveResult:
        """Solve with the current numbers; any Clarabel failure becomes a SolverError."""
        started = time.perf_counter()
        limit = math.inf if time_limit is None else time_limit
        watch = self._watch
        watch.deadline, watch.last = started + limit, started
        try:
            if math.isfinite(limit) and not self._watching:
                self._solver.set_termination_callback(watch)
                self._watching = True
            data, sent = self._data()
            if data:
                self._solver.update(**data)
                if sent is not None:
                    self._A_sent[sent[0]] = sent[1]
            if self._watching:
                with _signals_deferred(watch):
                    sol = self._solver.solve()
            else:
                sol = self._solver.solve()
        except BaseException as err:
            # Clarabel applies an update's parts one by one: after a failure what it holds is
            # unknown, so the next update sends all of A (NaN differs from every value)
            self._A_sent[:] = np.nan
            if isinstance(err, KeyboardInterrupt | SystemExit):
                raise
            raise _wrap("solve", err) from None
        finally:
            self._pending = {}
        elapsed = time.perf_counter() - started
        status = _STATUS.get(str(sol.status), SolveStatus.UNSOLVED)
        # sol.z is converted from Rust only if someone reads the duals (the hot path does not)
        return SolveResult.checked(
            status, sol.x, lambda: sol.z, self._n, self._m, sol.iterations, elapsed
        )


class ClarabelBackend:
    """Clarabel (interior point, native second-order cones)."""

    name = "clarabel"

    def setup(self, program: ConicProgram, options: SolverOptions) -> ClarabelSession:
        """Set Clarabel up for ``program`` (KKT pattern and symbolic factorisation)."""
        return ClarabelSession(program, options)
