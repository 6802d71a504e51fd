"""A fault-injecting backend around a real one, to test what a control loop does on each fault."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import replace
from enum import StrEnum

import numpy as np

from ..errors import SolverError
from .base import (
    Array,
    Backend,
    ConicProgram,
    SolveResult,
    SolverOptions,
    SolverSession,
    SolveStatus,
)


class Fault(StrEnum):
    """What a solve does instead of answering."""

    RAISE = "raise"  # the backend raises (wrapped as SolverError, as clarabel_.py does)
    PANIC = "panic"  # a BaseException, as a pyo3 panic is
    NAN = "nan"  # "solved", with NaN in the answer
    GARBAGE = "garbage"  # "solved", with random finite numbers
    WRONG_LENGTH = "wrong_length"  # "solved", with an answer one entry short
    MAX_ITERATIONS = "max_iterations"  # the real answer, marked as cut at the iteration cap
    SLOW = "slow"  # the real answer after ``delay`` seconds (within the time limit if honoured)


class FaultBackend:
    """Wraps ``inner``; ``schedule(call)`` says which fault the ``call``-th solve (counted from
    1 over every session) injects, or None for a normal solve.

    Args:
        inner: The real backend.
        schedule: Call number -> fault or None.
        delay: Seconds a ``SLOW`` solve takes.
        honour_limit: A ``SLOW`` solve stops at its time limit (as Clarabel does between
            iterations) when True; blocks for the whole delay when False.
        seed: Seed of the garbage.
    """

    name = "faults"

    def __init__(
        self,
        inner: Backend,
        schedule: Callable[[int], Fault | None],
        delay: float = 0.0,
        honour_limit: bool = True,
        seed: int = 0,
    ):
        self.inner = inner
        self.schedule = schedule
        self.delay = delay
        self.honour_limit = honour_limit
        self.rng = np.random.default_rng(seed)
        self.calls = 0
        self.injected: list[Fault] = []

    def setup(self, program: ConicProgram, options: SolverOptions) -> SolverSession:
        """A session of the inner backend whose solves go through the schedule."""
        return _FaultSession(self, self.inner.setup(program, options), program.n)


class _FaultSession:
    def __init__(self, owner: FaultBackend, session: SolverSession, n: int):
        self.owner, self.session, self.n = owner, session, n

    def update(
        self, *, A_data: Array | None = None, b: Array | None = None, q: Array | None = None
    ) -> None:
        self.session.update(A_data=A_data, b=b, q=q)

    def solve(self, time_limit: float | None = None) -> SolveResult:
        o = self.owner
        o.calls += 1
        fault = o.schedule(o.calls)
        if fault is None:
            return self.session.solve(time_limit)
        o.injected.append(fault)
        if fault is Fault.RAISE:
            raise SolverError("injected fault: the backend raised")
        if fault is Fault.PANIC:
            try:
                raise BaseException("injected panic")  # as pyo3's PanicException
            except BaseException as err:  # wrapped as clarabel_.py wraps a real one
                raise SolverError(f"injected fault: {err}") from None
        started = time.perf_counter()
        # a blocking SLOW fault ignores the limit, its real solve too (whose own cut would
        # depend on the machine's speed)
        blocking = fault is Fault.SLOW and not o.honour_limit
        real = self.session.solve(None if blocking else time_limit)
        if fault is Fault.SLOW:
            wait = o.delay
            cut = o.honour_limit and time_limit is not None and time_limit < wait
            if cut:
                wait = max(time_limit or 0.0, 0.0)
            time.sleep(max(0.0, wait - (time.perf_counter() - started)))
            status = SolveStatus.MAX_TIME if cut else real.status
            return replace(real, status=status, solve_time=time.perf_counter() - started)
        if fault is Fault.MAX_ITERATIONS:
            return replace(real, status=SolveStatus.MAX_ITERATIONS)
        n = self.n
        answers = {
            Fault.NAN: np.full(n, np.nan),
            Fault.GARBAGE: o.rng.normal(scale=10.0, size=n),
            Fault.WRONG_LENGTH: np.zeros(n - 1),
        }
        return SolveResult.checked(
            SolveStatus.SOLVED, answers[fault], None, n, 0, real.iterations, real.solve_time
        )
