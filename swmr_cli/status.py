"""The status grammar of a planned period: ``<first iterate>:<outcome>[:<detail>]``."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum


class First(StrEnum):
    """Where a period's plan started (its first iterate), or what stood in for one."""

    START = "start"  # row 0 of a plan: the given start state, nothing planned
    WARM = "warm"  # the previous plan shifted by one period
    HOLD = "hold"  # the current velocity held over the horizon
    REST = "rest"  # at rest: a drive-off along the best motion the held angles allow
    TURN = "turn"  # at rest: the wheels turn in place toward the motion wanted
    BRAKE = "brake"  # a slow-down along the current velocity
    STEER = "steer"  # the held velocity nearest the current one within a small steer
    INFEASIBLE = "infeasible"  # no feasible command existed: a stop was commanded


class Outcome(StrEnum):
    """How a period ended."""

    CONVERGED = "converged"  # Algorithm 1's step fell below the tolerance
    MAX_ITERATIONS = "max_iterations"  # the iteration cap was reached
    TIME_BUDGET = "time_budget"  # the time budget ended the iterations (detail: how)
    BACKOFF = "backoff"  # the last answer was shortened to stay strictly feasible
    KEPT = "kept"  # the last answer was rejected (detail: why); the previous iterate stands
    SOLVER_FAILED = "solver_failed"  # the solver raised or gave no usable answer (detail)
    STOP = "stop"  # standing still cost less than the plan, or nothing else was feasible
    IDLE = "idle"  # at rest with nothing to gain by moving
    TURNING = "turning"  # wheels turning in place, the chassis at rest
    PLUGIN_TIMEOUT = "plugin_timeout"  # a plugin hung: the last plan's next command (detail)
    BUDGET_BRAKE = "budget_brake"  # periods on end without a solve: braking without the solver
    GIVEN = "given"  # row 0: the start state


@dataclass(frozen=True)
class Status:
    """A parsed status.

    Attributes:
        first: Where the plan started.
        outcome: How the period ended.
        detail: More about the outcome (a reason, a solver status, a term), or None.
    """

    first: First
    outcome: Outcome
    detail: str | None = None

    def __str__(self) -> str:
        tail = "" if self.detail is None else f":{self.detail}"
        return f"{self.first.value}:{self.outcome.value}{tail}"

    @staticmethod
    def parse(text: str) -> Status:
        """Read a status string back.

        Raises:
            ValueError: ``text`` does not follow the grammar.
        """
        parts = text.split(":", 2)
        if len(parts) < 2:
            raise ValueError(f"status {text!r} is not <first iterate>:<outcome>[:<detail>]")
        detail = parts[2] if len(parts) == 3 and parts[2] else None
        return Status(First(parts[0]), Outcome(parts[1]), detail)

    @property
    def limits(self) -> tuple[str, ...]:
        """For an ``infeasible`` period, the limits that made it so (term names, e.g.
        ``keepout``, ``acceleration``, ``steering_rate``); empty otherwise.

        The detail of an ``infeasible`` status is ``<limit>[+<limit>...][/<solver failure>]``,
        e.g. ``infeasible:stop:keepout+acceleration`` or ``infeasible:stop:wheel_speed/raised``.
        """
        if self.first is not First.INFEASIBLE or self.detail is None:
            return ()
        names = self.detail.partition("/")[0]
        return tuple(names.split("+")) if names else ()

    @property
    def failure(self) -> str | None:
        """The solver failure named in the detail: the whole detail of ``solver_failed``, the
        part after ``/`` of ``infeasible`` (None when there is none)."""
        if self.outcome is Outcome.SOLVER_FAILED:
            return self.detail
        if self.first is First.INFEASIBLE and self.detail is not None and "/" in self.detail:
            return self.detail.partition("/")[2]
        return None

    @property
    def unsolved(self) -> bool:
        """The time budget kept the period from its solve: Algorithm 1 or a small problem
        was cut before it had an answer (detail :data:`NO_SOLVE`, or :data:`BUDGET_CUT` where
        a small problem's failure is named), the robot waits at rest because the step's floor
        exceeds the budget (:data:`FLOOR`), or it brakes for want of a solve
        (``budget_brake``)."""
        if self.outcome is Outcome.BUDGET_BRAKE:
            return True
        if self.outcome is Outcome.TIME_BUDGET and self.detail in (NO_SOLVE, FLOOR):
            return True
        return self.detail == BUDGET_CUT or self.failure == BUDGET_CUT

    @property
    def failed(self) -> bool:
        """No feasible command existed, or the solver failed in the period."""
        return self.first is First.INFEASIBLE or self.outcome is Outcome.SOLVER_FAILED

    @property
    def feasible_command(self) -> bool:
        """The commanded velocity was found feasible (every status but ``infeasible``)."""
        return self.first is not First.INFEASIBLE


#: Detail of ``time_budget``: the budget ended the period before any answer was accepted.
NO_SOLVE = "no_solve"
#: Detail of ``rest:time_budget``: the robot stays at rest because the step without a solve
#: (its floor) takes longer than the budget.
FLOOR = "floor"
#: A small problem's failure when the budget cut it (a budget cut, never a solver failure).
BUDGET_CUT = "time_budget"


def status(first: First, outcome: Outcome, detail: str | None = None) -> str:
    """The string form of a status (what plan files hold)."""
    return str(Status(first, outcome, detail))


START = status(First.START, Outcome.GIVEN)
