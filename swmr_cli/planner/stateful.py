"""The stateful planner: state, measured feedback, first iterate, Algorithm 1, commit."""

from __future__ import annotations

import time
import warnings

import numpy as np

from ..backends import Backend, backend_by_name, default_backend
from ..bounds import MAX_HEADING
from ..errors import WATCHDOG, PluginTimeout
from ..kinematics import next_angles, signed_speeds
from ..model.build import Model
from ..program.iteration import cost_value, decision_vector
from ..program.structure import Structure, build_structure, horizon_for
from ..status import FLOOR, NO_SOLVE, First, Outcome, Status, status
from ..terms import Array
from .algorithm1 import IterationRecord, Solution, algorithm1
from .budget import BudgetState, BudgetWarning, budget_warning
from .pricing import price_reversal, price_stop
from .results import Measured, StepResult, WarmUp
from .session import SubproblemSolver, running_estimate, subproblem_options
from .starts import first_iterate
from .starts.moving import budget_brake
from .starts.period import Period
from .starts.rest import warm_small
from .states import VELOCITY_BOUNDS, _vector, check_window, continued_yaw
from .wheel_state import WheelState

#: The pause before each step of :meth:`Planner.warm_up`'s made-up runs [s] (half of a 100 Hz
#: period).
WARM_UP_PAUSE_S = 0.005


class Planner:
    """MPC planner with the actuator state a real robot has: velocity, wheel angles, last plan.

    The structure of the conic program is compiled here, not in the first step. Call
    :meth:`step` once per control period.

    Args:
        model: The planner model (see :func:`swmr_cli.load_layout`).
        nu0: Initial chassis velocity [m/s, m/s, rad/s]. With neither ``nu0`` nor
            ``angles`` the layout's ``[initial]`` state; with only ``angles``, at rest.
        angles: Initial steering angles [rad]; default aligned with ``nu0`` (0 at rest).
        backend: Solver backend (default: the layout's ``[planner] backend``; ``auto`` is
            the compiled one when it was built, else Clarabel).
        watchdog: Under a time budget, stop plugin code that would take a step past twice
            the budget and command the last plan's next velocity (see :meth:`step`); needs
            the main thread (SIGALRM), elsewhere it is off.
    """

    def __init__(
        self,
        model: Model,
        nu0: Array | None = None,
        angles: Array | None = None,
        backend: Backend | None = None,
        watchdog: bool = True,
    ):
        self.model = model
        self.watchdog = watchdog
        if backend is None:
            backend = (
                default_backend() if model.backend == "auto" else backend_by_name(model.backend)
            )
        self.backend = backend
        self._start = (nu0, angles)  # what warm_up() returns to
        self._budget = BudgetState(model.tau)
        #: The warm-up's override of the budget: None (the layout's), "free" (no deadline)
        #: or "none_left" (a deadline already passed: the step without a solve).
        self._mode: str | None = None
        self.reset(nu0, angles)
        h = horizon_for(model, self.nu0, np.zeros(3), np.zeros((model.K + 1, 3)))
        self._structure: Structure = build_structure(model, h)
        self._solver = self._new_solver()

    def _new_solver(self) -> SubproblemSolver:
        options = subproblem_options(self.model.solver_tolerance)
        return SubproblemSolver(self._structure, self.backend, options=options)

    def warm_up(self) -> WarmUp:
        """Run the step's code paths on a made-up motion, measure this machine's floor, then
        return to the start state.

        A real-time program calls it after construction, before its loop, so that the first
        real step costs about what later ones do (Python and numpy fill their caches on first
        use, the solver sets up its session, a small problem of the start from rest is
        solved twice: the budget keeps the second's cost). It measures the step with its
        solves and the step without one (the floor: no time left for any subproblem, driving
        off, turning in place and moving); when the layout's ``time_budget_ms`` is below the
        floor it warns once (:class:`BudgetWarning`). While the moving periods' floor is over
        the budget the planner keeps a robot at rest from driving off.

        The solver session is kept: with the compiled backend its answers depend only on the
        numbers sent, so the plans are those of a planner that never warmed up; Clarabel's
        keeps the scaling of its first problem, so its plans may differ at the solver's
        tolerance.

        Returns:
            What was measured, and the warning if any.
        """
        m = self.model
        moving: list[float] = []
        floors: list[float] = []
        try:
            self._mode = "free"
            moving = self._made_up_run(4)[1:]
            self._warm_small()
            # the floor, driving off, turning in place (toward a rotation) and moving: the
            # median of 3, 3 and 4 samples, each after a pause (one preempted sample does
            # not move a median, and the least of a few reads low: a paced loop's steps
            # each pay for caches gone cold)
            self._mode = "none_left"
            at_rest = [self._made_up_run(1)[0] for _ in range(3)]
            turning = [self._made_up_run(1, turn=True)[0] for _ in range(3)]
            floors = [float(np.median(s)) for s in (at_rest, turning, self._made_up_run(5)[1:])]
        finally:
            self._mode = None
            self._restart(*self._start, new_session=False)
        floor = max(floors)
        # whether a robot at rest may drive off is the moving periods' floor (see _period)
        self._budget.floor_s = 1e-3 * floors[-1]
        step_ms = float(np.median(moving))
        warning = budget_warning(m.time_budget_ms, floor, step_ms)
        if warning is not None:
            warnings.warn(warning, BudgetWarning, stacklevel=2)
        return WarmUp(floor, step_ms, warning)

    def _made_up_ahead(self, turn: bool = False) -> Array:
        """A made-up reference window from the origin: 0.5 m/s forward, or (``turn``) a
        rotation in place at 1 rad/s, toward which the wheels turn first."""
        m = self.model
        ahead = np.zeros((m.K + 1, 3))
        ahead[:, 2 if turn else 0] = np.linspace(0.0, (1.0 if turn else 0.5) * m.K * m.tau, m.K + 1)
        return ahead

    def _warm_small(self) -> None:
        """Solve a small problem of the start from rest (the made-up motion's) twice, so that
        its code paths are warm and the budget knows what one costs here: the second solve's
        cost. The first in a process pays for cold code and the solver's first set-up (3.4
        to 3.8 ms on imoro here, against 0.6 to 0.8 ms warm); kept as the estimate, it would
        keep small problems out of a budget of a few milliseconds."""
        m = self.model
        for _ in range(2):
            self._restart(np.zeros(3), np.zeros(m.N), new_session=False)
            self._budget.small_s = self._budget.small_least_s = None  # the last one's cost
            warm_small(self._period(np.zeros(3), self._made_up_ahead(), None))

    def _made_up_run(self, steps: int, turn: bool = False) -> list[float]:
        """``steps`` steps from rest along a made-up motion (see :meth:`_made_up_ahead`):
        their times [ms].

        Each step comes after a pause of :data:`WARM_UP_PAUSE_S`, as a paced control loop's
        steps do: a step after a pause finds its code and data out of the caches and costs
        more than one straight after another (up to twice here), and the floor is what the
        loop will see."""
        m = self.model
        ahead = self._made_up_ahead(turn)
        self._restart(np.zeros(3), np.zeros(m.N), new_session=False)
        pose = np.zeros(3)
        times = []
        for _ in range(steps):
            time.sleep(WARM_UP_PAUSE_S)
            result = self.step(pose, ahead)
            times.append(result.solve_ms)
            pose = pose + m.tau * result.command
            ahead = ahead + (ahead[1] - ahead[0])
        _ = result.modules
        return times

    # -- state --------------------------------------------------------------------------
    def reset(self, nu0: Array | None = None, angles: Array | None = None) -> None:
        """Forget the last plan and start again from ``nu0`` and ``angles`` (see the class).

        Raises:
            StateError: a value that is not finite or has the wrong shape.
        """
        self._restart(nu0, angles, new_session=True)

    def _restart(self, nu0: Array | None, angles: Array | None, new_session: bool) -> None:
        m = self.model
        if nu0 is None and angles is None:
            nu0, angles = m.initial_velocity, m.initial_angles
        v = np.zeros(3) if nu0 is None else _vector(nu0, 3, "nu0", VELOCITY_BOUNDS)
        z0 = np.einsum("nij,j->ni", m.H, v)
        if angles is None:
            a = next_angles(np.zeros(m.N), z0)
        else:
            a = _vector(angles, m.N, "angles", MAX_HEADING).copy()
        a.flags.writeable = False
        self._state = WheelState(m, v.copy(), a, np.where(signed_speeds(z0, a) < 0, -1.0, 1.0))
        self._psi: float | None = None  # the last pose's yaw, to unwrap the next one
        self._tail_s = 0.0  # recent time from Algorithm 1's end to the step's [s]
        self._checked_ahead = 0  # checked steps of the last plan after its command
        self._budget.unsolved = 0
        self._budget.stalled = False
        if new_session and hasattr(self, "_structure"):  # a reset replays a fresh start
            self._solver = self._new_solver()

    @property
    def nu0(self) -> Array:
        """The current chassis velocity nu^0 (the last command) [m/s, m/s, rad/s]."""
        return self._state.nu0

    @property
    def angles(self) -> Array:
        """The current steering angles [rad] (read-only)."""
        return self._state.angles

    @property
    def heading(self) -> float | None:
        """The last pose's yaw, unwrapped (continuous over the run) [rad]; None before the
        first step (and after a reset)."""
        return self._psi

    @property
    def signs(self) -> Array:
        """Roll direction of every wheel along its angle (+1 forward, -1 backward)."""
        return self._state.signs

    @property
    def previous(self) -> Array | None:
        """The last plan nu^1..nu^K, or None."""
        return self._state.previous

    def _measure(self, measured: Measured) -> None:
        """Re-plan from measured velocity and/or angles (the cones are built about them)."""
        s, m = self._state, self.model
        # both parts validated before either is taken: a refused step changes nothing
        a = (
            None
            if measured.angles is None
            else _vector(measured.angles, m.N, "measured.angles", MAX_HEADING)
        )
        v = (
            None
            if measured.velocity is None
            else _vector(measured.velocity, 3, "measured.velocity", VELOCITY_BOUNDS)
        )
        if a is not None:
            a = a.copy()
            a.flags.writeable = False
            s.angles = a
        if v is not None:
            s.set_velocity(v.copy())
        z0 = s.wheels(s.nu0)
        roll = np.where(signed_speeds(z0, s.angles) < 0.0, -1.0, 1.0)
        s.signs = np.where(s.moving, roll, s.signs)

    def _unwrap(self, pose: Array, reference: Array) -> Array:
        """The pose with its yaw continued from the last pose (see :func:`continued_yaw`);
        the first pose is continued from the reference window's first yaw."""
        pose = continued_yaw(pose, float(reference[0, 2]) if self._psi is None else self._psi)
        self._psi = float(pose[2])
        return pose

    # -- the step -----------------------------------------------------------------------
    def step(
        self,
        pose: Array,
        reference: Array,
        measured: Measured | None = None,
        trace: list[IterationRecord] | None = None,
    ) -> StepResult:
        """Plan one control period and commit its first command.

        Args:
            pose: Current world pose (x, y, psi) [m, m, rad]; psi may be wrapped.
            reference: Reference poses at t_0..t_K, shape (K+1, 3), psi unwrapped.
            measured: Measured velocity and/or wheel angles, if the robot has them; the
                planner otherwise assumes its last command was executed exactly.
            trace: Optional list receiving Algorithm 1's iteration records.

        Returns:
            The plan; the planner's velocity and wheel angles advance to its first command.

        Raises:
            StateError: a pose, reference window or measurement that is not finite or has
                the wrong shape (the planner's state is left as it was).
            PluginError: a constraint or cost plugin failed or broke the plugin contract.
        """
        t0 = time.perf_counter()
        m = self.model
        deadline = None if m.time_budget_ms is None else t0 + 1e-3 * m.time_budget_ms
        if self._mode is not None:  # the warm-up's: no deadline, or none left at all
            deadline = None if self._mode == "free" else t0
        pose, reference = check_window(pose, reference, m.K)
        if measured is not None:
            self._measure(measured)
        pose = self._unwrap(pose, reference)
        # the layout's budget, not this step's deadline: the warm-up's steps are watched too
        watched = m.time_budget_ms is not None and self.watchdog and WATCHDOG.usable()
        if watched:
            # plugin code that would take the step past twice its budget is stopped there
            budget = 1e-3 * float(m.time_budget_ms or 0.0)
            WATCHDOG.arm(2.0 * budget - (time.perf_counter() - t0), budget)
        try:
            return self._plan(t0, pose, reference, deadline, trace)
        except PluginTimeout as late:
            return self._reserve(late, t0)
        finally:
            if watched:
                WATCHDOG.disarm()

    def _plan(
        self,
        t0: float,
        pose: Array,
        reference: Array,
        deadline: float | None,
        trace: list[IterationRecord] | None,
    ) -> StepResult:
        """The step once its inputs are checked: first iterate, Algorithm 1, pricing, commit."""
        m = self.model
        p = self._period(pose, reference, deadline)
        # moving at the period's start (only a budget asks: the step without one skips it)
        s_moving = deadline is not None and bool(self._state.moving.any())
        start = first_iterate(p)
        if p.small_ended is not None:  # what the first iterate cost after its small problems
            self._budget.sample_after_small(time.perf_counter() - p.small_ended)
        if start.final is not None:
            text = status(start.first, start.final, start.detail)
            result = self._finish(start.plan, None, text, t0, start.angles)
            self._budget.count(False)  # at rest, or stopped: nothing coasts
            # kept at rest by the floor: its step (the stop's check) samples the floor, so
            # that the estimate falls again when the machine recovers
            if deadline is not None and self._mode is None and start.detail == FLOOR:
                self._budget.sample_floor(1e-3 * result.solve_ms - p.solver_s)
            return result
        assert start.step is not None and start.directions is not None
        before = time.perf_counter()
        # what follows Algorithm 1 (the reversal and stop pricing, the commit) counts too
        until = None if deadline is None else deadline - 1.5 * self._tail_s - self._budget.reserve()
        solution = algorithm1(
            m,
            self._structure,
            start.step,
            self._solver,
            start.plan,
            start.directions,
            until,
            trace,
        )
        ended = time.perf_counter()
        reversed_ = price_reversal(p, start, solution, self._solver, until)
        if reversed_ is not None:
            solution = reversed_
        stopped = price_stop(p, start, solution)
        if stopped is not None:
            solution = stopped
        unsolved = solution.outcome is Outcome.TIME_BUDGET and solution.detail == NO_SOLVE
        first = start.first
        if deadline is not None:
            # a start from rest is a fresh plan, not a stale one: unsolved, it does not
            # lengthen the run (nor does a brake from rest mean anything)
            self._budget.count(unsolved and s_moving)
            if not unsolved:
                self._budget.stalled = False
            if s_moving and self._budget.must_brake():  # no solve for BRAKE_AFTER_S: no coasting
                braking = time.perf_counter()
                braked = self._braked(p, solution)
                self._budget.sample_brake(time.perf_counter() - braking)
                if braked is not None:
                    first, solution = First.BRAKE, braked
                    self._budget.stalled = True
        text = status(first, solution.outcome, solution.detail)
        result = self._finish(solution.nu, solution, text, t0)
        tail = time.perf_counter() - ended
        self._tail_s = running_estimate(self._tail_s, tail)
        # the moving floor: the step but Algorithm 1 (from rest the first iterate costs
        # more, and a robot kept at rest by the floor does none of it: no samples of it)
        if deadline is not None and self._mode is None and s_moving:
            self._budget.sample_floor(before - t0 - p.solver_s + tail)
        return result

    def _period(self, pose: Array, reference: Array, deadline: float | None) -> Period:
        """What the first-iterate strategies see of this period."""
        m, s = self.model, self._state
        h = horizon_for(m, s.nu0, pose, reference, s.turn_rates())
        floor_over = self._mode is None and self._budget.floor_over(m.time_budget_ms)
        # the small problems leave time for what follows them: the rest of the first
        # iterate, and the commit (1.5 times their recent cost, as for Algorithm 1)
        reserve = 1.5 * (self._budget.after_small_s + self._tail_s)
        return Period(
            m, self._structure, h, s, pose, reference, deadline, self.backend, floor_over,
            self._budget, reserve,
        )  # fmt: skip

    def _braked(self, p: Period, solution: Solution) -> Solution | None:
        """The budget brake's plan in place of ``solution`` (see
        :func:`.starts.moving.budget_brake`), or None when no ramp passes the check (the plan
        stands)."""
        braked = budget_brake(p)
        if braked is None or braked.step is None:
            return None
        g = cost_value(braked.step, decision_vector(self.model, braked.step, braked.plan))
        return Solution(
            braked.plan,
            g,
            solution.iterations,
            Outcome.BUDGET_BRAKE,
            None,
            solution.solver_ms,
            [*solution.history, g],
            solution.solver_iterations,
        )

    def _reserve(self, late: PluginTimeout, t0: float) -> StepResult:
        """A plugin hung (the watchdog stopped it): the command is the next of the last plan
        (``warm:plugin_timeout:<term>``), whose horizon passed the exact check when it was
        planned. Once the checked part of that horizon is used up (K - 1 periods in a row),
        or with no plan at all, nothing checked is left: the robot stops, as an emergency stop
        would (``infeasible:stop:<term>``; at rest it stays at rest, ``rest:plugin_timeout``)."""
        s, m = self._state, self.model
        name = (late.plugin.plugin if late.plugin is not None else None) or "plugin"
        plan = s.previous
        stop = np.zeros((m.K, 3))
        if plan is not None and self._checked_ahead > 0:
            self._checked_ahead -= 1
            text = status(First.WARM, Outcome.PLUGIN_TIMEOUT, name)
            ahead = self._checked_ahead
            result = self._finish(np.concatenate([plan[1:], plan[-1:]]), None, text, t0)
            self._checked_ahead = ahead
            return result
        if not s.moving.any():
            text = status(First.REST, Outcome.PLUGIN_TIMEOUT, name)
        else:
            text = status(First.INFEASIBLE, Outcome.STOP, name)
        result = self._finish(stop, None, text, t0)
        self._checked_ahead = 0  # a stop nobody checked: nothing ahead of it to fall back on
        return result

    def _finish(
        self,
        plan: Array,
        solution: Solution | None,
        text: str,
        t0: float,
        angles: Array | None = None,
    ) -> StepResult:
        s, m = self._state, self.model
        before = s.angles
        nu = np.concatenate([s.nu0[None], plan])
        new_angles = s.commit(plan, angles)
        self._checked_ahead = m.K - 1  # steps of this plan after its first, all checked
        elapsed = 1e3 * (time.perf_counter() - t0)
        budget = m.time_budget_ms
        over = budget is not None and elapsed > budget
        if over:  # say so where the status has room; StepResult.over_budget always does
            parsed = Status.parse(text)
            if parsed.detail is None:
                text = status(parsed.first, parsed.outcome, "overrun")
        return StepResult(
            nu=nu,
            angles=new_angles,
            iterations=0 if solution is None else solution.iterations,
            status=text,
            cost=0.0 if solution is None else solution.cost,
            solve_ms=elapsed,
            solver_ms=0.0 if solution is None else solution.solver_ms,
            history=() if solution is None else tuple(solution.history),
            solver_iterations=0 if solution is None else solution.solver_iterations,
            wheel_names=m.wheel_names,
            previous_angles=before,
            tau=m.tau,
            positions=m.positions,
            over_budget=over,
        )
