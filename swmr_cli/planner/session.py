"""The backend session of the planner's subproblems, kept across iterations and periods, and the
running estimates of how long its work takes."""

from __future__ import annotations

import time

from ..backends import Backend, SolveResult, SolverOptions, SolverSession, SolveStatus
from ..errors import SolverError
from ..program.iteration import conic_program
from ..program.structure import Structure
from ..terms import Array

#: The solver's gap and feasibility tolerances (Clarabel's defaults are 1e-8).
SOLVER_TOLERANCE = 1e-6


#: Time kept back from a subproblem's time limit for what follows the solve in the same
#: iteration (exact check, backoff, bookkeeping) [s].
POST_SOLVE_RESERVE = 1e-4


def subproblem_options(tolerance: float = SOLVER_TOLERANCE) -> SolverOptions:
    """Settings of the planner's subproblems, with gap and feasibility ``tolerance``.

    Every answer is re-checked exactly in float64 and backed off if needed, so the KKT
    refinement need not go to 1e-13: 1e-8 keeps the same interior-point iterations and answer
    on the paper scenario and saves about a fifth of the solve time. The layout's
    ``[planner] solver_tolerance`` (default 1e-6) sets the rest.
    No presolve: the pattern must stay fixed for ``update``.
    """
    return SolverOptions(tolerance=tolerance, refinement_tolerance=1e-8, presolve=False)


#: The subproblem settings at :data:`SOLVER_TOLERANCE`.
SUBPROBLEM_OPTIONS = subproblem_options()


def unusable_reason(result: SolveResult) -> str:
    """Why an answer cannot be used: the backend's status, or ``bad_answer`` when it claimed
    a solution but gave no finite point of the right size."""
    if result.status in (SolveStatus.SOLVED, SolveStatus.ALMOST_SOLVED):
        return "bad_answer"
    return result.status.value


class SubproblemSolver:
    """The backend session of one structure, kept across iterations and control periods.

    The session is set up at the first solve, with that subproblem's own numbers (a backend
    may scale the problem by them), and refreshed with ``update`` afterwards.

    Args:
        structure: The compiled pattern.
        backend: The solver backend.
        reuse: False sets the backend up again for every solve (a benchmark baseline).
        options: The backend's settings (see :func:`subproblem_options`).
    """

    def __init__(
        self,
        structure: Structure,
        backend: Backend,
        reuse: bool = True,
        options: SolverOptions = SUBPROBLEM_OPTIONS,
    ):
        self.structure = structure
        self.backend = backend
        self.reuse = reuse
        self.options = options
        #: The work after a solve in one iteration (backoff, exact checks, step extension) as
        #: :func:`running_estimate` tracks it [s]: 1.5 times it (at least
        #: :data:`POST_SOLVE_RESERVE`) is kept back from each subproblem's limit.
        self.post_s = POST_SOLVE_RESERVE
        #: The same for one exact check of a candidate (complete, g, is_feasible) [s].
        self.check_s = 0.0
        self._session: SolverSession | None = None
        self._A_data: Array | None = None

    def solve(
        self, A_data: Array | None, b: Array, q: Array, time_limit: float | None
    ) -> SolveResult:
        """Solve ``min 1/2 x'Px + q'x, Ax + s = b, s in K`` (``A_data`` None: unchanged).

        Returns:
            The backend's result, its ``solve_time`` covering setup too.

        Raises:
            SolverError: the backend failed; the session is dropped (set up again next time).
        """
        started = time.perf_counter()
        if A_data is not None:
            self._A_data = A_data
        try:
            if self._session is None or not self.reuse:
                assert self._A_data is not None, "the first solve needs the values of A"
                program = conic_program(self.structure, self._A_data, b, q)
                self._session = self.backend.setup(program, self.options)
            else:
                self._session.update(A_data=A_data, b=b, q=q)
            result = self._session.solve(time_limit)
        except SolverError:
            self._session = None
            raise
        except Exception as err:  # a third-party backend's own error: the same contract
            self._session = None
            raise SolverError(f"{self.backend.name} failed: {type(err).__name__}: {err}") from None
        elapsed = time.perf_counter() - started
        r = result  # rebuilt by hand: dataclasses.replace costs more than the rest of this
        return SolveResult(r.status, r.x, r.iterations, elapsed, r.z_raw, r.m)


def running_estimate(estimate: float, sample: float) -> float:
    """A running estimate of a duration [s] that rises fast and falls slowly: a longer sample
    moves it halfway, a shorter one a tenth of the way; a sample over 4x the estimate (a
    collector pause, the machine) counts as 4x, so one spike cannot starve later periods."""
    if estimate > 0.0:
        sample = min(sample, 4.0 * estimate)
    weight = 0.5 if sample > estimate else 0.1
    return estimate + weight * (sample - estimate)


def too_late(deadline: float | None, need: float) -> bool:
    """Work taking ``need`` seconds [s] would not end before ``deadline`` (never without one)."""
    return deadline is not None and time.perf_counter() + need >= deadline
