"""What a time budget keeps across periods: the run of periods without a solve, and the floor.

A feasible command matters more than the budget, so the budget never makes a step skip its
checks; what it cuts is the solving. Two things must then not go unnoticed:

- a run of periods without a solve: the warm start repeats the last plan's velocity, so
  within K periods the command would be constant (the robot coasts on a stale command).
  After :data:`BRAKE_AFTER_S` of them the robot brakes without the solver
  (``brake:budget_brake``);
- a budget below the step's floor (the step without a solve): no period can solve, so a
  robot at rest does not drive off (``rest:time_budget:floor``), and the warm-up says so.

The first-iterate strategies' small problems are not started when what they cost of late
(:attr:`BudgetState.small_s`) would take the step past its deadline: the solver-free
candidates stand in (see :func:`.starts.held.held_motion`), so a budget below one solve
still gives a command within the budget plus the floor. A refused one relaxes the estimate
toward the least seen (:meth:`BudgetState.refused_small`): only a solve is a sample.
"""

from __future__ import annotations

import math

from .session import running_estimate, too_late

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
        #: The moving periods' step without a solve, as measured at warm-up and updated by
        #: each moving period (:func:`~.session.running_estimate`) [s]; None until measured.
        #: It decides whether a robot at rest may drive off (the start from rest costs more,
        #: but only once).
        self.floor_s: float | None = None
        #: What one small problem of the first-iterate strategies costs (building it and
        #: solving it), a running estimate [s]; None until one was solved.
        self.small_s: float | None = None
        #: The least small problem seen [s] (None before the first): a refused one relaxes
        #: :attr:`small_s` toward it (see :meth:`refused_small`).
        self.small_least_s: float | None = None
        #: The robot braked for want of a solve and has not solved since: a start from rest
        #: does not drive off on a solver-free stand-in (it would only brake again).
        self.stalled = False
        #: What the budget brake (its checked ramps) cost of late [s]: kept free of
        #: Algorithm 1 in a period that may end with it.
        self.brake_s = 0.0
        #: What a period's first iterate cost after its last small problem (solved, or
        #: refused for want of time) of late: the checks, the stand-ins, the turn or the
        #: drive-off profile; a running estimate [s]. The small problems end 1.5 times it
        #: (with the commit's cost) before the deadline.
        self.after_small_s = 0.0

    def floor_over(self, budget_ms: float | None) -> bool:
        """The known floor exceeds ``budget_ms`` [ms] (False without a budget or a floor)."""
        return budget_ms is not None and self.floor_s is not None and 1e3 * self.floor_s > budget_ms

    def must_brake(self) -> bool:
        """This period (already counted) ends a run of periods without a solve long enough
        to brake (see :data:`BRAKE_AFTER_S`)."""
        return self.unsolved >= self.limit

    def reserve(self) -> float:
        """Time to keep after Algorithm 1 for the brake [s]: its recent cost when this period,
        left without a solve, would end a run long enough to brake; else 0."""
        return self.brake_s if self.unsolved + 1 >= self.limit else 0.0

    def sample_brake(self, elapsed_s: float) -> None:
        """The budget brake took ``elapsed_s`` [s]."""
        self.brake_s = running_estimate(self.brake_s, elapsed_s) if self.brake_s else elapsed_s

    def count(self, unsolved: bool) -> None:
        """Count a period: a moving one without a solve lengthens the run, any other ends it."""
        self.unsolved = self.unsolved + 1 if unsolved else 0

    def small_fits(self, deadline: float | None) -> bool:
        """A small problem started now would end before ``deadline`` (a ``perf_counter``
        value), going by what one cost of late (always without a deadline or an estimate)."""
        return not too_late(deadline, self.small_s or 0.0)

    def sample_small(self, elapsed_s: float) -> None:
        """A small problem took ``elapsed_s`` [s] to build and solve."""
        cost = self.small_s
        self.small_s = elapsed_s if cost is None else running_estimate(cost, elapsed_s)
        least = self.small_least_s
        self.small_least_s = elapsed_s if least is None else min(least, elapsed_s)

    def refused_small(self) -> None:
        """A small problem was refused for want of time: the estimate moves toward the least
        one seen as a shorter sample would (a tenth of the way). Only a solved problem is a
        sample, so without this one slow solve (a collector pause, the machine) would keep
        every later small problem out of a tight budget for good; after some refusals one is
        tried again, and its own cost is the next sample."""
        if self.small_s is not None and self.small_least_s is not None:
            self.small_s = running_estimate(self.small_s, self.small_least_s)

    def sample_after_small(self, elapsed_s: float) -> None:
        """A first iterate took ``elapsed_s`` [s] after its last small problem."""
        cost = self.after_small_s
        self.after_small_s = running_estimate(cost, elapsed_s) if cost else elapsed_s

    def sample_floor(self, elapsed_s: float) -> None:
        """A moving period took ``elapsed_s`` [s] besides its solves: a sample of the floor."""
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
        f"{floor_ms:.3g} ms (the step without a solve, measured at warm-up): periods that "
        "reach it cannot solve and take up to the budget plus the floor, a moving robot "
        "brakes and one at rest does not drive off while moving periods cannot solve; raise "
        f"the budget ([planner] time_budget_ms, swmr serve --budget-ms) above "
        f"{floor_ms:.3g} ms (a step with its solves took {step_ms:.3g} ms here), or plan on a "
        "faster or less busy computer"
    )


class BudgetWarning(UserWarning):
    """The layout's time budget is below what a step without a solve takes on this machine
    (:meth:`swmr_cli.Planner.warm_up` says so once)."""
