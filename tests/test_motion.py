"""The exact SE(2) motion: the exponential against WPILib, the exact prediction's descent on random
layouts, keep-outs on the executed path, and how plans, headers and swmr check name the plant."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from swmr_cli import motion
from swmr_cli.audit.checks import audit
from swmr_cli.audit.formulas import euler_poses, exact_poses
from swmr_cli.audit.planfile import load_plan
from swmr_cli.bench.measures import plan_data
from swmr_cli.closed_loop import simulate, start_state
from swmr_cli.expressions import Horizon, nonneg
from swmr_cli.model.build import Model
from swmr_cli.planner.stateful import Planner
from swmr_cli.program.iteration import decision_vector, relinearise
from swmr_cli.program.step import build_step
from swmr_cli.program.structure import build_structure, horizon_for
from swmr_cli.references.generators import line
from swmr_cli.references.samples import resample, window
from swmr_cli.terms import ConstraintTerm, Evaluation, Trajectory
from tests.conftest import LAYOUT, REF, run_cli
from tests.test_theorems import Q_W, R_W, TAU, K, make_case, make_model


def wpilib_step(pose: np.ndarray, nu: np.ndarray, tau: float) -> np.ndarray:
    """WPILib's Pose2d.exp of the twist held for tau (the oracle; needs the interop extra,
    imported here so that the other tests of this file run without it)."""
    geometry = pytest.importorskip(
        "wpimath.geometry", reason='WPILib is the oracle: pip install -e ".[interop]"'
    )
    Pose2d, Rotation2d, Twist2d = geometry.Pose2d, geometry.Rotation2d, geometry.Twist2d
    p = Pose2d(pose[0], pose[1], Rotation2d(pose[2])).exp(
        Twist2d(nu[0] * tau, nu[1] * tau, nu[2] * tau)
    )
    return np.array([p.X(), p.Y(), pose[2] + nu[2] * tau])


def se2_step(pose: np.ndarray, nu: np.ndarray, tau: float) -> np.ndarray:
    """The SE(2) exponential of the twist held for tau, in closed form (the tests' own oracle,
    held to WPILib's in test_exponential_matches_wpilib)."""
    x, y, psi = pose
    vx, vy, om = nu
    th = om * tau
    if abs(th) < 1e-9:
        a, b = 1.0 - th * th / 6.0, th / 2.0
    else:
        a, b = math.sin(th) / th, (1.0 - math.cos(th)) / th
    dx, dy = tau * (a * vx - b * vy), tau * (b * vx + a * vy)
    c, s = math.cos(psi), math.sin(psi)
    return np.array([x + c * dx - s * dy, y + s * dx + c * dy, psi + th])


# -- the exponential ------------------------------------------------------------------------
def test_exponential_matches_wpilib() -> None:
    rng = np.random.default_rng(0)
    for _ in range(500):
        pose = rng.normal(size=3) * np.array([2.0, 2.0, 3.0])
        tau = rng.uniform(0.002, 0.1)
        # turns of 1e-3..1.5 rad per period (WPILib's closed form loses digits below that)
        turn = 10 ** rng.uniform(-3, math.log10(1.5)) * rng.choice([-1.0, 1.0])
        nu = np.r_[rng.uniform(-3, 3, 2), turn / tau]
        mine = motion.integrate(pose, nu, tau, "exact")
        oracle = wpilib_step(pose, nu, tau)
        np.testing.assert_allclose(mine, oracle, rtol=0, atol=1e-12)
        np.testing.assert_allclose(se2_step(pose, nu, tau), oracle, rtol=0, atol=1e-12)
        # the batched forms agree with the single step
        np.testing.assert_allclose(
            motion.moves(np.array([pose[2]]), nu[None], tau, "exact")[0], mine - pose, atol=1e-15
        )


def test_exponential_is_euler_without_turning_and_differs_by_the_skew() -> None:
    pose, nu, tau = np.array([0.3, -0.2, 0.7]), np.array([1.5, 0.0, 0.0]), 0.01
    ahead = np.array([0.015 * math.cos(0.7), 0.015 * math.sin(0.7), 0.0])
    assert np.array_equal(motion.integrate(pose, nu, tau, "exact"), pose + ahead)
    # translating at 1.5 m/s while spinning at 6 rad/s: the arc's chord leans by half the
    # turn, 0.03 rad, so the Euler step drifts sideways by about 1.5 * 0.01 * 0.03 m
    spin = np.array([1.5, 0.0, 6.0])
    drift = motion.integrate(pose, spin, tau, "exact") - motion.integrate(pose, spin, tau, "euler")
    assert np.hypot(drift[0], drift[1]) == pytest.approx(1.5 * tau * 0.03, rel=1e-3)


def test_arc_series_meets_the_closed_form() -> None:
    # either side of the switch to the series, and against the closed form far from 0
    t = np.array([-0.7, -0.5000001, -0.4999999, -0.2, 1e-6, 0.0, 0.3, 0.4999999, 0.5000001, 2.0])
    a, b = motion.arc(t)
    safe = np.where(t == 0, 1.0, t)
    np.testing.assert_allclose(a, np.where(t == 0, 1.0, np.sin(safe) / safe), atol=1e-15)
    np.testing.assert_allclose(b, np.where(t == 0, 0.0, (1 - np.cos(safe)) / safe), atol=1e-10)
    da, db = motion.arc_slope(t)
    h = 1e-6
    fd = [(np.asarray(x1) - np.asarray(x0)) / (2 * h) for x1, x0 in zip(
        motion.arc(t + h), motion.arc(t - h), strict=True)]  # fmt: skip
    np.testing.assert_allclose(da, fd[0], atol=1e-8)
    np.testing.assert_allclose(db, fd[1], atol=1e-8)


@pytest.mark.parametrize("plant", ["exact", "euler"])
def test_linearised_moves_are_the_derivatives(plant: str) -> None:
    rng = np.random.default_rng(1)
    headings = rng.uniform(-3, 3, 5)
    nus = np.column_stack([rng.uniform(-2, 2, (5, 2)), rng.uniform(-30, 30, 5)])
    F, J_v, J_om, J_psi = motion.linearised_moves(headings, nus, TAU, plant)
    np.testing.assert_allclose(F, motion.moves(headings, nus, TAU, plant)[:, :2], atol=1e-15)
    h = 1e-6
    for j, J in ((0, J_v[:, :, 0]), (1, J_v[:, :, 1]), (2, J_om)):
        d = np.zeros(3)
        d[j] = h
        up = motion.moves(headings, nus + d, TAU, plant)[:, :2]
        down = motion.moves(headings, nus - d, TAU, plant)[:, :2]
        np.testing.assert_allclose(J, (up - down) / (2 * h), atol=1e-9)
    up = motion.moves(headings + h, nus, TAU, plant)[:, :2]
    down = motion.moves(headings - h, nus, TAU, plant)[:, :2]
    np.testing.assert_allclose(J_psi, (up - down) / (2 * h), atol=1e-9)


@pytest.mark.parametrize("plant", ["exact", "euler"])
def test_small_horizon_kernels_agree_with_the_array_path(
    plant: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Up to motion.SMALL periods the roll-out and the linearisation loop on Python floats; the
    numpy path (longer horizons) gives the same numbers, with turn rates of 0, near the arc
    slope's series switch, and large."""
    rng = np.random.default_rng(2)
    for trial in range(200):
        L = int(rng.integers(1, motion.SMALL + 1))
        nus = np.column_stack([rng.uniform(-3, 3, (L, 2)), rng.uniform(-30, 30, L)])
        if trial % 4 == 1:
            nus[:, 2] = 0.0
        elif trial % 4 == 2:
            nus[:, 2] *= 0.5 * motion._SLOPE_SERIES / 30 / TAU * rng.uniform(0.5, 1.5, L)
        pose0 = rng.uniform(-3, 3, 3)
        headings = rng.uniform(-3, 3, L)
        small = (
            motion.rollout(pose0, nus, TAU, plant),
            motion.linearised_moves(headings, nus, TAU, plant),
        )
        with monkeypatch.context() as mp:
            mp.setattr(motion, "SMALL", 0)
            large = (
                motion.rollout(pose0, nus, TAU, plant),
                motion.linearised_moves(headings, nus, TAU, plant),
            )
        np.testing.assert_allclose(small[0], large[0], rtol=0, atol=1e-13)
        for a, b in zip(small[1], large[1], strict=True):
            assert a.shape == b.shape
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)


def test_an_overflow_in_the_short_horizon_kernels_is_nan_not_an_exception() -> None:
    """Python's math raises where numpy gives NaN; a candidate whose velocities overflow must
    be rejected by its NaN cost, not end the step with a traceback."""
    nus = np.array([[0.0, 0.0, 1e308], [0.0, 0.0, 1e308], [0.0, 0.0, 0.0]])
    for plant in ("exact", "euler"):
        with np.errstate(all="ignore"):
            assert not np.isfinite(motion.rollout(np.zeros(3), nus, 0.1, plant)).all()
            parts = motion.linearised_moves(np.array([np.inf, 0.0, 0.0]), nus, 0.1, plant)
        assert not all(np.isfinite(p).all() for p in parts)
    assert all(math.isnan(v) for v in motion._arc1(math.inf))


# -- the exact prediction: a convex subproblem per iterate, and descent -----------------------
def own_exact_cost(nu0: np.ndarray, nu: np.ndarray, pose0: np.ndarray, ref: np.ndarray) -> float:
    """g of eq. (18) with the poses of the SE(2) exponential along the plan's own headings."""
    nus = np.vstack([nu0, nu])
    u = np.diff(nus, axis=0)
    pose, total = pose0.copy(), 0.0
    for k in range(1, nus.shape[0]):
        pose = se2_step(pose, nus[k - 1], TAU)
        e = pose - ref[k]
        total += float(e @ (Q_W * e) + u[k - 1] @ (R_W * u[k - 1]))
    return total


EXACT_CASES = [(0, False), (1, True), (3, True), (4, False), (6, True), (9, False), (11, True)]


def _spun(seed: int, tight: bool) -> tuple[np.ndarray, ...]:
    """make_case's start with a reference that also spins fast (so the heading matters)."""
    pos, nu0, pose0, _ref, vmax = make_case(seed, tight)
    rng = np.random.default_rng(100 + seed)
    nu_ref = np.r_[nu0[:2] * rng.uniform(0.8, 1.4), nu0[2] + rng.uniform(-25, 25)]
    ref = [pose0]
    for _ in range(K):
        ref.append(se2_step(ref[-1], nu_ref, TAU))
    return pos, nu0, pose0, np.array(ref), vmax


@pytest.mark.parametrize(("seed", "tight"), EXACT_CASES)
def test_exact_prediction_descends_on_the_exact_cost(seed: int, tight: bool) -> None:
    pos, nu0, pose0, ref, vmax = _spun(seed, tight)
    m = make_model(pos, vmax, max_iterations=30, tolerance=1e-9, prediction="exact")
    assert m.prediction == "exact"
    trace: list = []
    res = Planner(m, nu0).step(pose0, ref, trace=trace)
    h = np.asarray(res.history)
    assert h.size >= 3 and np.all(np.diff(h) <= 0.0), np.diff(h)
    assert h[-1] < h[0]
    # the cost minimised is the exact one (independent oracle), from the hold start to the end
    assert h[0] == pytest.approx(own_exact_cost(nu0, np.tile(nu0, (K, 1)), pose0, ref), rel=1e-9)
    assert res.cost == pytest.approx(own_exact_cost(nu0, res.nu[1:], pose0, ref), rel=1e-9)
    for rec in trace:
        assert rec.cost_next <= rec.cost_hat
        assert rec.cost_hat == pytest.approx(
            own_exact_cost(nu0, rec.nu_hat, pose0, ref), rel=1e-9, abs=1e-14
        )


@pytest.mark.parametrize(("seed", "tight"), EXACT_CASES[:3])
def test_exact_prediction_beats_first_order_on_the_exact_cost(seed: int, tight: bool) -> None:
    pos, nu0, pose0, ref, vmax = _spun(seed, tight)
    got = {}
    for pred in ("exact", "first_order"):
        m = make_model(pos, vmax, max_iterations=30, tolerance=1e-9, prediction=pred)
        res = Planner(m, nu0).step(pose0, ref)
        got[pred] = own_exact_cost(nu0, res.nu[1:], pose0, ref)
    assert got["exact"] < got["first_order"]


@pytest.mark.parametrize("plant", ["exact", "euler"])
def test_relinearised_dynamics_hold_at_the_iterate(plant: str) -> None:
    """At the iterate, the subproblem's dynamics rows are met by the exact errors, and a
    nearby plan's exact errors miss them only to second order."""
    pos, nu0, pose0, ref, vmax = _spun(3, False)
    m = make_model(pos, vmax, prediction="exact").with_settings(plant=plant)
    h = horizon_for(m, nu0, pose0, ref, np.full(K, nu0[2]))
    s = build_structure(m, h)
    step = build_step(m, s, h, np.tile([1.0, 0.0], (m.N, 1)))
    rng = np.random.default_rng(5)
    nu_hat = nu0 + rng.normal(size=(K, 3)) * [0.3, 0.3, 5.0]
    A_data, b = relinearise(m, s, step, nu_hat)
    A = s.A.copy()
    A.data = A_data
    rows = slice(0, 3 * K)
    x_hat = decision_vector(m, step, nu_hat)
    np.testing.assert_allclose((A @ x_hat)[rows], b[rows], atol=1e-13)
    for eps in (1e-2, 1e-3):
        d = rng.normal(size=(K, 3)) * [1.0, 1.0, 10.0] * eps
        miss = np.abs((A @ decision_vector(m, step, nu_hat + d))[rows] - b[rows]).max()
        assert miss < 50 * eps**2


def test_first_order_prediction_keeps_the_pattern() -> None:
    pos, nu0, pose0, ref, vmax = _spun(0, False)
    m = make_model(pos, vmax)
    h = horizon_for(m, nu0, pose0, ref)
    s = build_structure(m, h)
    assert s.dyn_om_pos.size == 0 and s.dyn_psi_pos.size == 0
    se = build_structure(m.with_settings(prediction="exact"), h)
    assert se.A.nnz == s.A.nnz + 4 * (K - 1)


# -- keep-outs on the executed path -----------------------------------------------------------
WALL = 0.002  # keep the centre at y <= WALL [m]


class _Wall(ConstraintTerm):
    """Keep the robot centre at y <= WALL on xi^2..xi^K (as the swmr-keepout plugin does)."""

    time_varying = True

    def cones(self, h: Horizon) -> list:
        return [nonneg(WALL - h.poses()[slice(3, 3 * h.K)][1::3])]

    def evaluate(self, traj: Trajectory) -> list[Evaluation]:
        used = traj.poses[:, 1].copy()
        used[: traj.fixed_rows] = -np.inf
        return [Evaluation("wall", used, WALL, "m")]


def _walled(imoro: Model, plant: str) -> Model:
    term = _Wall(_Wall.Options(), imoro.positions, imoro.wheel_names)
    return imoro.with_settings(
        constraints=(*imoro.constraints, term),
        constraint_refs=(*imoro.constraint_refs, ("constraints[1]", "test wall")),
        plant=plant,
    )


def _wall_reference(tau: float) -> np.ndarray:
    # 1.5 m/s along the wall while spinning at 6 rad/s: unconstrained, the robot drifts
    # 15 mm towards it, so the wall binds
    ref = line(length=1.5, duration=1.0, heading="spinning", spin_rate=6.0)
    return resample(ref, tau)


def test_keepout_holds_on_the_executed_path_with_the_exact_plant(imoro: Model) -> None:
    m = _walled(imoro, "exact")
    samples = _wall_reference(m.tau)
    sim = simulate(m, samples, "reference")
    assert np.max(sim.poses[:, 1]) <= WALL
    assert np.max(sim.poses[:, 1]) > WALL - 1e-4  # it rides the wall
    report = audit(m, plan_data(m, sim, "wall"))
    assert report.ok, report.summary()
    assert report.integrator == "exact"


def test_euler_handles_break_the_keepout_on_an_exact_plant(imoro: Model) -> None:
    """Why the handles follow the plant: a planner whose handles predict Euler motion rides its
    wall too close for a robot that moves along arcs (this test can fail)."""
    m = _walled(imoro, "euler")
    samples = _wall_reference(m.tau)
    pose, nu0, angles = start_state(m, samples, "reference")
    planner = Planner(m, nu0, angles)
    nu, ys = nu0, []
    for k in range(samples.shape[0] - 1):
        res = planner.step(pose, window(samples, k, m.K))
        pose = motion.integrate(pose, nu, m.tau, "exact")
        nu = res.nu[1]
        ys.append(pose[1])
    assert max(ys) > WALL + 1e-7


# -- plans, headers and swmr check -------------------------------------------------------------
@pytest.mark.parametrize("plant", ["exact", "euler"])
def test_check_recognises_the_integrator(imoro: Model, plant: str) -> None:
    m = imoro.with_settings(plant=plant)
    samples = _wall_reference(m.tau)
    sim = simulate(m, samples, "reference")
    report = audit(m, plan_data(m, sim, plant))
    assert report.ok, report.summary()
    assert report.integrator == plant
    assert any(n.startswith("poses follow") and f"plant {plant}" in n for n in report.notes)
    # the same velocities under the other integrator's poses are recognised as that one
    other = "euler" if plant == "exact" else "exact"
    plan = plan_data(m, sim, plant)
    dt = np.full(sim.t.size - 1, m.tau)
    redo = (exact_poses if other == "exact" else euler_poses)(sim.nu, dt, sim.poses[0])
    cols = dict(plan.columns, x=redo[:, 0], y=redo[:, 1], psi=redo[:, 2])
    again = audit(m, type(plan)(plan.path, cols, plan.text, {"plant": plant}))
    assert again.integrator == other
    assert any(f"records plant {plant}, but the poses follow {other}" in n for n in again.notes)


def test_check_says_either_when_nothing_turns(imoro: Model) -> None:
    samples = resample(line(length=0.5, duration=1.0), imoro.tau)
    sim = simulate(imoro, samples, "reference")
    assert np.max(np.abs(sim.nu[:, 2])) < 1e-12
    assert audit(imoro, plan_data(imoro, sim, "x")).integrator == "either"


@pytest.mark.parametrize("plant", ["exact", "euler"])
def test_plan_header_records_plant_and_check_agrees(tmp_path: Path, plant: str) -> None:
    out = tmp_path / "p.json"
    code, text = run_cli(
        "plan", str(LAYOUT), "--ref", str(REF), "-q", "-o", str(out), "--start", "reference",
        "--plant", plant,
    )  # fmt: skip
    assert code == 0, text
    header = json.loads(out.read_text())["header"]
    assert header["plant"] == plant
    assert header["planner"]["prediction"] == "exact"
    report = audit(_layout_model(LAYOUT), load_plan(out))
    assert report.ok and report.integrator == plant
    code, text = run_cli("check", str(LAYOUT), str(out))
    assert code == 0 and f"plant {plant}" in text


def _layout_model(path: Path) -> Model:
    from swmr_cli import load_layout

    return load_layout(path)


def test_plan_default_plant_is_exact(tmp_path: Path) -> None:
    out = tmp_path / "p.json"
    code, text = run_cli("plan", str(LAYOUT), "--ref", str(REF), "-q", "-o", str(out))
    assert code == 0, text
    assert json.loads(out.read_text())["header"]["plant"] == "exact"


@pytest.mark.parametrize("command", ["plan", "bench"])
def test_bad_plant_is_one_line(tmp_path: Path, command: str) -> None:
    out = tmp_path / "p.csv"
    code, text = run_cli(command, str(LAYOUT), "--ref", str(REF), "--plant", "rk4", "-o", str(out))
    assert code == 2
    lines = text.strip().splitlines()
    assert len(lines) == 1 and "--plant" in lines[0] and "exact or euler" in lines[0]
    assert not out.exists()


def test_bad_prediction_is_one_line(tmp_path: Path) -> None:
    layout = tmp_path / "l.toml"
    text = LAYOUT.read_text().replace("[planner]", '[planner]\nprediction = "second_order"', 1)
    layout.write_text(text)
    code, out = run_cli("plan", str(layout), "--ref", str(REF), "-o", str(tmp_path / "p.csv"))
    assert code == 2
    lines = out.strip().splitlines()
    assert len(lines) == 1 and "planner.prediction" in lines[0]


def test_prediction_flag_overrides_the_layout(tmp_path: Path) -> None:
    out = tmp_path / "p.json"
    code, text = run_cli(
        "plan", str(LAYOUT), "--ref", str(REF), "-q", "-o", str(out), "--start", "reference",
        "--plant", "euler", "--prediction", "first_order",
    )  # fmt: skip
    assert code == 0, text
    assert json.loads(out.read_text())["header"]["planner"]["prediction"] == "first_order"
    code, text = run_cli(
        "plan", str(LAYOUT), "--ref", str(REF), "-q", "-o", str(tmp_path / "q.csv"),
        "--prediction", "second_order",
    )  # fmt: skip
    assert code == 2 and len(text.strip().splitlines()) == 1 and "--prediction" in text
    assert not (tmp_path / "q.csv").exists()


@pytest.mark.parametrize("name", ["prediction", "plant", "contraction"])
def test_with_settings_refuses_an_unknown_mode(imoro: Model, name: str) -> None:
    from swmr_cli.errors import ConfigError

    with pytest.raises(ConfigError, match=name):
        imoro.with_settings(**{name: "exactt"})
