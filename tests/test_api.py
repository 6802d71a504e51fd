"""The public Python API: the README's loop, measured feedback, wrapped yaw, module states."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

import swmr_cli as swmr
from swmr_cli.audit.checks import audit
from swmr_cli.audit.planfile import PlanData
from swmr_cli.backends import ConicProgram, SolveResult, SolverOptions, SolveStatus
from swmr_cli.errors import SolverError
from swmr_cli.model.build import Model
from swmr_cli.references.samples import paper_bezier

from .conftest import SlowBackend, budgeted, fake_clock, patch_planner

ROOT = Path(__file__).resolve().parents[1]


def test_public_names_resolve() -> None:
    for name in swmr.__all__:
        assert getattr(swmr, name) is not None, name
    assert issubclass(swmr.SolverError, swmr.SwmrError)


def test_readme_loop_runs_as_written(monkeypatch: pytest.MonkeyPatch) -> None:
    text = (ROOT / "README.md").read_text()
    section = text[text.index("## Use from Python") :]
    code = re.search(r"```python\n(.*?)```", section, re.S)
    assert code is not None
    monkeypatch.chdir(ROOT)
    namespace: dict[str, object] = {}
    exec(compile(code.group(1), "README.md", "exec"), namespace)
    assert namespace["k"] == 99
    # from rest, with 2 % slip, it still follows the paper's reference closely
    assert float(namespace["worst"]) < 0.2  # type: ignore[arg-type]


def _command_rows(
    model: Model, measured_nu: np.ndarray, measured_angles: np.ndarray, res: swmr.StepResult
) -> PlanData:
    """A two-row plan (measured state, then the command) for the audit's own formulas."""
    cols: dict[str, np.ndarray] = {
        "k": np.array([0.0, 1.0]),
        "t": np.array([0.0, model.tau]),
        "vx": np.array([measured_nu[0], res.command[0]]),
        "vy": np.array([measured_nu[1], res.command[1]]),
        "omega": np.array([measured_nu[2], res.command[2]]),
    }
    for n, name in enumerate(model.wheel_names):
        cols[f"{name}_angle"] = np.array([measured_angles[n], res.angles[n]])
    return PlanData("<step>", cols)


def _command_violations(model: Model, plan: PlanData) -> list[str]:
    """Checks the command row (k = 1) breaks; row 0 is the measured state, which may."""
    report = audit(model, plan)
    # row 0 is the measured state (slip makes its angles disagree with its velocity); the
    # command row must agree with its own angles, so alignment is checked there too
    return [
        f"{c.check}[{c.wheel}]"
        for c in report.checks
        if 1 in c.violating_k and c.check not in ("pose", "rate_column")
    ]


def _disturbed_loop(model: Model, steps: int, seed: int) -> list[tuple[str, list[str]]]:
    """Closed loop on the paper reference with slip (measured velocity off by up to 20 %)
    and steering-encoder noise (up to 0.05 rad); per step the status and what the command
    breaks, judged by the audit against the measured state."""
    rng = np.random.default_rng(seed)
    ref = swmr.resample(paper_bezier(), model.tau)
    steps = min(steps, len(ref) - 1)
    pose = ref[0, 1:4].copy()
    nu0 = (ref[1, 1:4] - ref[0, 1:4]) / model.tau
    c, s = math.cos(pose[2]), math.sin(pose[2])
    nu0 = np.array([c * nu0[0] + s * nu0[1], -s * nu0[0] + c * nu0[1], nu0[2]])
    planner = swmr.Planner(model, nu0)
    true_angles = np.array(planner.angles)
    velocity = nu0.copy()
    out = []
    for k in range(steps):
        measured_nu = velocity * (1.0 + rng.uniform(-0.2, 0.2, 3))
        measured_angles = true_angles + rng.uniform(-0.05, 0.05, model.N)
        res = planner.step(
            pose, swmr.window(ref, k, model.K), swmr.Measured(measured_nu, measured_angles)
        )
        out.append(
            (
                res.status,
                _command_violations(model, _command_rows(model, measured_nu, measured_angles, res)),
            )
        )
        pose = swmr.integrate(pose, measured_nu, model.tau)
        velocity = np.array(res.command)
        true_angles = np.array(res.angles)
    return out


@pytest.mark.parametrize("layout", ["imoro", "tri", "octo8"])
def test_disturbed_commands_stay_within_every_limit(layout: str) -> None:
    model = swmr.load_layout(ROOT / "layouts" / f"{layout}.toml")
    results = _disturbed_loop(model, 100, seed={"imoro": 1, "tri": 2, "octo8": 3}[layout])
    broken = [(k, st, v) for k, (st, v) in enumerate(results) if v]
    assert not broken, broken[:3]
    # the disturbances are real: the fallbacks had to act in some periods
    firsts = {swmr.Status.parse(st).first for st, _ in results}
    assert firsts & {swmr.First.BRAKE, swmr.First.STEER, swmr.First.HOLD}, firsts


def test_disturbed_rover_flags_what_it_cannot_meet() -> None:
    model = swmr.load_layout(ROOT / "layouts" / "rover6.toml")
    results = _disturbed_loop(model, 100, seed=3)
    assert any(v for _, v in results)  # the disturbances do make some periods infeasible
    for k, (st, violations) in enumerate(results):
        if violations:  # only a flagged stop may break a limit
            assert not swmr.Status.parse(st).feasible_command, (k, st, violations)


def test_measured_angles_anchor_the_steering_cones(imoro: Model) -> None:
    ref = swmr.resample(paper_bezier(), imoro.tau)
    nu0 = np.array([1.0, 0.0, 0.0])
    planner = swmr.Planner(imoro, nu0)
    measured = np.full(imoro.N, 0.3)  # the wheels really point 0.3 rad off the velocity
    res = planner.step(ref[0, 1:4], swmr.window(ref, 0, imoro.K), swmr.Measured(angles=measured))
    delta = imoro.steer_rate * imoro.tau
    assert np.all(np.abs(np.asarray(res.angles) - measured) <= delta * (1 + 1e-9))
    assert np.all(res.previous_angles == measured)
    # without the measurement the same step would keep the angles at 0 (aligned with nu0)
    own = swmr.Planner(imoro, nu0).step(ref[0, 1:4], swmr.window(ref, 0, imoro.K))
    assert np.all(np.abs(np.asarray(own.angles)) <= delta * (1 + 1e-9))
    assert not np.allclose(own.angles, res.angles)


def test_measured_velocity_replaces_the_last_command(imoro: Model) -> None:
    ref = swmr.resample(paper_bezier(), imoro.tau)
    planner = swmr.Planner(imoro, np.array([1.0, 0.0, 0.0]))
    res = planner.step(
        ref[0, 1:4], swmr.window(ref, 0, imoro.K), swmr.Measured(velocity=np.array([0.5, 0, 0]))
    )
    assert np.array_equal(res.nu[0], [0.5, 0.0, 0.0])
    with pytest.raises(swmr.StateError):
        planner.step(ref[0, 1:4], swmr.window(ref, 1, imoro.K), swmr.Measured(velocity=[1.0]))
    with pytest.raises(swmr.StateError):
        planner.step(
            ref[0, 1:4], swmr.window(ref, 1, imoro.K), swmr.Measured(angles=[math.nan] * 4)
        )


@pytest.mark.parametrize("turns", [1, -2, 5])
def test_wrapped_yaw_plans_as_the_unwrapped_one(imoro: Model, turns: int) -> None:
    ref = swmr.resample(paper_bezier(), imoro.tau)
    nu0 = np.array([0.5, 0.2, 3.0])
    a, b = swmr.Planner(imoro, nu0), swmr.Planner(imoro, nu0)
    pose = ref[0, 1:4].copy()
    for k in range(20):
        window = swmr.window(ref, k, imoro.K)
        ra = a.step(pose, window)
        wrapped = pose.copy()
        wrapped[2] += 2 * math.pi * turns
        rb = b.step(wrapped, window)
        # equal up to the rounding of psi + 2 pi n, amplified to the solver's tolerance; an
        # unwrapped 2 pi error would show as a spin of several rad/s
        np.testing.assert_allclose(ra.command, rb.command, rtol=0, atol=1e-6)
        pose = swmr.integrate(pose, ra.nu[0], imoro.tau)


def test_module_states_follow_wpilib_conventions(imoro: Model) -> None:
    ref = swmr.resample(paper_bezier(), imoro.tau)
    planner = swmr.Planner(imoro, np.array([0.0, 1.0, 0.0]), np.full(imoro.N, math.pi / 2))
    res = planner.step(ref[0, 1:4], swmr.window(ref, 0, imoro.K))
    vx, vy, om = res.command
    for n, m in enumerate(res.modules):
        dx, dy = imoro.positions[n]
        zx, zy = vx - om * dy, vy + om * dx
        assert m.name == imoro.wheel_names[n]
        assert m.speed * math.cos(m.angle) == pytest.approx(zx, abs=1e-12)
        assert m.speed * math.sin(m.angle) == pytest.approx(zy, abs=1e-12)
        assert m.rate == pytest.approx((m.angle - math.pi / 2) / imoro.tau)


def test_reset_starts_again(imoro: Model) -> None:
    ref = swmr.resample(paper_bezier(), imoro.tau)
    planner = swmr.Planner(imoro)
    first = planner.step(ref[0, 1:4], swmr.window(ref, 0, imoro.K))
    planner.step(ref[1, 1:4], swmr.window(ref, 1, imoro.K))
    planner.reset()
    assert planner.previous is None and np.all(planner.nu0 == 0.0)
    again = planner.step(ref[0, 1:4], swmr.window(ref, 0, imoro.K))
    assert np.array_equal(first.nu, again.nu) and first.status == again.status


class _Faulty:
    """A backend whose sessions delegate to Clarabel but raise on chosen solves."""

    name = "faulty"

    def __init__(self, fail: set[int], error: type[BaseException] = RuntimeError):
        from swmr_cli.backends.clarabel_ import ClarabelBackend

        self.inner = ClarabelBackend()
        self.fail = fail
        self.error = error
        self.calls = 0

    def setup(self, program: ConicProgram, options: SolverOptions) -> _Faulty:
        self.session = self.inner.setup(program, options)
        return self

    def update(self, **data: np.ndarray | None) -> None:
        self.session.update(**data)

    def solve(self, time_limit: float | None = None) -> SolveResult:
        self.calls += 1
        if self.calls in self.fail:
            try:
                raise self.error("injected")
            except BaseException as err:  # as clarabel_.py wraps a real backend's failure
                raise SolverError(f"injected: {err}") from None
        return self.session.solve(time_limit)


def test_planner_survives_a_raising_solver(imoro: Model) -> None:
    ref = swmr.resample(paper_bezier(), imoro.tau)
    nu0 = (ref[1, 1:4] - ref[0, 1:4]) / imoro.tau
    backend = _Faulty(fail=set(range(3, 200, 4)))
    planner = swmr.Planner(imoro, nu0, backend=backend)  # type: ignore[arg-type]
    pose = ref[0, 1:4].copy()
    statuses = []
    for k in range(40):
        res = planner.step(pose, swmr.window(ref, k, imoro.K))
        statuses.append(swmr.Status.parse(res.status))
        pose = swmr.integrate(pose, res.nu[0], imoro.tau)
    failed = [s for s in statuses if s.outcome is swmr.Outcome.SOLVER_FAILED]
    assert len(failed) >= 5 and all(s.detail == "raised" for s in failed)
    assert all(s.feasible_command for s in statuses)


def test_clarabel_failures_become_solver_errors(monkeypatch: pytest.MonkeyPatch) -> None:
    import clarabel

    from swmr_cli.backends.clarabel_ import ClarabelBackend

    class Panicking:
        def __init__(self, *args: object) -> None:
            pass

        def solve(self) -> None:
            raise BaseException("pyo3 panic")  # PanicException derives from BaseException

    import scipy.sparse as sp

    from swmr_cli.backends import ConeKind, ConeSpec

    program = ConicProgram(
        sp.csc_matrix(np.eye(1)),
        np.zeros(1),
        sp.csc_matrix(np.ones((1, 1))),
        np.ones(1),
        (ConeSpec(ConeKind.NONNEG, 1),),
    )
    session = ClarabelBackend().setup(program, SolverOptions())
    assert session.solve().status is SolveStatus.SOLVED
    monkeypatch.setattr(clarabel, "DefaultSolver", Panicking)
    session = ClarabelBackend().setup(program, SolverOptions())
    with pytest.raises(SolverError, match="pyo3 panic"):
        session.solve()


def test_an_updated_clarabel_session_solves_as_one_given_whole_arrays() -> None:
    """The session sends Clarabel only the entries of A that changed, and b, q as lists: after
    updates of some entries, of none, of all, and two updates before one solve, every answer is
    that of a Clarabel solver given every array whole, to rounding (Clarabel scales a partial
    update in another order; an update keeps the first setup's equilibration, so a solver set
    up afresh would differ by about 1e-8)."""
    import clarabel
    import scipy.sparse as sp

    from swmr_cli.backends import ConeKind, ConeSpec
    from swmr_cli.backends.clarabel_ import ClarabelBackend, _settings

    rng = np.random.default_rng(5)
    n, m = 4, 6
    A = sp.random(m, n, density=0.7, random_state=1, format="csc") + sp.eye(m, n, format="csc")
    A = sp.csc_matrix(A)
    P = sp.csc_matrix(np.eye(n))
    cones = (ConeSpec(ConeKind.NONNEG, 2), ConeSpec(ConeKind.SOC, 4))
    b = np.array([1.0, 1.0, 2.0, 0.1, 0.1, 0.1])

    A_data, q = A.data.copy(), rng.normal(size=n)
    session = ClarabelBackend().setup(ConicProgram(P, q, A, b, cones), SolverOptions())
    settings = _settings(SolverOptions())
    settings.input_sparse_dropzeros = False
    whole = clarabel.DefaultSolver(
        P, q, A, b, [clarabel.NonnegativeConeT(2), clarabel.SecondOrderConeT(4)], settings
    )
    history = [A_data]
    for trial in range(18):
        if trial % 6 == 0:
            A_data = A_data.copy()
            A_data[rng.integers(0, A_data.size, 2)] += rng.normal(size=2) * 0.3
        elif trial % 6 == 1:
            A_data = A_data + 0.05 * rng.normal(size=A_data.size)
        elif trial % 6 == 2:  # two updates, one solve: the first one's entries must arrive too
            first = A_data.copy()
            first[0] += 0.2
            session.update(A_data=first)
            A_data = first.copy()
            A_data[-1] -= 0.1
        elif trial % 6 == 4:  # back to an earlier A (A -> B -> A, as a period's A often goes)
            A_data = history[0 if trial % 12 == 4 else -3].copy()
        elif trial % 6 == 5:  # an update that fails half-way (A taken, b refused) ...
            session.update(A_data=A_data + 0.3, b=np.ones(m + 1), q=q)
            with pytest.raises(SolverError):
                session.solve()
            A_data = A_data.copy()  # ... then the same A as before it: it must arrive again
        history.append(A_data)
        q = rng.normal(size=n)  # trial 3: A unchanged
        session.update(A_data=A_data, b=b, q=q)
        got = session.solve()
        whole.update(A=A_data.copy(), b=b.copy(), q=q.copy())
        oracle = whole.solve()
        assert got.status is SolveStatus.SOLVED and str(oracle.status) == "Solved"
        np.testing.assert_allclose(got.x, np.asarray(oracle.x), rtol=0, atol=1e-13)


def test_a_clarabel_time_limit_is_kept_on_the_wall_clock(monkeypatch: pytest.MonkeyPatch) -> None:
    """The session stops Clarabel between interior-point iterations by the wall clock (its
    own time_limit ran 0.2-0.5 ms ahead and cut 1 ms budgets in half): with a clock that
    advances 1 s per reading, a 4.5 s limit stops the solve as iteration 3 would begin (it
    would end at 5 s), without a limit nothing stops it, and an iterate that meets the
    tolerances as time runs out is reported solved."""

    import swmr_cli.backends.clarabel_ as clarabel_

    class Ticking:
        def __init__(self) -> None:
            self.now = -1.0

        def perf_counter(self) -> float:
            self.now += 1.0
            return self.now

    program = _small_program()
    monkeypatch.setattr(clarabel_, "time", Ticking())
    session = clarabel_.ClarabelBackend().setup(program, SolverOptions())
    cut = session.solve(4.5)
    assert cut.status is SolveStatus.MAX_TIME and cut.iterations == 3, cut
    full = session.solve(None)
    assert full.status is SolveStatus.SOLVED and full.iterations > 3
    assert math.isinf(session._settings.time_limit)  # Clarabel's own limit is never used
    # out of time just as the iterate meets the tolerances: solved, not cut
    last = session.solve(full.iterations + 1.5)
    assert last.status is SolveStatus.SOLVED and last.iterations == full.iterations, last


def _small_program(n: int = 8) -> ConicProgram:
    import scipy.sparse as sp

    from swmr_cli.backends import ConeKind, ConeSpec

    rng = np.random.default_rng(2)
    return ConicProgram(
        sp.csc_matrix(np.eye(n)),
        rng.normal(size=n),
        sp.csc_matrix(np.vstack([np.eye(n), -np.eye(n)])),
        np.ones(2 * n),
        (ConeSpec(ConeKind.NONNEG, 2 * n),),
    )


def test_a_budgeted_clarabel_session_is_freed_with_its_last_reference() -> None:
    """The time-limit callback the Rust solver holds refers to no session: a session that
    solved with a limit goes with its last reference (Clarabel's solver type takes no part in
    garbage collection, so a cycle through it would never be freed)."""
    import weakref

    from swmr_cli.backends.clarabel_ import ClarabelBackend

    session = ClarabelBackend().setup(_small_program(), SolverOptions())
    assert session.solve(1.0).status is SolveStatus.SOLVED
    alive = weakref.ref(session)
    del session
    assert alive() is None


@pytest.mark.parametrize("which", ["SIGINT", "SIGTERM"])
def test_a_signal_during_a_budgeted_solve_is_raised_after_it(
    which: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A handler that raises would run inside Clarabel's callback, where pyo3 prints and drops
    the exception (or exits the process on SystemExit, skipping every ``finally``): during a
    budgeted solve the signal is recorded, stops the solve, and reaches its own handler once
    Clarabel has returned, which raises as usual; the handlers are put back."""
    import signal
    import time as real_time

    import swmr_cli.backends.clarabel_ as clarabel_
    from swmr_cli.errors import Terminated

    sig = getattr(signal, which)

    def terminated(signum: int, frame: object) -> None:
        raise Terminated(143)

    if which == "SIGTERM":
        original = signal.signal(sig, terminated)
        expected: type[BaseException] = Terminated
    else:
        original = signal.signal(sig, signal.default_int_handler)
        expected = KeyboardInterrupt
    handler = signal.getsignal(sig)

    class Clock:
        calls = 0

        def perf_counter(self) -> float:
            Clock.calls += 1
            if Clock.calls == 4:  # inside the callback, as iteration 2 begins
                signal.raise_signal(sig)
            return real_time.perf_counter()

    monkeypatch.setattr(clarabel_, "time", Clock())
    session = clarabel_.ClarabelBackend().setup(_small_program(), SolverOptions())
    try:
        with pytest.raises(expected):
            session.solve(10.0)
        assert signal.getsignal(sig) is handler
        Clock.calls = -1000  # no more signals: the session still solves
        assert session.solve(10.0).status is SolveStatus.SOLVED
    finally:
        signal.signal(sig, original)


def test_solve_result_keeps_only_finite_answers_of_the_right_shape() -> None:
    ok = SolveResult.checked(SolveStatus.SOLVED, [1.0, 2.0], [0.0], 2, 1, 5, 0.1)
    assert ok.usable and ok.x is not None and ok.z is not None
    assert SolveResult.checked(SolveStatus.SOLVED, [1.0, math.nan], None, 2, 1, 5, 0.1).x is None
    assert SolveResult.checked(SolveStatus.SOLVED, [1.0], None, 2, 1, 5, 0.1).x is None
    assert not SolveResult.checked(SolveStatus.PRIMAL_INFEASIBLE, [1, 2], None, 2, 1, 1, 0).usable


def test_walls_between_rooms() -> None:
    """Only backends/clarabel_.py imports clarabel; the planner's rooms never import the CLI
    or reach the solver except through the backend protocol."""
    import ast

    package = ROOT / "swmr_cli"
    for path in package.rglob("*.py"):
        tree = ast.parse(path.read_text())
        names = set()
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names.update(a.name.split(".")[0] for a in node.names)
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names.add(node.module.split(".")[0])
        rel = path.relative_to(package).as_posix()
        if rel != "backends/clarabel_.py":
            assert "clarabel" not in names, rel
        if rel in ("planner.py", "strategies.py", "solve.py", "compile.py", "motion.py"):
            assert not names & {"typer", "rich", "clarabel"}, rel


@pytest.mark.parametrize("check_ms", [0.05, 0.15, 0.3])
def test_the_work_after_each_solve_counts_against_the_budget(
    imoro: Model, monkeypatch: pytest.MonkeyPatch, check_ms: float
) -> None:
    """Every exact check of a candidate costs ``check_ms`` of the fake clock (more than the
    fixed reserve once it is 0.15 ms or more): the planner learns what the work after a solve
    costs and keeps that back, so no step ends past its budget."""
    import swmr_cli.planner.feasibility

    clock = fake_clock(monkeypatch)
    real = swmr_cli.planner.feasibility.is_feasible

    def slow_check(*args: object) -> bool:
        clock.now += 1e-3 * check_ms
        return real(*args)  # type: ignore[arg-type]

    patch_planner(monkeypatch, "is_feasible", slow_check)
    model = imoro.with_settings(max_iterations=3, time_budget_ms=2.0, cost_tolerance=0.0)
    backend = SlowBackend(clock, cost=0.5e-3, honour=True)
    planner, ref, pose = budgeted(model, backend)
    late = []
    for k in range(12):
        res = planner.step(pose, swmr.window(ref, k, model.K))
        if k >= 2:  # the first periods learn the cost of a check
            late.append(res.solve_ms - 2.0)
        assert res.iterations >= 1 and swmr.Status.parse(res.status).feasible_command
        pose = swmr.integrate(pose, res.nu[1], model.tau)
    assert max(late) <= 1e-9, late


def test_one_slow_period_does_not_starve_the_next(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    """One exact check after a solve takes 5 ms (a collector pause, a loaded machine) in
    period 3: the learned reserve does not then keep later periods from solving (every
    period from 4 on solves), and the step over its budget says so."""
    import swmr_cli.planner.feasibility

    clock = fake_clock(monkeypatch)
    real = swmr_cli.planner.feasibility.is_feasible
    period = {"k": 0, "calls": 0}

    def check(*args: object) -> bool:
        period["calls"] += 1
        # period 3's second check: the first solve's answer (the first is the warm start's)
        clock.now += 5e-3 if (period["k"], period["calls"]) == (3, 2) else 0.05e-3
        return real(*args)  # type: ignore[arg-type]

    patch_planner(monkeypatch, "is_feasible", check)
    model = imoro.with_settings(max_iterations=3, time_budget_ms=2.0)
    backend = SlowBackend(clock, cost=0.5e-3, honour=True)
    planner, ref, pose = budgeted(model, backend)
    for k in range(12):
        period["k"], period["calls"] = k, 0
        res = planner.step(pose, swmr.window(ref, k, model.K))
        if k == 3:
            assert res.over_budget
        if k >= 4:
            assert res.iterations >= 1 and "no_solve" not in res.status, (k, res.status)
        pose = swmr.integrate(pose, res.nu[1], model.tau)


@pytest.mark.parametrize("honour", [True, False])
def test_the_budget_counts_every_solve(
    imoro: Model, monkeypatch: pytest.MonkeyPatch, honour: bool
) -> None:

    clock = fake_clock(monkeypatch)
    # cost_tolerance 0: every iteration runs until the budget stops it
    model = imoro.with_settings(max_iterations=3, time_budget_ms=1.0, cost_tolerance=0.0)
    backend = SlowBackend(clock, cost=0.6e-3, honour=honour)
    planner, ref, pose = budgeted(model, backend)
    for k in range(10):
        backend.limits.clear()
        res = planner.step(pose, swmr.window(ref, k, model.K))
        status = swmr.Status.parse(res.status)
        assert status.outcome is swmr.Outcome.TIME_BUDGET, res.status
        assert status.feasible_command
        # every solve got the time left, less what the rest of the iteration needs
        assert all(limit is not None and limit > 0 for limit in backend.limits)
        if honour:
            assert res.solve_ms <= 1.0 + 1e-9 and not res.over_budget
            assert len(backend.limits) == 2  # 0.6 ms, then the 0.3 ms left
        else:  # a blocking solve overruns once, then no subproblem starts
            assert len(backend.limits) == 2 and res.over_budget
        pose = swmr.integrate(pose, res.nu[0], model.tau)


def test_odometry_yaw_crossing_pi_between_periods(imoro: Model) -> None:
    """Spinning through +-pi, odometry's yaw jumps by 2 pi from one period to the next; the
    planner continues it from its last pose, so the commands equal the unwrapped run's."""
    t = np.arange(0.0, 1.0001, imoro.tau)
    ref = np.column_stack([t, 0.3 * t, 0 * t, 2.5 + 3.0 * t])  # psi 2.5 -> 5.5 rad
    nu0 = np.array([0.3, 0.0, 3.0])
    a, b = swmr.Planner(imoro, nu0), swmr.Planner(imoro, nu0)
    pose = ref[0, 1:4].copy()
    crossed = False
    for k in range(len(t) - 1):
        window = swmr.window(ref, k, imoro.K)
        ra = a.step(pose, window)
        odometry = pose.copy()
        odometry[2] = math.remainder(pose[2], 2 * math.pi)
        crossed = crossed or odometry[2] < 0.0
        rb = b.step(odometry, window)
        np.testing.assert_allclose(ra.command, rb.command, rtol=0, atol=1e-6)
        pose = swmr.integrate(pose, ra.nu[0], imoro.tau)
    assert crossed


def test_a_refused_measurement_changes_nothing(imoro: Model) -> None:
    ref = swmr.resample(paper_bezier(), imoro.tau)
    nu0 = np.array([1.0, 0.0, 0.0])
    planner, fresh = swmr.Planner(imoro, nu0), swmr.Planner(imoro, nu0)
    bad = swmr.Measured(velocity=np.array([math.nan, 0.0, 0.0]), angles=np.full(imoro.N, 3.0))
    with pytest.raises(swmr.StateError):
        planner.step(ref[0, 1:4], swmr.window(ref, 0, imoro.K), bad)
    a = planner.step(ref[0, 1:4], swmr.window(ref, 0, imoro.K))
    b = fresh.step(ref[0, 1:4], swmr.window(ref, 0, imoro.K))
    assert np.array_equal(a.nu, b.nu) and a.status == b.status


def test_the_step_makes_no_reference_cycles(imoro: Model) -> None:
    """A control loop may turn Python's cyclic collector off (its pauses are the latency
    spikes): the planner's steps must then free everything by reference counting alone."""
    import gc

    ref = swmr.resample(paper_bezier(), imoro.tau)
    nu0 = (ref[1, 1:4] - ref[0, 1:4]) / imoro.tau
    planner = swmr.Planner(imoro, nu0)
    pose = ref[0, 1:4].copy()
    planner.step(pose, swmr.window(ref, 0, imoro.K))  # first call: caches fill once
    gc.collect()
    was = gc.isenabled()
    gc.disable()
    try:
        for k in range(1, 60):
            res = planner.step(
                pose, swmr.window(ref, k, imoro.K), swmr.Measured(angles=planner.angles)
            )
            _ = res.modules
            pose = swmr.integrate(pose, res.nu[0], imoro.tau)
        assert gc.collect() == 0
    finally:
        if was:
            gc.enable()


def test_warm_up_leaves_the_plans_as_they_were(imoro: Model) -> None:
    ref = swmr.resample(paper_bezier(), imoro.tau)
    warmed, fresh = swmr.Planner(imoro), swmr.Planner(imoro)
    warmed.warm_up()
    assert warmed.previous is None and np.all(warmed.nu0 == 0.0)
    pose_a = pose_b = ref[0, 1:4].copy()
    for k in range(15):
        a = warmed.step(pose_a, swmr.window(ref, k, imoro.K))
        b = fresh.step(pose_b, swmr.window(ref, k, imoro.K))
        assert np.array_equal(a.nu, b.nu) and a.status == b.status
        pose_a = swmr.integrate(pose_a, a.nu[0], imoro.tau)
        pose_b = swmr.integrate(pose_b, b.nu[0], imoro.tau)
