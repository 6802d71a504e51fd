"""Reversible wheels: the branch check, the signed contracted balls, Algorithm 1 across
reversals on random layouts, the ICR sweep, ``wheel_acceleration``, the warning and the key.

The steering products are recomputed here with plain numpy from eq. (12) (a velocity b lies in
the cone about s*a when (R_i s a)' b >= 0 for i = 1, 2), as in ``test_theorems.py``.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from swmr_cli.backends import default_backend
from swmr_cli.closed_loop import simulate
from swmr_cli.errors import ConfigError
from swmr_cli.expressions import Horizon
from swmr_cli.kinematics import signed_speeds, wheel_velocities
from swmr_cli.model.build import Model, build_model
from swmr_cli.model.config import load_config, parse_config
from swmr_cli.motion import to_body
from swmr_cli.planner.algorithm1 import algorithm1
from swmr_cli.planner.feasibility import branch_signs, is_feasible
from swmr_cli.planner.session import SubproblemSolver
from swmr_cli.program.iteration import conic_program, decision_vector, iteration_data
from swmr_cli.program.step import build_step
from swmr_cli.program.structure import build_structure, horizon_for
from swmr_cli.references.generators import moving_icr
from swmr_cli.references.samples import resample
from swmr_cli.terms import Trajectory

from .conftest import ROOT, check_simulation, run_cli
from .test_theorems import DELTA, K, make_case, own_cost, own_wheels, rot2

SQUARE = [(0.3, 0.2), (-0.3, 0.2), (0.3, -0.2), (-0.3, -0.2)]


def model_of(
    positions: list[tuple[float, float]] | np.ndarray,
    reversible: bool = True,
    constraints: list[dict[str, object]] | None = None,
    **planner: object,
) -> Model:
    # eq. (19)'s prediction, which the own cost of test_theorems computes (unless told)
    settings: dict[str, object] = {
        "tau": 0.01,
        "horizon": K,
        "max_iterations": 3,
        "prediction": "first_order",
    }
    settings.update(planner)
    doc = {
        "robot": {
            "wheels": [
                {"name": f"w{i}", "position": [float(x), float(y)]}
                for i, (x, y) in enumerate(positions)
            ],
            "reversible": reversible,
        },
        "limits": {"steer_rate": DELTA / 0.01},
        "planner": settings,
        "constraints": [{"type": "wheel_speed", "max": 5.0}]
        if constraints is None
        else constraints,
    }
    return build_model(parse_config(doc, "test"))


def branch_products(nu0: np.ndarray, nu: np.ndarray, positions: np.ndarray) -> np.ndarray:
    """(R_i a)' b for every step and wheel (eq. 12), with a the wheel's velocity before the
    step; shape (K, N, 2)."""
    R1 = rot2(math.pi / 2 - DELTA)
    Z = own_wheels(np.vstack([nu0, nu]), positions)
    a, b = Z[:-1], Z[1:]
    return np.stack([np.sum((a @ R.T) * b, axis=-1) for R in (R1, R1.T)], axis=-1)


def on_a_line(products: np.ndarray) -> bool:
    """Every step in the cone about +a or about -a (both products of one sign)."""
    return bool(np.all(np.all(products >= 0, axis=-1) | np.all(products <= 0, axis=-1)))


def step_of(model: Model, nu0: np.ndarray, pose0: np.ndarray, ref: np.ndarray):
    h = horizon_for(model, nu0, pose0, ref)
    s = build_structure(model, h)
    z0 = own_wheels(nu0[None], model.positions)[0]
    directions = z0 / np.linalg.norm(z0, axis=1)[:, None]
    return s, build_step(model, s, h, directions), directions


# -- the exact check ---------------------------------------------------------------------------


def test_a_velocity_in_the_cone_about_minus_a_passes_one_in_neither_fails() -> None:
    """A step whose wheel velocities lie within delta of the reversed direction passes the
    exact check only with reversible wheels; one at 90 degrees, or just outside the reversed
    cone, fails either way."""
    rev, fixed = model_of(SQUARE), model_of(SQUARE, reversible=False)
    nu0 = np.array([1.0, 0.0, 0.0])  # every wheel rolls along +x
    ref = np.zeros((K + 1, 3))
    _, step, d = step_of(rev, nu0, np.zeros(3), ref)
    _, step_f, _ = step_of(fixed, nu0, np.zeros(3), ref)

    def plan(first: np.ndarray, at: int = 0) -> np.ndarray:
        out = np.tile(nu0, (K, 1))
        out[at:] = first
        return out

    for at in (0, 2):  # the reversal at step 1 (about the held heading) and at step 3
        back = plan(np.r_[0.5 * rot2(math.pi + 0.9 * DELTA) @ [1.0, 0.0], 0.0], at)
        across = plan(np.array([0.0, 0.5, 0.0]), at)
        outside = plan(np.r_[0.5 * rot2(math.pi + 1.1 * DELTA) @ [1.0, 0.0], 0.0], at)
        own = branch_products(nu0, back, rev.positions)
        assert on_a_line(own) and np.any(own < 0)  # the independent check agrees
        assert is_feasible(rev, step, d, back)
        assert not is_feasible(fixed, step_f, d, back)
        for bad in (across, outside):
            assert not on_a_line(branch_products(nu0, bad, rev.positions))
            assert not is_feasible(rev, step, d, bad)
            assert not is_feasible(fixed, step_f, d, bad)
        signs = branch_signs(rev, d, back)
        assert np.all(signs[at] == -1.0) and np.all(np.delete(signs, at, axis=0) == 1.0)


# -- the signed contracted balls ---------------------------------------------------------------


def reversing_plan(nu0: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A feasible plan in which every wheel reverses at steps 2, 4, 5, 6 (and at step 1 or
    not): nu^k = c_k nu^0 (each wheel keeps its line), slightly turned within the cones."""
    pattern = np.array([1.0, -1.0, -1.0, 1.0, -1.0, 1.0])[:K]
    c = rng.uniform(0.5, 1.2, K) * pattern * rng.choice([-1.0, 1.0])
    out = c[:, None] * nu0
    out[:, 2] *= 1.0 + rng.uniform(-0.02, 0.02, K)
    return np.asarray(out)


@pytest.mark.parametrize("seed", range(6))
def test_signed_balls_contain_the_iterate_and_lie_in_its_branches(seed: int) -> None:
    """With branch signs taken from the iterate, every contracted ball (Prop. 1 for s a) holds
    the iterate, and every point of all balls lies in the same branches: the subproblem is an
    inner approximation of the chosen branches (checked on random points, own products)."""
    pos, nu0, pose0, ref, _ = make_case(seed, False)
    m = model_of(pos)
    s, step, d = step_of(m, nu0, pose0, ref)
    rng = np.random.default_rng(seed)
    nu_hat = reversing_plan(nu0, rng)
    assert is_feasible(m, step, d, nu_hat)
    signs = branch_signs(m, d, nu_hat)
    assert np.any(signs[1:] < 0)
    b, q = iteration_data(m, s, step, nu_hat, signs=signs[1:])
    A = conic_program(s, step.A_data, b, q).A
    rows = slice(s.ball_row0, s.ball_row0 + 5 * s.ball_count)

    def balls(nu: np.ndarray) -> np.ndarray:
        slack = (b - A @ decision_vector(m, step, nu))[rows].reshape(-1, 5)
        return np.asarray(slack[:, 0] - np.linalg.norm(slack[:, 1:], axis=1))

    assert balls(nu_hat).min() >= -1e-12 * (1.0 + np.abs(nu_hat).max())
    want = signs[1:][None, :, :, None]  # (1, K-1, N, 1) against products (K, N, 2)
    inside = 0
    for scale in (1e-3, 1e-2, 3e-2, 0.1):
        for _ in range(40):
            nu = nu_hat + scale * rng.normal(size=nu_hat.shape) * np.abs(nu_hat).max()
            if balls(nu).min() < 0.0:
                continue
            inside += 1
            pr = branch_products(nu0, nu, pos)[1:][None]
            assert np.all(want * pr >= -1e-12), (scale, np.min(want * pr))
    assert inside > 20


# -- Algorithm 1 across reversals ------------------------------------------------------------

REVERSAL_CASES = [(0, False), (1, True), (3, True), (4, False), (6, True), (9, False)]


@pytest.mark.parametrize("prediction", ["first_order", "exact"])
@pytest.mark.parametrize(("seed", "tight"), REVERSAL_CASES)
def test_iterates_stay_feasible_and_g_never_increases_across_reversals(
    seed: int, tight: bool, prediction: str
) -> None:
    """Algorithm 1 from a plan whose wheels reverse inside the horizon, on random layouts:
    every accepted iterate meets the steering limit on the wheel's line (own check, true
    delta) and the speed limit, and g never increases (the own formula of eq. 19 for the
    first-order prediction, the library's exact cost for the exact one)."""
    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    m = model_of(
        pos,
        constraints=[{"type": "wheel_speed", "max": float(vmax)}],
        max_iterations=8,
        prediction=prediction,
    )
    s, step, d = step_of(m, nu0, pose0, ref)
    rng = np.random.default_rng(seed + 7)
    nu_init = reversing_plan(nu0, rng)
    nu_init *= min(1.0, 0.98 * vmax / np.linalg.norm(own_wheels(nu_init, pos), axis=-1).max())
    assert is_feasible(m, step, d, nu_init)
    assert not is_feasible(replace(m, reversible=False), step, d, nu_init)
    trace: list = []
    solver = SubproblemSolver(s, default_backend())
    sol = algorithm1(m, s, step, solver, nu_init, d, trace=trace)
    assert len(trace) >= 2
    first_order = prediction == "first_order"
    previous = own_cost(nu0, nu_init, pose0, ref) if first_order else trace[0].cost_hat
    for rec in trace:
        pr = branch_products(nu0, rec.nu_next, pos)
        assert on_a_line(pr)
        assert np.all(np.linalg.norm(own_wheels(rec.nu_next, pos), axis=-1) <= vmax)
        g = own_cost(nu0, rec.nu_next, pose0, ref) if first_order else rec.cost_next
        assert g <= previous * (1 + 1e-12) + 1e-15
        if first_order:
            assert g == pytest.approx(rec.cost_next, rel=1e-9, abs=1e-12)
        previous = g
    assert sol.history == sorted(sol.history, reverse=True)
    # the subproblems were built on reversed branches: the first answer still reverses (later
    # ones may leave them: the step extension's points are checked only where they land)
    assert np.any(branch_products(nu0, trace[0].nu_next, pos) < 0)


# -- the ICR sweep -----------------------------------------------------------------------------


def test_sweep_reference_moves_the_icr_through_the_wheel() -> None:
    """``swmr ref moving-icr``: the body velocity turns at omega about a point moving along the
    given chassis line, so the rear-right wheel's velocity points along y and changes sign
    half-way (finite differences of the reference, independent of the generator)."""
    r = moving_icr(dt=0.001)
    t, poses = r[:, 0], r[:, 1:]
    mid = 0.5 * (poses[1:] + poses[:-1])
    body = np.array(
        [to_body(p[2], v) for p, v in zip(mid, np.diff(poses, axis=0) / 0.001, strict=True)]
    )
    rr = np.array([-0.3275, -0.1675])
    z = body[:, :2] + body[:, 2:3] * np.array([-rr[1], rr[0]])
    assert np.allclose(body[:, 2], 1.5)
    assert np.abs(z[:, 0]).max() < 1e-6  # along the wheel's line
    tm = 0.5 * (t[1:] + t[:-1])
    cx = -0.6275 + 0.6 * tm / 1.5
    np.testing.assert_allclose(z[:, 1], 1.5 * (rr[0] - cx), atol=1e-6)


@pytest.mark.parametrize(
    ("options", "field"),
    [({"waypoints": "0,0;1,0;1,1"}, "waypoints"), ({"spin_rate": 0.0}, "spin_rate")],
)
def test_sweep_refuses_bad_options(options: dict[str, object], field: str) -> None:
    from swmr_cli.errors import SwmrError

    with pytest.raises(SwmrError) as info:
        moving_icr(**options)  # type: ignore[arg-type]
    assert info.value.field == field


def test_sweep_reverses_the_swept_wheel_instead_of_steering_it_round() -> None:
    """imoro with reversible drives on the ICR sweep across its rear-right wheel: that wheel's
    speed changes sign while its angle comes back to where it started (before the horizon
    sees the reference end and the robot brakes), its steering travel is well under half of
    what directional cones need (they steer it through pi), and the tracking is no worse."""
    model = build_model(load_config(ROOT / "layouts" / "imoro_reversible.toml"))
    samples = resample(moving_icr(), model.tau)
    runs = {f: simulate(replace(model, reversible=bool(f)), samples, "reference") for f in (0, 1)}
    travel = {f: np.abs(np.diff(r.angles[:, 3])).sum() for f, r in runs.items()}
    assert travel[0] > math.pi - 0.5  # steered through pi
    assert travel[1] < 0.5 * travel[0]
    rev = runs[1]
    before_end = -(model.K + 2)
    assert abs(rev.angles[before_end, 3] - rev.angles[0, 3]) < 0.2
    assert abs(runs[0].angles[before_end, 3] - runs[0].angles[0, 3]) > 2.5
    assert rev.speeds[:, 3].min() < -0.3 and rev.speeds[:, 3].max() > 0.3
    q, r = np.array([30.0, 30.0, 1.0]), np.array([0.3, 0.3, 0.3])
    assert rev.metric(q, r) <= runs[0].metric(q, r)


def test_back_and_forth_plan_audits_as_a_reversal(tmp_path: Path) -> None:
    """A reversal is a sign change of the wheel's speed with its angle held: ``swmr check``
    passes it (steering rate 0), and flags the same plan against a layout whose
    wheel_acceleration it breaks (the drive flips faster than that limit)."""
    model = build_model(load_config(ROOT / "layouts" / "imoro_reversible.toml"))
    t = np.arange(0.0, 1.5 + 1e-9, model.tau)
    s = 0.4 * np.sin(2 * np.pi * t / 1.5)
    sim = simulate(model, np.column_stack([t, s, 0 * t, 0 * t]), "reference")
    assert not any(st.endswith(":stop") for st in sim.status)  # no stop of the robot
    # no steering: the plan has no lateral motion beyond solver noise (below 1e-9 m/s), and
    # the angles hold but for what that noise makes of a wheel passing near zero speed
    assert np.abs(sim.nu[:, 1:]).max() < 1e-9
    assert np.abs(sim.rates).max() < 1e-4 and np.abs(sim.angles).max() < 1e-6
    speeds = signed_speeds(wheel_velocities(sim.nu, model.positions), sim.angles)
    assert speeds.min() < -1.0 and speeds.max() > 1.0
    check_simulation(model, sim, tmp_path / "plan.csv")
    peak = float(np.abs(np.diff(speeds, axis=0)).max() / model.tau)
    text = (ROOT / "layouts" / "imoro_reversible.toml").read_text()
    tight = tmp_path / "tight.toml"
    tight.write_text(text.replace("max = 40.0", f"max = {0.5 * peak}"))
    code, out = run_cli("check", str(tight), str(tmp_path / "plan.csv"))
    assert code == 1 and "wheel_acceleration" in out


# -- wheel_acceleration ------------------------------------------------------------------------


def test_wheel_acceleration_known_answers() -> None:
    """||H_n (nu^k - nu^(k-1))|| / tau: a spin-up by 1 rad/s in one period moves wheel n by
    |d_n|; the cone rows reproduce the same numbers at a plan, and satisfied() agrees."""
    m = model_of(SQUARE, constraints=[{"type": "wheel_acceleration", "max": 40.0}])
    term = m.constraints[0]
    nu = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 1.0], [1.0, 0.3, 1.0]])
    u = np.diff(np.vstack([[1.0, 0.0, 0.0], nu]), axis=0)
    traj = Trajectory(nu=nu, u=u, poses=np.zeros((3, 3)), positions=m.positions, tau=0.01)
    ev = term.evaluate(traj)
    radius = np.hypot(*np.array(SQUARE).T)
    got = np.array([e.used for e in ev])  # (N, rows)
    np.testing.assert_allclose(got[:, 0], 0.0)
    np.testing.assert_allclose(got[:, 1], radius / 0.01)
    np.testing.assert_allclose(got[:, 2], 0.3 / 0.01)
    assert [e.name for e in ev] == [f"wheel_acceleration[w{i}]" for i in range(4)]
    assert [e.wheel for e in ev] == list(m.wheel_names)  # per wheel in --explain's table
    looser = term.relaxed(1.1)
    assert looser is not None and looser.options.max == pytest.approx(44.0)  # type: ignore[attr-defined]
    limit = radius.max() / 0.01
    for bound, ok in ((1.001 * limit, True), (0.999 * limit, False)):
        t = type(term)(type(term).Options(max=bound), m.positions, m.wheel_names)
        assert t.satisfied(traj, 0.0) is ok
    # the cones: t - ||v|| >= 0 exactly when the wheel's change is within max * tau
    h = Horizon(K, 0.01, m.positions, np.array([1.0, 0.0, 0.0]), np.zeros(3), np.zeros((K + 1, 3)))
    plan = np.vstack([nu, np.tile(nu[-1], (K - 3, 1))])
    x = np.concatenate([plan.ravel(), np.zeros(3 * K)])
    (cone,) = term.cones(h)
    val = (cone.expr.M @ x + cone.expr.c).reshape(-1, 3)
    margin = val[:, 0] - np.hypot(val[:, 1], val[:, 2])  # (K*N,), k-major
    np.testing.assert_allclose(margin.reshape(K, 4)[:3], 40.0 * 0.01 - 0.01 * got.T, atol=1e-12)


def test_wheel_acceleration_binds_and_holds_in_closed_loop(tmp_path: Path) -> None:
    """A reference that jumps to 1 m/s: with wheel_acceleration 10 m/s^2 no wheel's velocity
    changes by more than 0.1 m/s per period, and the plan passes the audit."""
    m = model_of(
        SQUARE,
        constraints=[
            {"type": "wheel_speed", "max": 5.0},
            {"type": "wheel_acceleration", "max": 10.0},
        ],
    )
    t = np.arange(0.0, 0.6 + 1e-9, 0.01)
    sim = simulate(m, np.column_stack([t, 1.0 * t, 0 * t, 0 * t]), "rest")
    dz = np.linalg.norm(np.diff(wheel_velocities(sim.nu, m.positions), axis=0), axis=-1)
    assert dz.max() <= 0.1 * (1 + 1e-9)
    assert dz.max() > 0.09  # it binds
    assert sim.poses[-1, 0] > 0.3  # and the robot does follow
    check_simulation(m, sim, tmp_path / "plan.csv")


# -- the key and the warning -------------------------------------------------------------------


def test_reversible_key_and_warning() -> None:
    """``[robot] reversible`` defaults to true; a reversible layout without a wheel (or
    chassis) acceleration limit loads with one warning line naming the fix, and none
    otherwise; the key takes TOML booleans only."""
    base = {
        "robot": {
            "wheels": [
                {"name": "a", "position": [0.2, 0.0]},
                {"name": "b", "position": [-0.2, 0.0]},
            ]
        },
        "limits": {"steer_rate": 10.0},
    }
    m = build_model(parse_config(base, "x.toml"), "x.toml")
    assert m.reversible and len(m.warnings) == 1
    (line,) = m.warnings
    assert "\n" not in line and "x.toml" in line and "wheel_acceleration" in line
    off = {**base, "robot": {**base["robot"], "reversible": False}}
    m_off = build_model(parse_config(off, "x.toml"))
    assert not m_off.reversible and m_off.warnings == ()
    for term in ("wheel_acceleration", "acceleration"):  # a chassis limit bounds wheels too
        acc = {**base, "constraints": [{"type": term, "max": 5.0}]}
        assert build_model(parse_config(acc, "x.toml")).warnings == ()
    for bad in ("yes", 2):
        doc = {**base, "robot": {**base["robot"], "reversible": bad}}
        with pytest.raises(ConfigError) as info:
            parse_config(doc, "x.toml")
        assert info.value.field == "robot.reversible"
    with pytest.raises(ConfigError) as info:
        parse_config({**base, "robot": {**base["robot"], "reversable": True}}, "x.toml")
    assert "unknown key" in info.value.message


def test_cli_prints_the_warning_once(tmp_path: Path) -> None:
    layout = tmp_path / "r.toml"
    layout.write_text(
        (ROOT / "layouts" / "imoro_reversible.toml")
        .read_text()
        .split('[[constraints]]\ntype = "wheel_acceleration"')[0]
    )
    ref = tmp_path / "ref.csv"
    code, _ = run_cli("ref", "line", "--length", "0.05", "--duration", "0.1", "-o", str(ref))
    assert code == 0
    code, out = run_cli("plan", str(layout), "--ref", str(ref), "-o", str(tmp_path / "p.csv"), "-q")
    assert code == 0
    warnings = [ln for ln in out.splitlines() if "warning" in ln]
    assert len(warnings) == 1 and "wheel_acceleration" in warnings[0], out
    for shipped in sorted((ROOT / "layouts").glob("*.toml")):
        assert build_model(load_config(shipped)).warnings == (), shipped.name
