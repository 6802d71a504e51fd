"""What a time budget keeps across periods: the run of periods without a solve, and the floor.

A feasible command matters more than the budget, so the budget never makes a step skip its
checks; what it cuts is the solving. Two things must then not go unnoticed:

- a run of periods without a solve: the warm start repeats the last plan's velocity, so
  within K periods the command would be constant (the robot coasts on a stale command).
  After :data:`BRAKE_AFTER_S` of them the robot brakes without the solver
  (``brake:budget_brake``);
- a budget below the step's floor (the step without a solve): no period can solve, so a
  robot at rest does not drive off (``rest:time_budget:floor``), and the warm-up says so.
"""

from __future__ import annotations

import math

from .session import running_estimate

#: Time without a solve after which a moving robot brakes [s] (converted to periods with each
#: layout's tau, at least one period).
BRAKE_AFTER_S = 0.1


def brake_after(tau: float) -> int:
    """Periods without a solve after which the robot brakes: :data:`BRAKE_AFTER_S` / tau
    rounded up, at least 1.

    Args:
        tau: The control period [s].
    """
    return max(1, math.ceil(BRAKE_AFTER_S / tau - 1e-9))


class BudgetState:
    """The budget's memory across periods (kept by the planner; a reset clears the run of
    unsolved periods, not the floor, which is the machine's).

    Args:
        tau: The control period [s].
    """

    def __init__(self, tau: float):
        self.limit = brake_after(tau)
        #: Consecutive periods without a solve.
        self.unsolved = 0
        #: The step without a solve, as measured at warm-up and updated by each period that
        #: had none (:func:`~.session.running_estimate`) [s]; None until measured.
        self.floor_s: float | None = None

    def floor_over(self, budget_ms: float | None) -> bool:
        """The known floor exceeds ``budget_ms`` [ms] (False without a budget or a floor)."""
        return budget_ms is not None and self.floor_s is not None and 1e3 * self.floor_s > budget_ms

    def must_brake(self) -> bool:
        """This period (already counted) ends a run of periods without a solve long enough
        to brake (see :data:`BRAKE_AFTER_S`)."""
        return self.unsolved >= self.limit

    def count(self, unsolved: bool) -> None:
        """Count a period: one without a solve lengthens the run, one with a solve ends it."""
        self.unsolved = self.unsolved + 1 if unsolved else 0

    def sample_floor(self, elapsed_s: float) -> None:
        """A period without a solve took ``elapsed_s`` [s]: it is a sample of the floor."""
        floor = self.floor_s
        self.floor_s = elapsed_s if floor is None else running_estimate(floor, elapsed_s)


def budget_warning(budget_ms: float | None, floor_ms: float, step_ms: float) -> str | None:
    """The warm-up's warning when ``budget_ms`` is below the floor (None otherwise).

    Args:
        budget_ms: The layout's ``time_budget_ms`` [ms], or None.
        floor_ms: The step without a solve, measured [ms].
        step_ms: The step with its solves, measured [ms].
    """
    if budget_ms is None or floor_ms <= budget_ms:
        return None
    return (
        f"the time budget of {budget_ms:g} ms is below this machine's floor of "
        f"{floor_ms:.3g} ms (the step without a solve, measured at warm-up): no period can "
        "solve, a moving robot brakes and one at rest does not drive off; raise the budget "
        f"([planner] time_budget_ms, swmr serve --budget-ms) above {floor_ms:.3g} ms (a step "
        f"with its solves took {step_ms:.3g} ms here), or plan on a faster or less busy computer"
    )


class BudgetWarning(UserWarning):
    """The layout's time budget is below what a step without a solve takes on this machine
    (:meth:`swmr_cli.Planner.warm_up` says so once)."""
