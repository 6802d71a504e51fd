"""What the first-iterate strategies see of a period, and what they propose."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ...backends import Backend
from ...expressions import Horizon
from ...model.build import Model
from ...program.step import StepData, build_step, with_headings
from ...program.structure import Structure
from ...status import First, Outcome
from ...terms import Array
from ..budget import BudgetState
from ..feasibility import broken_limits, is_feasible
from ..wheel_state import WheelState


@dataclass
class Period:
    """What the strategies see of one control period.

    Attributes:
        model: The planner model.
        structure: The compiled pattern.
        horizon: This period's handles (state, pose, reference window).
        state: The wheel state at the start of the period.
        pose: World pose [m, m, rad].
        reference: Reference poses at t_0..t_K, shape (K+1, 3).
        deadline: ``time.perf_counter()`` value the step should end by, or None.
        backend: The solver backend (for the small problems).
        floor_over_budget: The step without a solve (its floor) takes longer than the
            budget: a robot at rest stays at rest (see :func:`.rest.from_rest`).
        budget: The planner's budget memory (what a small problem costs of late, whether
            the robot braked for want of a solve), or None (no small problem is refused).
        small_reserve: Time kept after the small problems for the work that follows them
            in the period [s] (see :attr:`.budget.BudgetState.after_small_s`): their
            deadline is ``deadline`` less it.
    """

    model: Model
    structure: Structure
    horizon: Horizon
    state: WheelState
    pose: Array
    reference: Array
    deadline: float | None
    backend: Backend
    floor_over_budget: bool = False
    budget: BudgetState | None = None
    small_reserve: float = 0.0
    solver_s: float = 0.0  # time in the small problems (building and solving them) [s]
    # perf_counter() at the end of the last small problem, or where one was refused
    small_ended: float | None = None
    _step: StepData | None = None
    _dirs: Array | None = None
    failures: list[str] = field(default_factory=list)  # why small problems went unsolved

    def step_for(self, directions: Array) -> StepData:
        """The period's step data with these step-1 headings (built once, then redirected)."""
        if self._step is None:
            self._step = build_step(self.model, self.structure, self.horizon, directions)
        elif self._dirs is None or not np.array_equal(directions, self._dirs):
            self._step = with_headings(self.model, self.structure, self._step, directions)
        self._dirs = directions
        return self._step

    def remaining(self) -> float | None:
        """Seconds left before the deadline (None without one)."""
        return None if self.deadline is None else self.deadline - time.perf_counter()

    @property
    def small_deadline(self) -> float | None:
        """The small problems' deadline: the period's less :attr:`small_reserve` (so that
        the checks and the turn or drive-off after them end by the period's), or None."""
        return None if self.deadline is None else self.deadline - self.small_reserve

    def small_fits(self) -> bool:
        """A small problem started now would end before :attr:`small_deadline`, going by
        what one cost of late (see :meth:`.budget.BudgetState.small_fits`)."""
        return self.budget is None or self.budget.small_fits(self.small_deadline)

    def solver_free_start(self) -> bool:
        """A start from rest may drive off on a solver-free stand-in for a small problem the
        budget cut: not after a brake for want of a solve, until a period solves again."""
        return self.budget is None or not self.budget.stalled

    def expired(self) -> bool:
        """The deadline has passed."""
        return self.deadline is not None and time.perf_counter() >= self.deadline


@dataclass(frozen=True)
class FirstIterate:
    """A period's first iterate, or the final plan when no optimisation is to run.

    Attributes:
        first: Which strategy produced it.
        plan: nu^1..nu^K, shape (K, 3).
        step: The step data its feasibility was checked on (None when final without one).
        directions: The step-1 headings of that check.
        final: When set, the plan is the command and Algorithm 1 does not run; the outcome.
        detail: More about ``final``, or None.
        angles: Wheel angles to take (turning in place), or None (from the command).
    """

    first: First
    plan: Array
    step: StepData | None
    directions: Array | None
    final: Outcome | None = None
    detail: str | None = None
    angles: Array | None = None


#: A strategy proposes a first iterate for a period, or None when it has none.
Strategy = Callable[[Period], FirstIterate | None]


def infeasible_detail(limits: list[str], failure: str | None) -> str:
    """The detail of an ``infeasible`` status: the limits that made the period infeasible,
    ``+``-joined without repeats, then ``/<solver failure>`` when one happened on the way."""
    names = "+".join(dict.fromkeys(limits))
    return names if failure is None else f"{names}/{failure}"


def _broken(p: Period, plan: Array) -> list[str]:
    """The limits (term names) a plan held from the current state breaks, in check order."""
    s = p.state
    directions = s.directions(None if s.all_moving else s.wheels(plan[0]))
    names = broken_limits(p.model, p.step_for(directions), directions, plan)
    return [n.split("[")[0].split(".")[0] for n in names]


def _candidate_start(p: Period, first: First, cand: Array) -> FirstIterate | None:
    s = p.state
    # headings depend on the candidate only through stopped wheels
    if p._step is None or p._dirs is None or not s.all_moving:
        p.step_for(s.directions(None if s.all_moving else s.wheels(cand[0])))
    step, dirs = p._step, p._dirs
    assert step is not None and dirs is not None
    return FirstIterate(first, cand, step, dirs) if is_feasible(p.model, step, dirs, cand) else None
