"""Planner behaviour a robot sees: start from rest, parked wheels, stopped wheels, budgets."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from swmr_cli.closed_loop import Simulation, simulate
from swmr_cli.kinematics import wheel_velocities
from swmr_cli.model.build import Model, build_model
from swmr_cli.model.config import parse_config
from swmr_cli.planner.stateful import Planner
from swmr_cli.references.samples import paper_bezier, resample
from swmr_cli.status import Outcome, Status

from .conftest import SlowBackend, check_simulation, fake_clock, imoro_variant, patch_planner


def _line(duration: float = 1.0, speed: float = 1.0, heading: float = 0.0) -> np.ndarray:
    t = np.linspace(0.0, duration, round(duration / 0.01) + 1)
    return np.column_stack(
        [t, speed * t * np.cos(heading), speed * t * np.sin(heading), np.zeros_like(t)]
    )


def _no_violation(sim: Simulation, model: Model, speed_max: float = 5.0) -> None:
    assert np.max(np.abs(sim.rates)) <= model.steer_rate
    z = wheel_velocities(sim.nu, model.positions)
    assert np.max(np.hypot(z[..., 0], z[..., 1])) <= speed_max


def _random_layout(
    rng: np.random.Generator, wheels: tuple[int, int], steer: tuple[float, float], **doc: object
) -> Model:
    """A layout of ``rng.integers(*wheels)`` wheels at random positions (within 0.5 m) and a
    steering rate drawn from ``steer`` [rad/s]; ``doc`` adds sections (constraints, planner)."""
    N = int(rng.integers(*wheels))
    robot = {
        "name": "random",
        "wheels": [
            {"name": f"w{i}", "position": list(rng.uniform(-0.5, 0.5, 2))} for i in range(N)
        ],
    }
    limits = {"steer_rate": float(rng.uniform(*steer))}
    return build_model(parse_config({"robot": robot, "limits": limits, **doc}, "t"))


def test_start_from_rest_moves_and_tracks(imoro: Model) -> None:
    sim = simulate(imoro, resample(paper_bezier(), imoro.tau), "rest")
    _no_violation(sim, imoro)
    assert sim.nu[0].tolist() == [0.0, 0.0, 0.0]
    assert np.linalg.norm(sim.nu[1]) > 0.1  # it actually drives off
    err = np.hypot(*(sim.poses[:, :2] - sim.reference[:, :2]).T)
    assert np.mean(err) < 0.05
    # the reference ends at ~2.5 m/s and then holds, so the last poses overshoot a little
    assert err[-1] < 0.15


def test_wheels_parked_in_x_turn_in_place_then_track(imoro: Model) -> None:
    # every wheel points at the chassis centre: no rigid motion fits these angles
    angles = np.arctan2(imoro.positions[:, 1], imoro.positions[:, 0])
    model = imoro.with_settings(initial_angles=angles)
    sim = simulate(model, resample(_line(1.0, 1.0, np.pi / 2), model.tau), "rest")
    _no_violation(sim, model)
    turning = [s == "turn:turning" for s in sim.status]
    assert turning[1]  # first it turns in place
    first_drive = turning.index(False, 1)
    assert np.all(sim.nu[:first_drive] == 0.0)
    assert np.any(sim.rates[1:first_drive] != 0.0)
    err = np.hypot(*(sim.poses[:, :2] - sim.reference[:, :2]).T)
    assert err[-1] < 0.01  # tracking by the end


def test_stopped_wheel_keeps_angle(imoro: Model) -> None:
    planner = Planner(imoro, np.zeros(3), np.full(imoro.N, 0.3))
    ref = np.zeros((imoro.K + 1, 3))  # stay where you are
    res = planner.step(np.zeros(3), ref)
    assert res.status == "rest:idle"
    assert np.all(res.angles == 0.3)
    assert np.all(res.nu == 0.0)


@pytest.mark.parametrize("sideways", [False, True])
def test_rest_default_angles_zero_drives_feasibly(imoro: Model, sideways: bool) -> None:
    heading = np.pi / 2 if sideways else 0.3
    sim = simulate(imoro, resample(_line(0.6, 1.0, heading), imoro.tau), "rest")
    _no_violation(sim, imoro)
    assert np.hypot(*(sim.poses[-1, :2] - sim.reference[-1, :2])) < 0.05


def test_initial_velocity_over_limit_brakes_feasibly() -> None:
    cfg = parse_config(
        {
            "robot": {
                "wheels": [
                    {"name": "a", "position": [0.3, 0.2]},
                    {"name": "b", "position": [-0.3, 0.2]},
                    {"name": "c", "position": [0.0, -0.3]},
                ]
            },
            "limits": {"steer_rate": 10.0},
            "constraints": [{"type": "wheel_speed", "max": 1.0}],
        },
        "test",
    )
    model = build_model(cfg)
    planner = Planner(model, np.array([2.0, 0.0, 0.0]))  # twice the wheel-speed limit
    res = planner.step(np.zeros(3), np.tile([0.05, 0.0, 0.0], (model.K + 1, 1)))
    z = wheel_velocities(res.nu[1:], model.positions)
    assert np.max(np.hypot(z[..., 0], z[..., 1])) <= 1.0
    assert res.status.startswith("brake")


def test_time_budget_is_anytime(imoro: Model, monkeypatch: pytest.MonkeyPatch) -> None:
    # a budget of a few subproblems: the step stops early yet returns a tracking plan
    # (about 6 subproblems reach solver noise, where Algorithm 1 stops on its own: the budget
    # must end the iterations before that). On a fake clock every solve costs 0.4 ms, so the
    # test does not depend on how fast or busy the machine is.
    clock = fake_clock(monkeypatch)
    backend = SlowBackend(clock, cost=0.4e-3, honour=True)
    tight = imoro.with_settings(max_iterations=50, tolerance=0.0, time_budget_ms=1.5)
    sim = simulate(
        tight,
        resample(paper_bezier(), tight.tau),
        "reference",
        make_planner=lambda m, nu0, a: Planner(m, nu0, a, backend=backend),  # type: ignore[arg-type]
    )
    _no_violation(sim, tight)
    used = sim.iterations[1:]
    assert used.max() < 50 and np.median(used) >= 1
    assert any("time_budget" in s for s in sim.status)
    err = np.hypot(*(sim.poses[:, :2] - sim.reference[:, :2]).T)
    assert np.mean(err) < 0.05


def test_a_budget_below_the_floor_warns_brakes_and_waits(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    """1 us is below any machine's floor (the step without a solve): the warm-up warns once,
    the robot (started moving) keeps a feasible command without a solve for 0.1 s, then
    brakes without the solver (``brake:budget_brake``) down to rest, and waits there
    (``rest:time_budget:floor``) instead of coasting on a stale command or driving off.
    On a fake clock that advances 0.1 ms at each reading (and so without the watchdog, which
    would stop a plugin call on a loaded machine's real clock)."""
    from swmr_cli.planner.budget import BudgetWarning, brake_after

    fake_clock(monkeypatch).tick = 1e-4
    tiny = imoro.with_settings(max_iterations=5, time_budget_ms=0.001)
    with pytest.warns(BudgetWarning, match="below this machine's floor"):
        sim = simulate(tiny, resample(paper_bezier(), tiny.tau), "reference")
    _no_violation(sim, tiny)
    statuses = [Status.parse(s) for s in sim.status[1:]]
    assert all(s.unsolved for s in statuses), sim.status
    assert sim.over_budget[1:].all() and not sim.over_budget[0]
    n = brake_after(tiny.tau)
    assert n == 10
    assert not any(s.outcome is Outcome.BUDGET_BRAKE for s in statuses[: n - 1])
    braking = [i for i, s in enumerate(statuses) if s.outcome is Outcome.BUDGET_BRAKE]
    assert braking and braking[0] == n - 1  # the 10th period without a solve brakes
    speed = np.hypot(sim.nu[1:, 0], sim.nu[1:, 1])
    assert np.all(np.diff(speed[n - 1 :]) <= 1e-12)  # never faster again
    assert speed[-1] == 0.0 and np.all(sim.nu[-1] == 0.0)
    tail = statuses[braking[-1] + 1 :]
    assert tail and all(str(s) == "rest:time_budget:floor" for s in tail)


def test_more_iterations_never_cost_more_within_a_step(imoro: Model) -> None:
    samples = resample(paper_bezier(), imoro.tau)
    for it in (1, 2, 5):
        p1 = Planner(imoro.with_settings(max_iterations=it), *_ref_start(imoro, samples))
        res = p1.step(samples[0, 1:], samples[: imoro.K + 1, 1:])
        assert all(b <= a for a, b in zip(res.history, res.history[1:], strict=False))


def _ref_start(model: Model, samples: np.ndarray) -> tuple[np.ndarray, None]:
    d = (samples[1, 1:] - samples[0, 1:]) / model.tau
    return d, None


@pytest.mark.parametrize("seed", range(4))
def test_roll_direction_state_follows_the_commands(seed: int) -> None:
    """Back and forth on random layouts: after every step each moving wheel's roll sign (the
    planner's state for its step-1 half-planes) is the sign of its signed speed, and every
    moving wheel points along its velocity. The run starts rolling backward: the wheels point
    against the first velocity."""
    from swmr_cli.closed_loop import integrate
    from swmr_cli.kinematics import signed_speeds
    from swmr_cli.references.samples import window

    rng = np.random.default_rng(seed)
    N = int(rng.integers(3, 7))
    ang = np.sort(rng.uniform(0.0, 2 * np.pi, N))
    rad = rng.uniform(0.2, 0.6, N)
    wheels = [
        {"name": f"w{i}", "position": [float(r * np.cos(a)), float(r * np.sin(a))]}
        for i, (a, r) in enumerate(zip(ang, rad, strict=True))
    ]
    model = build_model(
        parse_config(
            {
                "robot": {"wheels": wheels},
                "limits": {"steer_rate": 5 * np.pi},
                "planner": {"max_iterations": 2},
                "constraints": [{"type": "wheel_speed", "max": 5.0}],
            },
            "test",
        )
    )
    t = np.arange(0.0, 1.5001, model.tau)
    heading = rng.uniform(-np.pi, np.pi)
    s = 0.4 * np.sin(2 * np.pi * t / 1.5)  # forward, then back through the start, then forward
    ref = np.column_stack([t, s * np.cos(heading), s * np.sin(heading), 0.2 * s])
    nu0 = (ref[1, 1:4] - ref[0, 1:4]) / model.tau
    planner = Planner(model, nu0, np.full(N, heading + np.pi))
    assert np.all(planner.signs == -1.0)
    pose = ref[0, 1:4].copy()
    backward_seen = 0
    for k in range(t.size - 1):
        res = planner.step(pose, window(ref, k, model.K))
        pose = integrate(pose, res.nu[0], model.tau)
        z = wheel_velocities(planner.nu0, model.positions)
        speeds = signed_speeds(z, planner.angles)
        moving = np.hypot(z[:, 0], z[:, 1]) > 1e-6
        assert np.all(np.where(moving, np.sign(speeds) == planner.signs, True)), k
        across = -np.sin(planner.angles) * z[:, 0] + np.cos(planner.angles) * z[:, 1]
        assert np.all(np.abs(across) <= 1e-9 * (1.0 + np.abs(speeds))), k
        backward_seen += int(np.any(moving & (planner.signs < 0)))
    assert backward_seen > 10  # the backward roll is kept, not flipped at once


@pytest.mark.parametrize("reversible", [False, True])
def test_reversal_stops_then_rolls_backward(imoro: Model, tmp_path: Path, reversible: bool) -> None:
    """Back and forth along x: the robot drives back with its wheels at the same angle
    (rolling backward), instead of creeping while it steers them around by pi. With
    directional cones only it stops at each turning point; with reversible wheels it reverses
    the drives without a stop of the whole robot."""
    from dataclasses import replace

    from swmr_cli.kinematics import signed_speeds

    imoro = replace(imoro, reversible=reversible)
    t = np.arange(0.0, 1.5001, imoro.tau)
    s = 0.4 * np.sin(2 * np.pi * t / 1.5)
    ref = np.column_stack([t, s, np.zeros_like(t), np.zeros_like(t)])
    sim = simulate(imoro, ref, "reference")
    _no_violation(sim, imoro)
    stops = sum(st.endswith(":stop") for st in sim.status)
    assert stops >= 2 if not reversible else stops == 0  # one per turning point, or none
    # the wheels never steer (the native solver leaves ~1e-9 m/s of lateral noise, whose
    # heading is a few 1e-9 rad: 1e-6 rad is still no steering a motor could make)
    assert np.max(np.abs(sim.angles)) < 1e-6
    speeds = signed_speeds(wheel_velocities(sim.nu, imoro.positions), sim.angles)
    assert speeds.min() < -1.0 and speeds.max() > 1.0  # they roll both ways
    err = np.hypot(*(sim.poses[:, :2] - sim.reference[:, :2]).T)
    assert err.max() < 0.03
    check_simulation(imoro, sim, tmp_path / "plan.csv")


def test_start_from_rest_respects_constraint_terms(tmp_path: Path) -> None:
    """At rest, the first motion is chosen among those the constraint terms allow: with the
    front-left wheel barred from rolling rearward, a reference straight back does not leave
    the planner turning its (already aligned) wheels in place forever."""
    model = imoro_variant(
        [
            {"type": "wheel_speed", "max": 5.0},
            {"type": "velocity_direction", "wheel": "fl", "beta": [1.0, 0.0]},
        ]
    )
    t = np.arange(0.0, 1.0001, model.tau)
    ref = np.column_stack([t, -0.5 * t, np.zeros_like(t), np.zeros_like(t)])
    sim = simulate(model, ref, "rest")
    _no_violation(sim, model)
    turning = [k for k, st in enumerate(sim.status) if st.startswith("turn:")]
    # no idle turns: every turning period steers some wheel at a real fraction of the limit
    assert all(np.abs(sim.rates[k]).max() > 1e-3 * model.steer_rate for k in turning)
    assert len(turning) < 30
    assert sim.poses[:, 0].min() < -0.2  # it does go back
    check_simulation(model, sim, tmp_path / "plan.csv")


@pytest.mark.parametrize(("q", "r"), [(1e-6, 0.3), (1e-4, 0.3), (30.0, 0.3), (1e4, 1e4)])
def test_start_from_rest_does_not_depend_on_the_cost_scale(q: float, r: float) -> None:
    """The small problems at rest are scaled by the cost of standing still: with tiny or huge
    weights the robot still drives off toward a reference 0.5 m ahead (slowly when tracking
    weighs little against the increments: that is the cost's own optimum)."""
    model = imoro_variant(cost={"type": "tracking", "q": [q] * 3, "r": [r] * 3})
    planner = Planner(model)
    ref = np.tile([0.5, 0.0, 0.0], (model.K + 1, 1))
    statuses = [planner.step(np.zeros(3), ref).status for _ in range(3)]
    assert statuses[0].startswith("rest:"), statuses  # it drove off at once
    assert all(st.startswith("warm:") for st in statuses[1:]), statuses
    assert planner.nu0[0] > 0.0 and abs(planner.nu0[1]) < 1e-9 * planner.nu0[0]


def test_drive_off_profile_is_the_best_profile_and_feasible() -> None:
    """From rest the first iterate is the profile alpha_k * drive of least g: on random layouts
    and references ahead (first-order prediction, where g is quadratic in alpha) it passes the
    exact check, every alpha_k >= 0, and no random non-negative profile along the same drive,
    nor the drive held, has a lower g."""
    from swmr_cli.planner.feasibility import is_feasible
    from swmr_cli.planner.starts.held import held_qp
    from swmr_cli.planner.starts.period import Period
    from swmr_cli.planner.starts.rest import drive_profile
    from swmr_cli.program.iteration import cost_value, decision_vector
    from swmr_cli.program.step import StepData, build_step
    from swmr_cli.program.structure import horizon_for

    rng = np.random.default_rng(12)
    found = 0
    for _ in range(40):
        model = _random_layout(
            rng,
            (3, 7),
            (3.0, 20.0),
            planner={"prediction": "first_order"},
            constraints=[{"type": "wheel_speed", "max": 3.0}],
        )
        N = model.N
        goal = np.array([*rng.uniform(-0.05, 0.05, 2), rng.uniform(-0.2, 0.2)])  # m, m, rad
        ref = np.linspace(0.0, 1.0, model.K + 1)[:, None] * goal
        planner = Planner(model)
        h = horizon_for(model, planner.nu0, np.zeros(3), ref)
        step = build_step(model, planner._structure, h, planner._state.directions(None))
        f = step.cost_map @ step.x_stop + step.cost_c
        qp = held_qp(planner._structure, step, float(step.cost_w @ (f * f)), f)
        drive = qp.free  # the best held velocity; the wheels stand along it
        z = (drive @ model.wheel_map).reshape(N, 2)
        planner = Planner(model, np.zeros(3), np.arctan2(z[:, 1], z[:, 0]))
        state = planner._state
        directions = state.directions(state.wheels(drive))
        step = build_step(model, planner._structure, h, directions)
        p = Period(model, planner._structure, h, state, np.zeros(3), ref, None, planner.backend)
        plan = drive_profile(p, step, directions, drive, f)
        if plan is None:
            continue
        found += 1
        assert is_feasible(model, step, directions, plan)
        alpha = plan @ drive / (drive @ drive)
        np.testing.assert_allclose(plan, alpha[:, None] * drive, rtol=0, atol=1e-12)
        assert np.all(alpha >= 0.0)

        def g(nu: np.ndarray, step: StepData = step, model: Model = model) -> float:
            return cost_value(step, decision_vector(model, step, nu))

        best = g(plan)
        assert best <= g(np.repeat(drive[None], model.K, 0)) * (1 + 1e-12) + 1e-15
        for _ in range(20):
            other = rng.uniform(0.0, 2.0, model.K)[:, None] * drive
            assert best <= g(other) * (1 + 1e-12) + 1e-15
    assert found >= 20


def test_drive_off_along_a_line_starts_at_algorithm_1s_answer() -> None:
    """A straight reference ahead of wheels aligned with it: the best plan is a profile along
    the line, so the drive-off's first iterate is already Algorithm 1's answer and a planner
    allowed 3 iterations converges after its first (it used to need all 3)."""
    model = imoro_variant().with_settings(max_iterations=3, prediction="first_order")
    planner = Planner(model)
    t = np.arange(model.K + 1) * model.tau
    ref = np.column_stack([0.4 * t / t[-1] * 0.2, 0 * t, 0 * t])
    trace: list[object] = []
    res = planner.step(np.zeros(3), ref, trace=trace)  # type: ignore[arg-type]
    assert res.status.startswith("rest:"), res.status
    assert res.iterations == 1, res.status
    first = trace[0].nu_hat  # type: ignore[attr-defined]
    np.testing.assert_allclose(res.nu[1:], first, rtol=0, atol=1e-6)
    assert np.all(np.diff(first[:, 0]) >= -1e-9) and first[0, 0] < first[-1, 0]  # a ramp


def test_a_period_checks_the_point_beyond_instead_of_the_answer() -> None:
    """The step extension is tried before the solver's answer is checked, and a point beyond
    that passes stands on its own: over the paper scenario (1 iteration) the exact checks
    number under 2.6 a period (the warm start, then one), where checking the answer first
    took 3.3; every plan still passes the check."""
    from swmr_cli.planner import feasibility

    model = imoro_variant().with_settings(max_iterations=1, prediction="first_order")
    ref = resample(paper_bezier(), model.tau)
    calls = [0]
    real = feasibility.is_feasible

    def counted(*args: object) -> bool:
        calls[0] += 1
        return real(*args)  # type: ignore[arg-type]

    mp = pytest.MonkeyPatch()
    patch_planner(mp, "is_feasible", counted)
    try:
        sim = simulate(model, ref, "reference")
    finally:
        mp.undo()
    periods = ref.shape[0] - 1
    warm = sum(s.startswith("warm:") for s in sim.status[1:])
    assert warm >= periods - 2
    assert calls[0] <= 2.6 * periods, calls[0] / periods
    assert calls[0] >= 2 * warm  # the warm start's check and at least one after each solve


def test_the_check_estimate_leaves_out_the_extensions_tries(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """``SubproblemSolver.check_s`` (what a deadline keeps back for one exact check) learns
    from the checks themselves: extension tries that take 5 ms each and find nothing do not
    enter it. On a fake clock: a check costs 0.1 ms of it, an extension's tries 5 ms."""
    import swmr_cli.planner.feasibility
    from swmr_cli.planner import extension

    clock = fake_clock(monkeypatch)
    model = imoro_variant().with_settings(max_iterations=1, prediction="first_order")
    ref = resample(paper_bezier(), model.tau)
    real, check = extension._extended, swmr_cli.planner.feasibility.is_feasible

    def slow(*args: object, **kwargs: object) -> None:
        real(*args, **kwargs)  # type: ignore[arg-type]
        clock.now += 5e-3
        return None

    def timed_check(*args: object) -> bool:
        clock.now += 1e-4
        return check(*args)  # type: ignore[arg-type]

    patch_planner(monkeypatch, "_extended", slow)
    patch_planner(monkeypatch, "is_feasible", timed_check)
    planner = Planner(model, (ref[1, 1:4] - ref[0, 1:4]) / model.tau)
    pose = ref[0, 1:4].copy()
    from swmr_cli.closed_loop import integrate
    from swmr_cli.references.samples import window

    for k in range(12):
        res = planner.step(pose, window(ref, k, model.K))
        pose = integrate(pose, res.nu[0], model.tau)
    assert 0.5e-4 < planner._solver.check_s < 1e-3


def test_a_stop_reports_its_own_cost(imoro: Model) -> None:
    """A period that stops reports the stop's g, also as the last entry of its history."""
    t = np.arange(0.0, 1.5001, imoro.tau)
    s = 0.4 * np.sin(2 * np.pi * t / 1.5)
    ref = np.column_stack([t, s, np.zeros_like(t), np.zeros_like(t)])
    from swmr_cli.closed_loop import integrate
    from swmr_cli.references.samples import window

    planner = Planner(imoro, (ref[1, 1:4] - ref[0, 1:4]) / imoro.tau)
    pose = ref[0, 1:4].copy()
    stops = 0
    for k in range(t.size - 1):
        res = planner.step(pose, window(ref, k, imoro.K))
        pose = integrate(pose, res.nu[0], imoro.tau)
        assert res.cost == res.history[-1] or not res.history
        if res.status.endswith(":stop"):
            stops += 1
            assert np.all(res.nu[1:] == 0.0)
            assert res.cost < res.history[-2]  # it beat Algorithm 1's plan
    assert stops >= 2


@pytest.mark.parametrize(
    ("pose", "reference"),
    [
        (np.array([0.0, 0.0, np.inf]), np.zeros((7, 3))),
        (np.array([0.0, np.nan, 0.0]), np.zeros((7, 3))),
        (np.zeros(3), np.full((7, 3), np.nan)),
        (np.zeros(2), np.zeros((7, 3))),
        (np.zeros(3), np.zeros((6, 3))),
    ],
)
def test_step_refuses_unusable_state(imoro: Model, pose: np.ndarray, reference: np.ndarray) -> None:
    from swmr_cli.errors import StateError

    planner = Planner(imoro, np.array([0.5, 0.0, 0.0]))
    with pytest.raises(StateError):
        planner.step(pose, reference)


def test_results_and_traces_do_not_alias_the_planner_state(imoro: Model) -> None:
    from swmr_cli.references.samples import window

    planner = Planner(imoro, np.array([0.5, 0.0, 0.0]))
    ref = resample(paper_bezier(), imoro.tau)
    trace: list = []
    res = planner.step(ref[0, 1:4], window(ref, 0, imoro.K), trace=trace)
    nu0 = planner.nu0.copy()
    trace[-1].nu_next[:] += 1.0  # a caller scribbling on the trace
    trace[-1].nu_hat[:] += 1.0
    res.nu[:] += 1.0  # ... or on the result's velocities
    assert np.array_equal(planner.nu0, nu0)
    with pytest.raises(ValueError):
        res.angles[0] = 1.0  # the angles are the planner's state: read-only


def test_plan_map_is_complete_on_a_basis(imoro: Model) -> None:
    """The small problems' plans x0 + T theta equal the exact completion of sum theta_j B_j."""
    from swmr_cli.planner.starts.held import hold_basis, plan_map
    from swmr_cli.program.iteration import decision_vector
    from swmr_cli.program.step import build_step
    from swmr_cli.program.structure import horizon_for
    from swmr_cli.references.samples import window

    imoro = imoro.with_settings(prediction="first_order")  # complete() is affine with eq. (19)
    ref = resample(paper_bezier(), imoro.tau)
    planner = Planner(imoro, np.array([0.7, -0.2, 1.1]))
    planner.step(ref[0, 1:4], window(ref, 0, imoro.K))
    h = horizon_for(imoro, planner.nu0, np.array([0.1, 0.2, 0.7]), window(ref, 3, imoro.K))
    step = build_step(imoro, planner._structure, h, planner._state.directions(None))
    rng = np.random.default_rng(1)
    for prediction in ("first_order", "exact"):  # the stopped plan, kept by the step data
        for plant in ("euler", "exact"):
            m = imoro.with_settings(prediction=prediction, plant=plant)
            hm = horizon_for(m, planner.nu0, h.pose0, h.reference)
            st = build_step(m, planner._structure, hm, planner._state.directions(None))
            still = decision_vector(m, st, np.zeros((m.K, 3)))
            np.testing.assert_allclose(st.x_stop, still, rtol=0, atol=1e-15)
    for basis in (hold_basis(imoro.K), rng.normal(size=(4, imoro.K, 3))):
        x0, T = plan_map(step, basis)
        theta = rng.normal(size=basis.shape[0])
        exact = decision_vector(imoro, step, np.tensordot(theta, basis, 1))
        assert np.allclose(x0 + T @ theta, exact, rtol=0.0, atol=1e-12)


@pytest.mark.parametrize("layout", ["imoro", "rover6", "tri", "octo8"])
def test_held_qp_is_the_cost_of_holding_a_velocity(layout: str) -> None:
    """The held QP (its F from the structure's held-velocity maps) is g along plans holding
    one velocity: g(held nu) = g_rest (1 - gain(nu)) for random nu with the first-order
    prediction (where g is quadratic in nu; the ridge aside), and its T is plan_map's."""
    from swmr_cli import load_layout
    from swmr_cli.planner.starts.held import held_qp, hold_basis, plan_map
    from swmr_cli.program.iteration import cost_value, decision_vector
    from swmr_cli.program.step import build_step
    from swmr_cli.program.structure import horizon_for
    from swmr_cli.references.samples import window

    model = load_layout(Path(__file__).resolve().parents[1] / "layouts" / f"{layout}.toml")
    model = model.with_settings(prediction="first_order")
    ref = resample(paper_bezier(), model.tau)
    planner = Planner(model)
    rng = np.random.default_rng(4)
    for k in (0, 17, 40):
        pose = ref[k, 1:4] + rng.normal(scale=0.05, size=3)
        h = horizon_for(model, planner.nu0, pose, window(ref, k, model.K))
        step = build_step(model, planner._structure, h, planner._state.directions(None))
        g_rest = cost_value(step, step.x_stop)
        qp = held_qp(planner._structure, step, g_rest)
        np.testing.assert_allclose(qp.T, plan_map(step, hold_basis(model.K))[1], atol=1e-15)
        for _ in range(5):
            nu = rng.normal(size=3)
            g = cost_value(step, decision_vector(model, step, np.tile(nu, (model.K, 1))))
            ridge = 0.5e-6 * float(nu @ nu)
            assert g == pytest.approx(g_rest * (1.0 - qp.gain(nu) - ridge), rel=1e-10)


@pytest.mark.parametrize("layout", ["rover6", "asym4", "octo8"])
def test_small_problems_drop_repeats_not_solutions(layout: str) -> None:
    """A held velocity meets the same limit at every step: the small problems keep each row
    once, and their optimum is the one of the problem with every repeat."""
    from swmr_cli import load_layout
    from swmr_cli.backends import SolverOptions, default_backend, solve_once
    from swmr_cli.planner.starts.held import hold_basis, plan_map
    from swmr_cli.program.small import small_program_data
    from swmr_cli.program.step import build_step
    from swmr_cli.program.structure import horizon_for
    from swmr_cli.references.samples import window

    model = load_layout(Path(__file__).resolve().parents[1] / "layouts" / f"{layout}.toml")
    ref = resample(paper_bezier(), model.tau)
    planner = Planner(model, np.array([0.2, 0.1, 0.3]))
    h = horizon_for(model, planner.nu0, ref[3, 1:4], window(ref, 3, model.K))
    step = build_step(model, planner._structure, h, planner._state.directions(None))
    x0, T = plan_map(step, hold_basis(model.K))
    rng = np.random.default_rng(0)
    P = np.eye(3) + 0.1 * np.ones((3, 3))
    q = rng.normal(size=3) * 5
    small = small_program_data(planner._structure, step, x0, T, P, q, [], 1e-7)
    full = small_program_data(planner._structure, step, x0, T, P, q, [], 1e-7, dedupe=False)
    assert small.m * 2 <= full.m  # at least half the rows were repeats
    a = solve_once(default_backend(), small, SolverOptions())
    b = solve_once(default_backend(), full, SolverOptions())
    assert a.x is not None and b.x is not None
    np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-5)  # at the solver's tolerance

    def value(x: np.ndarray) -> float:
        return float(0.5 * x @ P @ x + q @ x)

    assert value(a.x) == pytest.approx(value(b.x), rel=1e-7, abs=1e-9)


@pytest.mark.parametrize(
    "wheels",
    [
        # imoro plus a fifth wheel at the centre of rotation
        [(0.3275, 0.1675), (-0.3275, 0.1675), (0.3275, -0.1675), (-0.3275, -0.1675), (0, 0)],
        [(0.4, 0.0), (0.0, 0.0), (-0.4, 0.0)],  # three colinear wheels
    ],
)
def test_a_wheel_at_the_centre_of_rotation_is_a_stopped_wheel(
    imoro: Model, wheels: list[tuple[float, float]], tmp_path: Path
) -> None:
    """Spinning in place, a wheel at the centre gets only solver noise (about 1e-13 m/s); its
    cone products (about -1e-27) must not reject every answer: the robot follows the
    reference's stop as the four-wheel robot does, not nine periods late."""
    t = np.arange(0.0, 2.6001, imoro.tau)
    ref = np.column_stack([t, 0 * t, 0 * t, np.where(t < 2.0, 2.0 * t, 4.0)])
    base = simulate(imoro, ref, "reference")
    data = {
        "robot": {
            "name": "centre",
            "wheels": [
                {"name": f"w{i}", "position": [float(x), float(y)]}
                for i, (x, y) in enumerate(wheels)
            ],
            "reversible": imoro.reversible,  # the same cones as the robot it is compared with
        },
        "limits": {"steer_rate": imoro.steer_rate},
        "planner": {"tau": imoro.tau, "horizon": imoro.K, "max_iterations": 3},
        "cost": {"type": "tracking", "q": [30.0, 30.0, 1.0], "r": [0.3, 0.3, 0.3]},
        "constraints": [{"type": "wheel_speed", "max": 5.0}],
    }
    model = build_model(parse_config(data, "<centre>"))
    sim = simulate(model, ref, "reference")
    assert not [s for s in sim.status if s.endswith(":kept:infeasible")]
    np.testing.assert_allclose(sim.nu[:, 2], base.nu[:, 2], rtol=0, atol=1e-3)
    check_simulation(model, sim, tmp_path / "plan.csv")


@pytest.mark.parametrize("trials", [60, pytest.param(600, marks=pytest.mark.slow)])
def test_wedge_qp_is_the_conic_solvers_optimum(trials: int) -> None:
    """The held velocity within the wedge (every wheel within delta/2 of its heading) is solved
    without a solver by enumerating the cone's faces; on random wedges of random layouts and
    random positive definite costs its optimum is Clarabel's on the same QP (the free minimiser
    inside the wedge, on one face, on an edge, or the apex)."""
    import scipy.sparse as sp

    from swmr_cli.backends import (
        ConeKind,
        ConeSpec,
        ConicProgram,
        SolverOptions,
        SolveStatus,
        default_backend,
        solve_once,
    )
    from swmr_cli.planner.starts.wedge import wedge, wedge_qp

    rng = np.random.default_rng(11)
    kinds = set()
    unsolved = 0
    for trial in range(trials):
        model = _random_layout(
            rng, (2, 9), (1.0, 20.0), constraints=[{"type": "wheel_speed", "max": 5.0}]
        )
        N = model.N
        angles = rng.uniform(-np.pi, np.pi, N)
        inside = rng.normal(size=3)
        if trial % 3 == 0:  # aligned wheels: a wedge with a wide face
            angles[:] = angles[0]
        elif trial % 3 == 1:  # wheels along a motion, so that the wedge has an interior
            z = (inside @ model.wheel_map).reshape(N, 2)
            angles = np.arctan2(z[:, 1], z[:, 0])
        G = wedge(model, np.column_stack([np.cos(angles), np.sin(angles)]))
        L = rng.normal(size=(3, 3))
        P = L @ L.T + 0.1 * np.eye(3)
        q = rng.normal(size=3) * 10.0 ** rng.uniform(-2, 2)
        if trial % 6 == 1:  # the free minimiser inside the wedge
            q = -P @ inside
        elif trial % 6 == 3:  # as held_qp builds it for a cost blind to one velocity: the
            F = rng.normal(size=(5, 3)) @ np.diag([1.0, 1.0, 0.0])  # ridge alone weighs it
            F = F @ np.linalg.qr(rng.normal(size=(3, 3)))[0]
            P = F.T @ F + 1e-6 * np.eye(3)
            q = F.T @ rng.normal(size=5)
        x = wedge_qp(P, q, G)
        assert x is not None
        scale = np.hypot.reduce(G, axis=1) * max(1.0, float(np.linalg.norm(x)))
        assert np.all(G @ x >= -1e-9 * scale)
        program = ConicProgram(
            sp.csc_matrix(np.triu(P)),
            q,
            sp.csc_matrix(-G),
            np.zeros(G.shape[0]),
            (ConeSpec(ConeKind.NONNEG, G.shape[0]),),
        )
        ref = solve_once(default_backend(), program, SolverOptions(tolerance=1e-10))
        if ref.status is not SolveStatus.SOLVED or ref.x is None:
            unsolved += 1  # the oracle's own failure (an ill-conditioned P): nothing to compare
            continue

        def value(v: np.ndarray, P: np.ndarray = P, q: np.ndarray = q) -> float:
            return float(0.5 * v @ P @ v + q @ v)

        # the same optimum (where P weighs a direction little the minimiser itself is barely
        # determined, so the values are compared, and x was checked feasible above)
        assert value(x) == pytest.approx(value(ref.x), rel=1e-7, abs=1e-7), trial
        rank = np.linalg.matrix_rank(G[np.abs(G @ x) <= 1e-9 * scale], tol=1e-6)
        kinds.add(3 if np.linalg.norm(x) <= 1e-12 else int(rank))
    assert kinds == {0, 1, 2, 3}  # inside, on a face, on an edge, at the apex: all were met
    assert unsolved <= trials // 20


@pytest.mark.parametrize("trials", [60, pytest.param(300, marks=pytest.mark.slow)])
def test_wedge_rows_hold_exactly_the_velocities_within_half_delta(trials: int) -> None:
    """G nu >= 0 (strategies.wedge) iff every wheel's velocity H_n nu lies within delta/2 of
    its heading d_n, on random layouts, headings and velocities (angles from atan2)."""
    from swmr_cli.planner.starts.wedge import wedge

    rng = np.random.default_rng(5)
    seen = {True: 0, False: 0}
    for _ in range(trials):
        model = _random_layout(rng, (2, 9), (1.0, 60.0))
        N = model.N
        nu = rng.normal(size=3)
        z = (nu @ model.wheel_map).reshape(N, 2)
        # headings near the wheels' velocities, so that both answers are common
        angles = np.arctan2(z[:, 1], z[:, 0]) + rng.normal(scale=0.6 * model.delta, size=N)
        G = wedge(model, np.column_stack([np.cos(angles), np.sin(angles)]))
        off = np.abs(np.angle(np.exp(1j * (np.arctan2(z[:, 1], z[:, 0]) - angles))))
        margin = np.abs(off - 0.5 * model.delta).min()
        if margin < 1e-9:  # on the boundary: rounding may answer either way
            continue
        inside = bool(np.all(off < 0.5 * model.delta))
        assert bool(np.all(G @ nu >= 0.0)) == inside
        seen[inside] += 1
    assert min(seen.values()) >= trials // 10


def test_held_qp_solve_is_numpys_on_positive_definite_and_nan_otherwise() -> None:
    """The 3 x 3 Cholesky solve of the held QP's free minimiser: backward stable on random
    symmetric positive definite matrices over eight orders of magnitude (a relative residual
    at rounding; numpy's answer where P is well conditioned), numpy's LU where the Cholesky
    meets a pivot <= 0, NaN for a singular or non-finite matrix (never an exception)."""
    from swmr_cli.planner.starts.held import _spd_solve3

    rng = np.random.default_rng(8)
    for _ in range(500):
        F = rng.normal(size=(5, 3)) * 10.0 ** rng.uniform(-4, 4, size=3)
        P = F.T @ F + 1e-6 * np.eye(3)
        r = rng.normal(size=3)
        x = _spd_solve3(P, r)
        residual = np.linalg.norm(P @ x - r)
        assert residual <= 1e-14 * (np.linalg.norm(P) * np.linalg.norm(x) + np.linalg.norm(r))
        if np.linalg.cond(P) < 1e8:  # well posed: the same answer as numpy's
            assert np.allclose(x, np.linalg.solve(P, r), rtol=1e-6, atol=0.0)
    assert np.isnan(_spd_solve3(np.full((3, 3), np.nan), np.ones(3))).all()
    assert np.isnan(_spd_solve3(np.diag([np.inf, 1.0, 1.0]), np.ones(3))).all()
    assert np.isnan(_spd_solve3(np.zeros((3, 3)), np.ones(3))).all()  # singular
    # a pivot <= 0 (indefinite here; a ridge lost in rounding does the same): numpy's LU answers
    P, r = np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.5], [0.0, 0.5, 3.0]]), np.array([1.0, -2.0, 0.5])
    np.testing.assert_allclose(_spd_solve3(P, r), np.linalg.solve(P, r), rtol=1e-12)
