"""The time budget on slow and loaded machines (issue 21, part 2), on a fake clock: a budget cut
is a budget cut, the fallbacks are solver-free first, a run of periods without a solve brakes
instead of coasting, a budget below the floor keeps a robot at rest and is told, and the plan
file and ``swmr plan``'s exit code carry it."""

from __future__ import annotations

import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import swmr_cli as swmr
from swmr_cli.backends import ConicProgram, SolveResult, SolverOptions, SolveStatus
from swmr_cli.model.build import Model
from swmr_cli.planner.budget import BRAKE_AFTER_S, BudgetState, brake_after
from swmr_cli.references.samples import paper_bezier, resample
from swmr_cli.status import BUDGET_CUT, Outcome, Status

from .conftest import LAYOUT, FakeClock, SlowBackend, fake_clock, patch_planner, run_cli


def _line(n: int, speed: float, tau: float) -> np.ndarray:
    """A straight reference along x at ``speed`` [m/s], n + 1 samples on the tau grid."""
    t = np.arange(n + 1) * tau
    return np.column_stack([t, speed * t, 0 * t, 0 * t])


def _costly_checks(monkeypatch: pytest.MonkeyPatch, clock: FakeClock, cost: list[float]) -> None:
    """Every exact check costs ``cost[0]`` seconds of the fake clock (changeable mid-run)."""
    import swmr_cli.planner.feasibility

    real = swmr_cli.planner.feasibility.is_feasible

    def check(*args: Any) -> bool:
        clock.now += cost[0]
        return real(*args)

    patch_planner(monkeypatch, "is_feasible", check)


def test_brake_after_is_a_time_converted_with_tau() -> None:
    assert BRAKE_AFTER_S == 0.1
    assert brake_after(0.01) == 10 and brake_after(0.02) == 5 and brake_after(0.03) == 4
    assert brake_after(0.5) == 1  # at least one period


def test_the_floor_estimate_rises_fast_and_falls_slowly() -> None:
    b = BudgetState(0.01)
    assert not b.floor_over(1.0)  # nothing measured: nothing refused
    b.sample_floor(2e-3)
    assert b.floor_over(1.0) and not b.floor_over(None) and not b.floor_over(3.0)
    for _ in range(5):
        b.sample_floor(0.5e-3)
    assert b.floor_s is not None and 0.5e-3 < b.floor_s < 2e-3  # a tenth of the way each time


def test_periods_without_a_solve_brake_then_wait_at_rest(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Each exact check costs 2 ms of a 1 ms budget: no period can solve. From a moving start
    the robot keeps the (checked) warm plan for BRAKE_AFTER_S, then brakes without the solver,
    and at rest it waits (the floor, learnt from these periods, is over the budget) instead of
    driving off; once checks are cheap again the floor falls and it drives off."""
    clock = fake_clock(monkeypatch)
    cost = [2e-3]
    _costly_checks(monkeypatch, clock, cost)
    model = imoro.with_settings(max_iterations=3, time_budget_ms=1.0)
    backend = SlowBackend(clock, cost=0.3e-3, honour=True)
    ref = _line(400, 0.5, model.tau)
    planner = swmr.Planner(model, np.array([0.5, 0.0, 0.0]), backend=backend)  # type: ignore[arg-type]
    pose = ref[0, 1:4].copy()
    statuses: list[Status] = []
    speeds: list[float] = []
    for k in range(60):
        res = planner.step(pose, swmr.window(ref, k, model.K))
        statuses.append(Status.parse(res.status))
        speeds.append(float(np.hypot(res.command[0], res.command[1])))
        assert res.over_budget and statuses[-1].feasible_command
        pose = swmr.integrate(pose, res.nu[0], model.tau)
    n = brake_after(model.tau)
    assert all(s.unsolved for s in statuses)
    assert all(s.outcome is Outcome.TIME_BUDGET for s in statuses[: n - 1])
    assert statuses[n - 1].outcome is Outcome.BUDGET_BRAKE  # no coasting past 0.1 s
    assert speeds[0] == pytest.approx(0.5) and speeds[-1] == 0.0
    assert all(b <= a + 1e-12 for a, b in zip(speeds[n - 1 :], speeds[n:], strict=False))
    assert str(statuses[-1]) == "rest:time_budget:floor"
    assert backend.limits == []  # not one subproblem started
    # the machine recovers: checks cost nothing, the floor estimate falls below the budget
    cost[0] = 0.0
    moved = False
    for k in range(60, 200):
        res = planner.step(pose, swmr.window(ref, k, model.K))
        pose = swmr.integrate(pose, res.nu[0], model.tau)
        moved |= bool(np.any(res.command != 0.0))
    assert moved and backend.limits  # it drives off and solves again


def test_a_run_of_unsolved_periods_ends_with_a_solve(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Five periods without a solve (less than BRAKE_AFTER_S), then checks are cheap again:
    the robot never brakes and the run of unsolved periods starts again from zero."""
    clock = fake_clock(monkeypatch)
    cost = [2e-3]
    _costly_checks(monkeypatch, clock, cost)
    model = imoro.with_settings(max_iterations=1, time_budget_ms=1.0)
    backend = SlowBackend(clock, cost=0.3e-3, honour=True)
    ref = _line(100, 0.5, model.tau)
    planner = swmr.Planner(model, np.array([0.5, 0.0, 0.0]), backend=backend)  # type: ignore[arg-type]
    pose = ref[0, 1:4].copy()
    seen = []
    for k in range(30):
        cost[0] = 2e-3 if k < 5 or 10 <= k < 17 else 0.0
        res = planner.step(pose, swmr.window(ref, k, model.K))
        seen.append(Status.parse(res.status))
        pose = swmr.integrate(pose, res.nu[0], model.tau)
    assert all(s.unsolved for s in seen[:5] + seen[10:17])
    assert not any(s.outcome is Outcome.BUDGET_BRAKE for s in seen)
    assert not any(s.unsolved for s in seen[5:10])


class _GarbageWhenCut:
    """A backend whose every solve takes ``cost`` of the fake clock; cut by its time limit,
    it answers MAX_TIME with a point far outside the problem (an early interior-point
    iterate), or with no point at all (``point=False``)."""

    name = "garbage-when-cut"

    def __init__(self, clock: FakeClock, cost: float, point: bool = True):
        from swmr_cli.backends.clarabel_ import ClarabelBackend

        self.inner, self.clock, self.cost, self.point = ClarabelBackend(), clock, cost, point
        self.cuts = 0

    def setup(self, program: ConicProgram, options: SolverOptions) -> _GarbageWhenCut:
        self.session = self.inner.setup(program, options)
        return self

    def update(self, **data: np.ndarray | None) -> None:
        self.session.update(**data)

    def solve(self, time_limit: float | None = None) -> SolveResult:
        result = self.session.solve(None)
        if time_limit is not None and time_limit < self.cost:
            self.clock.now += time_limit
            self.cuts += 1
            x = None if not self.point or result.x is None else result.x + 1e3
            return replace(result, status=SolveStatus.MAX_TIME, x=x)
        self.clock.now += self.cost
        return result


@pytest.mark.parametrize("point", [True, False])
def test_a_small_problem_cut_by_the_budget_is_a_budget_cut(
    imoro: Model, monkeypatch: pytest.MonkeyPatch, point: bool
) -> None:
    """At rest the drive-off's small problem is cut by a 1 ms budget (each solve needs 5 ms)
    and answers garbage or nothing: the period is ``rest:time_budget:no_solve``, unsolved,
    never ``solver_failed:bad_answer``. The solver-free stand-in drives off: the best held
    motion scaled down into the wheel-speed cap, which the command meets. The next start
    from rest does not even start the small problem (it would not end in time)."""
    clock = fake_clock(monkeypatch)
    backend = _GarbageWhenCut(clock, cost=5e-3, point=point)
    # a reference ten times as fast as the wheel-speed cap: the best held motion breaks it,
    # so the small problem is needed
    model = _with_wheel_speed(imoro, 1.0).with_settings(time_budget_ms=1.0)
    ref = _line(50, 10.0, model.tau)
    planner = swmr.Planner(model, backend=backend)  # type: ignore[arg-type]
    res = planner.step(ref[0, 1:4], swmr.window(ref, 0, model.K))
    status = Status.parse(res.status)
    assert backend.cuts == 1
    assert str(status) == "rest:time_budget:no_solve", res.status
    assert status.unsolved and not status.failed and status.failure is None
    v = res.command
    assert v[0] > 0.0 and v[1] == 0.0 and v[2] == 0.0  # along the reference
    assert max(abs(mod.speed) for mod in res.modules) <= 1.0  # within the cap
    import swmr_cli.planner.starts.held as held

    built: list[int] = []
    real = held.small_program_data
    monkeypatch.setattr(held, "small_program_data", lambda *a: built.append(1) or real(*a))
    planner.reset()
    res = planner.step(ref[0, 1:4], swmr.window(ref, 0, model.K))
    assert built == []  # what one cost (the whole budget) does not fit: none is built
    assert Status.parse(res.status).first.value == "rest" and res.command[0] > 0.0


def test_the_stand_in_is_the_best_motion_scaled_into_the_terms_or_none(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The budget's solver-free stand-in on random motions over a wheel-speed cap: its hold
    meets every term, it keeps the motion's direction, and it is within a quarter of the
    largest scale that meets the cap (1/2 tried first, then the search over 2^-e and two
    bisections); a motion that no scale fixes (a wheel's velocity direction, a cone through
    rest) is refused after two checks instead of ten."""
    from types import SimpleNamespace

    import swmr_cli.planner.starts.held as held
    from swmr_cli.program.step import build_step
    from swmr_cli.program.structure import build_structure, horizon_for

    cap = 1.0
    model = _with_wheel_speed(imoro, cap)
    ref = np.zeros((model.K + 1, 3))
    h = horizon_for(model, np.zeros(3), np.zeros(3), ref, None)
    step = build_step(model, build_structure(model, h), h, np.tile([1.0, 0.0], (model.N, 1)))
    p = SimpleNamespace(model=model, expired=lambda: False)
    checks: list[int] = []
    real = held.terms_satisfied
    monkeypatch.setattr(held, "terms_satisfied", lambda *a: checks.append(1) or real(*a))
    rng = np.random.default_rng(3)
    for _ in range(40):
        best = rng.normal(size=3) * 10.0 ** rng.uniform(0.2, 2.8)
        fastest = float(np.hypot.reduce((best @ model.wheel_map).reshape(model.N, 2), axis=1).max())
        s_star = cap * (1.0 - held.FREE_MARGIN) / fastest  # the largest scale the cap allows
        if s_star >= 1.0 or s_star < 2.0**-held.STAND_IN_HALVINGS:
            continue
        checks.clear()
        got = held.stand_in(p, step, best)  # type: ignore[arg-type]
        assert got is not None
        scale = float(got @ best / (best @ best))
        assert np.allclose(got, scale * best, rtol=0, atol=1e-12 * np.abs(best).max())
        assert 0.75 * s_star <= scale <= s_star
        assert real(model, step, np.repeat(got[None], model.K, 0), held.FREE_MARGIN)
        assert len(checks) <= 2 + 4 + held.STAND_IN_REFINE
    # octo8: l1's ground velocity must not point rearward, so a motion backwards breaks it
    # at any scale
    model = swmr.load_layout(LAYOUT.parent / "octo8.toml")
    h = horizon_for(model, np.zeros(3), np.zeros(3), np.zeros((model.K + 1, 3)), None)
    step = build_step(model, build_structure(model, h), h, np.tile([1.0, 0.0], (model.N, 1)))
    p = SimpleNamespace(model=model, expired=lambda: False)
    checks.clear()
    assert held.stand_in(p, step, np.array([-0.5, 0.0, 0.0])) is None  # type: ignore[arg-type]
    assert len(checks) == 2


def test_a_turn_in_place_leaves_time_after_its_small_problems(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Wheels parked in an X, a reference too fast for a lowered wheel-speed cap: the start
    from rest solves small problems (0.4 ms each of a 1 ms budget) and then checks standing
    still (0.7 ms) before it turns the wheels. The first such period learns what follows
    its small problems and runs over; from then on the small problems end that much before
    the deadline (or are not started), and the turns end within the budget."""
    clock = fake_clock(monkeypatch)
    _costly_checks(monkeypatch, clock, [0.7e-3])
    backend = SlowBackend(clock, cost=0.4e-3, honour=True)
    model = _with_wheel_speed(imoro, 0.3).with_settings(time_budget_ms=1.0, max_iterations=1)
    angles = np.arctan2(model.positions[:, 1], model.positions[:, 0])
    ref = _line(50, 1.0, model.tau)
    planner = swmr.Planner(model, np.zeros(3), angles, backend=backend)  # type: ignore[arg-type]
    times, statuses = [], []
    for _ in range(6):
        planner.reset(np.zeros(3), angles)
        res = planner.step(ref[0, 1:4], swmr.window(ref, 0, model.K))
        times.append(res.solve_ms)
        statuses.append(Status.parse(res.status))
    assert all(s.first.value == "turn" for s in statuses), [str(s) for s in statuses]
    assert times[0] > 1.0  # nothing known yet of what follows the small problems
    assert all(t <= 1.0 + 1e-9 for t in times[1:]), times


def test_after_a_budget_brake_the_robot_waits_instead_of_driving_off_again(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Every solve needs 5 ms of a 1 ms budget. From rest the solver-free stand-in drives off
    (that period is a fresh plan: it does not count toward the brake); after BRAKE_AFTER_S of
    moving periods without a solve the robot brakes down to rest, and there it waits
    (``rest:time_budget:no_solve``, a zero command) instead of driving off on a stand-in
    again, only to brake again."""
    clock = fake_clock(monkeypatch)
    backend = _GarbageWhenCut(clock, cost=5e-3)
    model = _with_wheel_speed(imoro, 1.0).with_settings(time_budget_ms=1.0, max_iterations=3)
    ref = _line(300, 10.0, model.tau)
    planner = swmr.Planner(model, backend=backend)  # type: ignore[arg-type]
    pose = ref[0, 1:4].copy()
    seen: list[Status] = []
    commands: list[np.ndarray] = []
    for k in range(150):
        res = planner.step(pose, swmr.window(ref, k, model.K))
        seen.append(Status.parse(res.status))
        commands.append(res.command)
        pose = swmr.integrate(pose, res.nu[0], model.tau)
    assert all(s.unsolved for s in seen)
    assert seen[0].first.value == "rest" and commands[0][0] > 0.0  # the stand-in drove off
    n = brake_after(model.tau)
    braking = [k for k, s in enumerate(seen) if s.outcome is Outcome.BUDGET_BRAKE]
    assert braking and braking[0] == n  # the n-th moving period, the rest period not counted
    at_rest = [k for k in range(braking[0], len(seen)) if not np.any(commands[k])]
    assert at_rest, "the brake never reached rest"
    tail = range(at_rest[0] + 1, len(seen))
    assert len(tail) > 20
    assert all(not np.any(commands[k]) for k in tail)  # it never drives off again
    assert all(str(seen[k]) == "rest:time_budget:no_solve" for k in tail)


def test_a_solve_cut_before_its_first_point_is_no_solve(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Algorithm 1's only subproblem is cut with no point (MAX_TIME, x None): a budget cut
    (``time_budget:no_solve``), not ``solver_failed:max_time``."""
    clock = fake_clock(monkeypatch)
    backend = _GarbageWhenCut(clock, cost=5e-3, point=False)
    model = imoro.with_settings(time_budget_ms=1.0, max_iterations=1)
    ref = resample(paper_bezier(), model.tau)
    nu0 = (ref[1, 1:4] - ref[0, 1:4]) / model.tau
    planner = swmr.Planner(model, nu0, backend=backend)  # type: ignore[arg-type]
    res = planner.step(ref[0, 1:4], swmr.window(ref, 0, model.K))
    assert backend.cuts == 1
    assert Status.parse(res.status).outcome is Outcome.TIME_BUDGET, res.status
    assert res.status.endswith(":no_solve") and Status.parse(res.status).unsolved


def test_under_a_budget_the_brake_tries_its_ramps_before_a_small_problem(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Moving faster than a wheel-speed cap allows (the cap lowered under the robot), with
    every scaled hold that jumps at once refused (as an acceleration limit would): with a
    budget the brake's first iterate comes from the solver-free ramps and no small problem
    is solved; without one from the best profile along nu^0 (a small problem) first."""
    import swmr_cli.planner.starts.moving as moving

    calls: list[str] = []
    real_hold, real_profile = moving.scaled_hold, moving.brake_profile

    def hold(*args: Any, slopes: Any = None, **kwargs: Any) -> Any:
        if slopes == (1.0,):
            calls.append("jump")
            return None
        calls.append("ramps")
        return (
            real_hold(*args, **kwargs)
            if slopes is None
            else real_hold(*args, slopes=slopes, **kwargs)
        )

    def profile(*args: Any) -> Any:
        calls.append("profile")
        return real_profile(*args)

    monkeypatch.setattr(moving, "scaled_hold", hold)
    monkeypatch.setattr(moving, "brake_profile", profile)
    ref = _line(50, 1.0, imoro.tau)
    nu0 = np.array([1.0, 0.0, 0.0])
    slow = _with_wheel_speed(imoro, 0.8)
    for budget, expected in ((None, ["jump", "profile"]), (50.0, ["jump", "ramps"])):
        calls.clear()
        planner = swmr.Planner(slow.with_settings(time_budget_ms=budget, max_iterations=1), nu0)
        res = planner.step(ref[0, 1:4], swmr.window(ref, 0, slow.K))
        assert res.status.startswith("brake:"), res.status
        assert calls == expected, (budget, calls)


def _with_wheel_speed(model: Model, cap: float) -> Model:
    """The model with its wheel-speed limit at ``cap`` [m/s]."""
    from swmr_cli.model.config import load_config, parse_config

    raw = load_config(LAYOUT).model_dump(exclude_none=True)
    for c in raw.get("constraints", []):
        if c["type"] == "wheel_speed":
            c["max"] = cap
    built = swmr.build_model(parse_config(raw, "test"))
    return built.with_settings(max_iterations=model.max_iterations)


def test_warm_up_measures_the_floor_and_keeps_the_session(imoro: Model) -> None:
    """warm_up() measures the step with its solves and without one (positive, finite), sets
    the planner's floor and what a small problem costs, warns only when the budget is below
    the floor, and leaves the solver session set up, so the first real step sets nothing up."""
    setups = {"n": 0}
    from swmr_cli.backends import default_backend

    inner = default_backend()

    class Counting:
        name = inner.name

        def setup(self, program: ConicProgram, options: SolverOptions) -> Any:
            setups["n"] += 1
            return inner.setup(program, options)

    planner = swmr.Planner(imoro.with_settings(time_budget_ms=1e6), backend=Counting())  # type: ignore[arg-type]
    warmed = planner.warm_up()
    assert 0.0 < warmed.floor_ms < 1e6 and warmed.step_ms > 0.0 and warmed.warning is None
    # the floor reported is the largest of driving off, turning and moving; the planner keeps
    # the moving one (whether a robot at rest may drive off), and what a small problem costs
    floor_s, small_s = planner._budget.floor_s, planner._budget.small_s
    assert floor_s is not None and 0.0 < 1e3 * floor_s <= warmed.floor_ms
    assert small_s is not None and small_s > 0.0
    before = setups["n"]
    assert before >= 1
    ref = resample(paper_bezier(), imoro.tau)
    planner.step(ref[0, 1:4], swmr.window(ref, 0, imoro.K))
    planner.step(ref[0, 1:4], swmr.window(ref, 1, imoro.K))
    assert setups["n"] == before  # the warmed session serves the real steps
    planner.reset()
    planner.step(ref[0, 1:4], swmr.window(ref, 0, imoro.K))
    assert setups["n"] == before + 1  # a reset is a fresh start


def test_plan_writes_over_budget_and_exits_1_when_most_periods_had_no_solve(
    tmp_path: Path,
) -> None:
    """A budget of 1 us (below any machine's floor): ``swmr plan`` warns once before
    planning, every planned row says ``over_budget`` 1 and is unsolved, the plan still
    passes ``swmr check``, and the exit code is 1 with the budget named."""
    import csv

    layout = tmp_path / "tiny.toml"
    layout.write_text(
        LAYOUT.read_text().replace("[planner]", "[planner]\ntime_budget_ms = 0.001", 1)
    )
    out = tmp_path / "plan.csv"
    code, text = run_cli("plan", str(layout), "--ref", "examples/paper_bezier.csv", "-o", str(out))
    assert code == 1, text
    assert "below this machine's floor" in text and text.count("below this machine's floor") == 1
    assert "had no solve within [planner] time_budget_ms = 0.001" in text
    assert "Slow the reference" not in text  # the budget, not the reference, is why
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert rows[0]["over_budget"] == "0"
    assert {r["over_budget"] for r in rows[1:]} == {"1"}
    assert all(Status.parse(r["status"]).unsolved for r in rows[1:])
    code, text = run_cli("check", str(layout), str(out))
    assert code == 0, text


def test_a_plan_without_a_budget_has_no_overrun(tmp_path: Path) -> None:
    import csv

    out = tmp_path / "plan.csv"
    code, text = run_cli(
        "plan", str(LAYOUT), "--ref", "examples/paper_bezier.csv", "-o", str(out), "-q"
    )
    assert code == 0, text
    with out.open() as f:
        assert {r["over_budget"] for r in csv.DictReader(f)} == {"0"}


def test_serve_warns_of_a_budget_below_the_floor_before_its_ready_line() -> None:
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "swmr_cli", "serve", str(LAYOUT), "--budget-ms", "0.001"],
        input="", capture_output=True, text=True, timeout=120,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 2, lines
    assert lines[0].startswith("warning: the time budget of 0.001 ms is below")
    assert lines[1].startswith("swmr serve: ready:") and "floor" in lines[1]


def test_the_warm_up_keeps_a_warm_small_problem_s_cost(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The first small problem of a process is cold (its code, the solver's first set-up):
    the budget's estimate after the warm-up is a later one's cost, not that one's (kept, it
    would keep small problems out of a budget of a few milliseconds). The durations are made
    up: the first solve "takes" 5 ms, every later one 0.7 ms."""
    seen: list[float] = []
    sample = BudgetState.sample_small

    def made_up(self: BudgetState, elapsed_s: float) -> None:
        seen.append(elapsed_s)
        sample(self, 5e-3 if len(seen) == 1 else 0.7e-3)

    monkeypatch.setattr(BudgetState, "sample_small", made_up)
    planner = swmr.Planner(imoro.with_settings(time_budget_ms=2.0))
    planner.warm_up()
    assert len(seen) >= 2
    assert planner._budget.small_s == pytest.approx(0.7e-3)
    assert planner._budget.small_least_s == pytest.approx(0.7e-3)


def test_a_refused_small_problem_relaxes_the_estimate_toward_the_least_seen() -> None:
    """One slow solve raises the estimate; without a solve nothing would lower it again, so
    each refusal moves it toward the least cost seen (never below), until one fits again."""
    budget = BudgetState(0.01)
    budget.refused_small()  # nothing known yet: nothing to relax
    assert budget.small_s is None
    budget.sample_small(0.1)
    budget.sample_small(0.4)  # a spike: halfway up
    assert budget.small_s == pytest.approx(0.25)
    deadline = time.perf_counter() + 100.0  # 100 s away, whatever the machine
    budget.small_s = 200.0  # so slow of late that a problem would end past the deadline
    assert not budget.small_fits(deadline)
    estimates = []
    for _ in range(200):
        budget.refused_small()
        estimates.append(budget.small_s)
    assert all(b < a for a, b in zip([200.0, *estimates], estimates[:60], strict=False))
    assert min(e for e in estimates if e is not None) >= 0.1  # never below the least seen
    assert budget.small_fits(deadline)  # tried again


def test_a_small_problem_the_budget_refuses_relaxes_the_planner_s_estimate(imoro: Model) -> None:
    """A small problem refused for want of time (its estimate would pass the deadline) moves
    the planner's estimate toward the least seen, and solves nothing."""
    from swmr_cli.planner.starts.held import held_qp, small_program

    planner = swmr.Planner(imoro.with_settings(time_budget_ms=2.0))
    budget = planner._budget
    budget.sample_small(1e-3)
    budget.small_s = 100.0  # far longer than the deadline below leaves
    ahead = planner._made_up_ahead()
    p = planner._period(np.zeros(3), ahead, time.perf_counter() + 10.0)
    step = p.step_for(planner._state.directions(None))
    f = step.cost_map @ step.x_stop + step.cost_c
    qp = held_qp(p.structure, step, 1.0, f)
    nu, why = small_program(p, step, qp.x0, qp.T, qp.P, qp.q, [], p.small_deadline)
    assert nu is None and why == BUDGET_CUT
    assert budget.small_s == pytest.approx(100.0 + 0.1 * (1e-3 - 100.0))
    assert p.solver_s == 0.0  # nothing was built or solved
