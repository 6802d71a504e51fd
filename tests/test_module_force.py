"""``module_force``: options, the discretisation, and the planner's guarantees under it.

The force test every assertion uses is the audit's own (``swmr_cli/audit/forces.py``, a
different algorithm from the planner's ``planner/forces.py``) on wrenches computed here from the
documented discretisation: a^k = (v^k - v^(k-1)) / tau + omega-bar J v-bar at the mean of the two
velocities, alpha^k = (omega^k - omega^(k-1)) / tau.
"""

from __future__ import annotations

import functools
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swmr_cli.audit.forces import smallest_max_force
from swmr_cli.closed_loop import simulate
from swmr_cli.constraints.module_force import ModuleForce
from swmr_cli.errors import ConfigError
from swmr_cli.model.build import build_model
from swmr_cli.model.config import parse_config
from swmr_cli.planner.stateful import Planner
from swmr_cli.terms import Trajectory

from .conftest import ROOT, run_cli

BEZIER = ROOT / "examples" / "paper_bezier.csv"

TAU = 0.01
STEER_RATE = 15.7


def layout(
    positions: np.ndarray, force: dict[str, Any], radius: float | None = None, **extra: Any
) -> dict[str, Any]:
    robot: dict[str, Any] = {
        "name": "r",
        "wheels": [
            {"name": f"w{i}", "position": [float(x), float(y)]}
            for i, (x, y) in enumerate(positions)
        ],
    }
    if radius is not None:
        robot["wheel_radius"] = radius
    return {
        "robot": robot,
        "limits": {"steer_rate": STEER_RATE},
        "planner": {"tau": TAU, "horizon": 6, "max_iterations": 4, **extra},
        "cost": {"type": "tracking", "q": [30.0, 30.0, 1.0], "r": [0.3, 0.3, 0.3]},
        "constraints": [
            {"type": "wheel_speed", "max": 4.0},
            {"type": "module_force", **force},
        ],
    }


SQUARE = np.array([[0.3, 0.3], [-0.3, 0.3], [-0.3, -0.3], [0.3, -0.3]])
GOOD = {"mass": 30.0, "moi": 1.5, "max_force": 60.0}


def own_wrenches(nu0: np.ndarray, nu: np.ndarray, mass: float, moi: float) -> np.ndarray:
    """(m a_x, m a_y, I alpha) of every step from nu0 through the rows of nu."""
    prev = np.vstack([nu0[None], nu[:-1]])
    bar = 0.5 * (prev + nu)
    du = (nu - prev) / TAU
    ax = du[:, 0] - bar[:, 2] * bar[:, 1]
    ay = du[:, 1] + bar[:, 2] * bar[:, 0]
    return np.column_stack([mass * ax, mass * ay, moi * du[:, 2]])


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ({"mass": -3.0}, "mass", "mass"),
        ({"moi": 0.0}, "moi", "moment of inertia"),
        ({"cof": 0.0}, "cof", "no motion"),
        ({"max_force": 0.0}, "max_force", "no motion"),
        ({"motor_torque": 1.0, "gearing": 6.0}, "motor_torque", "not both"),
        ({"max_force": None}, "motor_torque", "give max_force"),
        ({"gearing": 6.0}, "gearing", "goes with motor_torque"),
        ({"max_force": None, "motor_torque": 1.0}, "gearing", "needs gearing"),
        ({"brake_time": 0.0}, "brake_time", "greater than 0"),
    ],
)
def test_bad_options_name_the_field_and_the_fix(change, field, words) -> None:
    force = {**GOOD, **change}
    force = {k: v for k, v in force.items() if v is not None}
    with pytest.raises(ConfigError) as err:
        build_model(parse_config(layout(SQUARE, force), "t.toml"), "t.toml")
    assert err.value.field == f"constraints[1].{field}", err.value
    assert words in str(err.value)


def test_motor_torque_needs_the_wheel_radius_and_gives_the_cap() -> None:
    force = {"mass": 30.0, "moi": 1.5, "motor_torque": 2.0, "gearing": 6.0}
    with pytest.raises(ConfigError) as err:
        build_model(parse_config(layout(SQUARE, force), "t.toml"), "t.toml")
    assert err.value.field == "constraints[1].motor_torque" and "wheel_radius" in str(err.value)
    term = build_model(parse_config(layout(SQUARE, force, radius=0.05), "t")).constraints[1]
    assert term.max_force == pytest.approx(2.0 * 6.0 / 0.05)  # type: ignore[attr-defined]
    capped = build_model(parse_config(layout(SQUARE, {**force, "cof": 0.5}, radius=0.05), "t"))
    assert capped.constraints[1].max_force == pytest.approx(0.5 * 30.0 * 9.8 / 4)  # type: ignore[attr-defined]


def test_the_term_is_the_audits_smallest_max_force_on_the_documented_wrench() -> None:
    rng = np.random.default_rng(3)
    model = build_model(parse_config(layout(SQUARE, GOOD), "t"))
    term = model.constraints[1]
    nu0 = np.array([1.0, -0.5, 2.0])
    nu = nu0 + np.cumsum(rng.normal(scale=0.05, size=(8, 3)), axis=0)
    u = nu - np.vstack([nu0[None], nu[:-1]])
    traj = Trajectory(nu=nu, u=u, poses=np.zeros_like(nu), positions=SQUARE, tau=TAU)
    used = np.max([ev.used for ev in term.evaluate(traj)], axis=0)
    exact = smallest_max_force(SQUARE, own_wrenches(nu0, nu, 30.0, 1.5)).value
    np.testing.assert_allclose(used, exact, rtol=1e-8)
    # the rotating frame's term matters: without it the forces differ
    flat = own_wrenches(nu0, nu, 30.0, 1.5)
    flat[:, :2] = 30.0 * u[:, :2] / TAU
    assert np.max(np.abs(smallest_max_force(SQUARE, flat).value - exact)) > 1.0


def random_positions(rng: np.random.Generator) -> np.ndarray:
    N = int(rng.integers(3, 7))
    ang = np.sort(rng.uniform(0.0, 2 * np.pi, N))
    r = rng.uniform(0.2, 0.6, N)
    return np.column_stack([r * np.cos(ang), r * np.sin(ang)])


def reference(rng: np.random.Generator, steps: int) -> np.ndarray:
    """A turning reference: the robot drives an arc while it spins up."""
    t = np.arange(steps + 1) * TAU
    speed, yaw = rng.uniform(1.0, 2.0), rng.uniform(2.0, 5.0) * rng.choice([-1.0, 1.0])
    curve = rng.uniform(1.0, 3.0) * rng.choice([-1.0, 1.0])
    heading = curve * t
    x = np.cumsum(speed * np.cos(heading)) * TAU
    y = np.cumsum(speed * np.sin(heading)) * TAU
    return np.column_stack([x, y, yaw * t])


@functools.cache
def run(seed: int) -> tuple[Any, ...]:
    rng = np.random.default_rng(seed)
    pos = random_positions(rng)
    mass, moi = rng.uniform(20.0, 60.0), rng.uniform(0.5, 5.0)
    cap = mass * rng.uniform(1.5, 3.0) / len(pos)  # 1.5..3 m/s^2 of pure translation
    force = {"mass": mass, "moi": moi, "max_force": cap}
    model = build_model(
        parse_config(layout(pos, force, cost_tolerance=0.0, prediction="first_order"), "t")
    )
    ref = reference(rng, 60)
    planner = Planner(model)
    traces: list[list[Any]] = []
    results = []
    for k in range(40):
        window = ref[k : k + model.K + 1]
        pose = np.zeros(3) if not results else results[-1][1]
        trace: list[Any] = []
        result = planner.step(pose, window, trace=trace)
        traces.append(trace)
        prev = pose
        step_pose = (
            prev
            + TAU
            * np.r_[
                np.array([[np.cos(prev[2]), -np.sin(prev[2])], [np.sin(prev[2]), np.cos(prev[2])]])
                @ result.nu[1, :2],
                result.nu[1, 2],
            ]
        )
        results.append((result, step_pose))
    return pos, force, model, [r for r, _ in results], traces


SEEDS = [0, 1, 2, 3, 4, 5]


@pytest.mark.parametrize("seed", SEEDS)
def test_every_iterate_and_command_meets_the_force_limit(seed: int) -> None:
    pos, force, _model, results, traces = run(seed)
    cap = force["max_force"]
    worst = 0.0
    for result, trace in zip(results, traces, strict=True):
        nu0 = result.nu[0]
        plans = [result.nu[1:]] + [rec.nu_next for rec in trace] + [rec.nu_hat for rec in trace]
        for nu in plans:
            value = smallest_max_force(pos, own_wrenches(nu0, nu, force["mass"], force["moi"]))
            assert np.all(value.value <= cap * (1 + 1e-9)), (result.status, value.value.max())
            worst = max(worst, float(value.value.max()))
        assert not result.status.startswith("infeasible"), result.status
    assert worst > 0.99 * cap  # the limit binds: the test is not vacuous


@pytest.mark.parametrize("seed", SEEDS)
def test_every_solver_answer_and_its_segment_from_the_iterate_meet_the_limit(seed: int) -> None:
    """Algorithm 1 solves the inner set about each iterate: the solver's own answer (not only
    the point the back-off accepts) and every point between it and the iterate meet the limit
    (the audit's test), so no iteration ends kept for a force (docs/theory.md)."""
    pos, force, _model, results, traces = run(seed)
    cap = force["max_force"]
    answers = 0
    for result, trace in zip(results, traces, strict=True):
        nu0 = result.nu[0]
        for rec in trace:
            if rec.nu_solver is None:
                continue
            answers += 1
            for s in (1.0, 0.5, 0.1):
                nu = rec.nu_hat + s * (rec.nu_solver - rec.nu_hat)
                value = smallest_max_force(pos, own_wrenches(nu0, nu, force["mass"], force["moi"]))
                assert np.all(value.value <= cap * (1 + 1e-9)), (result.status, s)
        assert "kept:infeasible" not in result.status, result.status
    assert answers > len(results)


def test_no_period_on_the_papers_curve_at_60_n_ends_kept_for_a_force() -> None:
    """benchmarks/imoro_module_force.toml on the paper's curve (docs/theory.md's figure: 18 of
    100 periods ended kept with the linearised set, 4 of them kept:infeasible): every solver
    answer is in an inner set, so none is rejected as infeasible."""
    import swmr_cli as swmr

    model = swmr.load_layout(ROOT / "benchmarks" / "imoro_module_force.toml")
    model = model.with_settings(time_budget_ms=None)
    samples = swmr.resample(swmr.read_reference(BEZIER), model.tau)
    sim = simulate(model, samples, start="reference")
    assert not [s for s in sim.status if "kept:infeasible" in s or s.startswith("infeasible")]
    cap = 60.0
    value = smallest_max_force(
        np.array([[0.3275, 0.1675], [-0.3275, 0.1675], [0.3275, -0.1675], [-0.3275, -0.1675]]),
        own_wrenches(sim.nu[0], sim.nu[1:], 30.0, 1.5),
    )
    assert np.all(value.value <= cap * (1 + 1e-9))
    assert value.value.max() > 0.99 * cap  # the limit binds


@pytest.mark.parametrize("seed", SEEDS)
def test_cost_never_rises_within_a_period(seed: int) -> None:
    _pos, _force, _model, results, traces = run(seed)
    for result, trace in zip(results, traces, strict=True):
        h = np.asarray(result.history)
        assert np.all(np.diff(h) <= 0.0), (result.status, np.diff(h))
        for rec in trace:
            assert rec.cost_next <= rec.cost_hat


@pytest.mark.parametrize("seed", SEEDS)
def test_the_plan_brakes_to_rest_within_the_limit_from_its_end(seed: int) -> None:
    """The braking profile checked ahead: from every plan's last velocity the ramp to rest in
    brake_time (J steps) meets the limit at every step."""
    pos, force, model, results, _traces = run(seed)
    J = int(np.ceil(1.0 / TAU - 1e-9))
    for result in results[::7]:
        end = result.nu[-1]
        ramp = np.array([(1.0 - j / J) * end for j in range(1, J + 1)])
        value = smallest_max_force(pos, own_wrenches(end, ramp, force["mass"], force["moi"]))
        assert np.all(value.value <= force["max_force"] * (1 + 1e-9))
    assert model.tail_scale == pytest.approx(1.0 - 1.0 / J)


def test_a_closed_loop_run_passes_check_semantics() -> None:
    """simulate() along a turning reference: every executed row meets the limit (the audit's
    own test), and the fallbacks kept every period feasible."""
    rng = np.random.default_rng(11)
    model = build_model(parse_config(layout(SQUARE, GOOD), "t"))
    ref = reference(rng, 120)
    samples = np.column_stack([np.arange(ref.shape[0]) * TAU, ref])
    sim = simulate(model, samples)
    value = smallest_max_force(SQUARE, own_wrenches(sim.nu[0], sim.nu[1:], 30.0, 1.5))
    assert np.all(value.value <= 60.0 * (1 + 1e-9))
    assert not any(s.startswith("infeasible") for s in sim.status), sorted(set(sim.status))
    assert value.value.max() > 0.9 * 60.0  # the limit binds


# ------------------------------------------------------------------------------ swmr check


def write_layout(path: Path, max_force: float) -> Path:
    text = (ROOT / "layouts" / "imoro.toml").read_text()
    text += '\n[[constraints]]\ntype = "module_force"\nmass = 30.0\nmoi = 1.5\n'
    text += f"max_force = {max_force}\n"
    path.write_text(text)
    return path


def test_check_audits_module_force_with_its_own_split(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    layout_path = write_layout(tmp_path / "mf.toml", 60.0)
    plan = tmp_path / "plan.csv"
    code, text = run_cli("plan", str(layout_path), "--ref", str(BEZIER), "-o", str(plan), "-q")
    assert code == 0, text

    def not_the_audits(*_: Any) -> Any:
        raise AssertionError("the audit used the planner's split")

    monkeypatch.setattr(ModuleForce, "evaluate", not_the_audits)
    code, text = run_cli("check", str(layout_path), str(plan), "--plain", "--all")
    assert code == 0, text
    rows = [ln.split() for ln in text.splitlines() if ln.startswith("module_force")]
    assert [r[1] for r in rows] == ["fl", "rl", "fr", "rr"] and all(r[3] == "0" for r in rows)
    assert max(float(r[8]) for r in rows) > 99.0  # the limit binds and holds (use in %)
    # the same plan against a smaller cap: the worst module force in N, the wheel named
    code, text = run_cli("check", str(write_layout(tmp_path / "small.toml", 50.0)), str(plan))
    assert code == 1, text
    assert "module_force worst 60 N (limit 50) at wheel" in text


# ------------------------------------------------------------------------------ plan files


def test_plans_carry_module_forces_that_make_each_rows_wrench(tmp_path: Path) -> None:
    import json

    from .conftest import read_plan

    layout_path = write_layout(tmp_path / "mf.toml", 60.0)
    csv_path, json_path = tmp_path / "p.csv", tmp_path / "p.json"
    for out in (csv_path, json_path):
        code, text = run_cli("plan", str(layout_path), "--ref", str(BEZIER), "-o", str(out), "-q")
        assert code == 0, text
    plan = read_plan(csv_path)
    names = ("fl", "rl", "fr", "rr")
    positions = np.array(
        [[0.3275, 0.1675], [-0.3275, 0.1675], [0.3275, -0.1675], [-0.3275, -0.1675]]
    )
    F = np.stack([np.column_stack([plan[f"{w}_fx"], plan[f"{w}_fy"]]) for w in names], axis=1)
    nu = np.column_stack([plan["vx"], plan["vy"], plan["omega"]])
    w = own_wrenches(nu[0], nu, 30.0, 1.5)  # row 0: u = 0
    torque = np.sum(positions[None, :, 0] * F[..., 1] - positions[None, :, 1] * F[..., 0], axis=1)
    np.testing.assert_allclose(F.sum(axis=1), w[:, :2], atol=1e-6 * 60.0)
    np.testing.assert_allclose(torque, w[:, 2], atol=1e-6 * 60.0)
    size = np.hypot(F[..., 0], F[..., 1])
    assert size.max() <= 60.0 * (1 + 1e-9) and size.max() > 0.99 * 60.0
    doc = json.loads(json_path.read_text())
    cols = doc["columns"]
    assert [c for c in cols if c.endswith(("_fx", "_fy"))] == [
        f"{w}_{p}" for w in names for p in ("fx", "fy")
    ]
    rows = np.array([r[cols.index("fl_fx")] for r in doc["rows"]])
    np.testing.assert_allclose(rows, plan["fl_fx"], rtol=1e-12)
    # a layout without the term has no force columns (its plans are as before)
    code, text = run_cli(
        "plan",
        str(ROOT / "layouts" / "imoro.toml"),
        "--ref",
        str(BEZIER),
        "-o",
        str(tmp_path / "q.csv"),
        "-q",
    )
    assert code == 0 and "fl_fx" not in (tmp_path / "q.csv").read_text().splitlines()[0]


def test_traj_forces_are_field_frame_in_choreos_order_and_balance(tmp_path: Path) -> None:
    """The .traj's fx/fy in FL, BL, BR, FR order, field frame: with the file's own ax, ay,
    alpha they make m a and I alpha about the module translations rotated by the heading."""
    import json

    layout_path = write_layout(tmp_path / "mf.toml", 60.0)
    out = tmp_path / "p.traj"
    code, text = run_cli("plan", str(layout_path), "--ref", str(BEZIER), "-o", str(out), "-q")
    assert code == 0, text
    tr = json.loads(out.read_text())["trajectory"]
    assert tr["forcesAvailable"] is True
    # Choreo's module translations: FL, BL, BR, FR
    r = np.array([[0.3275, 0.1675], [-0.3275, 0.1675], [-0.3275, -0.1675], [0.3275, -0.1675]])
    worst_force, worst_torque, biggest = 0.0, 0.0, 0.0
    for s in tr["samples"]:
        fx, fy = np.array(s["fx"]), np.array(s["fy"])
        c, sn = np.cos(s["heading"]), np.sin(s["heading"])
        rx, ry = c * r[:, 0] - sn * r[:, 1], sn * r[:, 0] + c * r[:, 1]
        worst_force = max(
            worst_force, abs(fx.sum() - 30.0 * s["ax"]), abs(fy.sum() - 30.0 * s["ay"])
        )
        worst_torque = max(worst_torque, abs(np.sum(rx * fy - ry * fx) - 1.5 * s["alpha"]))
        biggest = max(biggest, float(np.hypot(fx, fy).max()))
    assert worst_force < 1e-6 and worst_torque < 1e-6
    assert 0.99 * 60.0 < biggest <= 60.0 * (1 + 1e-9)
    code, text = run_cli("check", str(layout_path), str(out))
    assert code == 0, text


def test_the_periods_cones_are_the_minimum_norm_split_exact_at_the_held_state() -> None:
    """At nu^k = nu^0 held (and to first order about it) the period's cones' forces are the
    minimum-norm split of the exact wrenches of every step and of the braking profile's two;
    their trust regions do not bind."""
    from swmr_cli.expressions import Horizon
    from swmr_cli.planner.forces import force_model

    model = build_model(parse_config(layout(SQUARE, GOOD), "t"))
    term = model.constraints[1]
    rng = np.random.default_rng(5)
    nu0 = np.array([1.2, -0.4, 2.5])
    h = Horizon(6, TAU, SQUARE, nu0, np.zeros(3), np.zeros((7, 3)))
    cone, trust = term.cones(h)
    L = force_model(SQUARE).lstsq
    J = int(np.ceil(1.0 / TAU - 1e-9))
    for spread in (0.0, 1e-4):
        nu = nu0 + spread * rng.normal(size=(6, 3))
        x = np.concatenate([nu.ravel(), np.zeros(18)])
        rows = cone.expr.value(x).reshape(-1, 3)  # (t, F_x, F_y) per cone, step-major
        w = own_wrenches(nu0, nu, 30.0, 1.5)
        A = -np.array([30.0 * nu[-1, 0], 30.0 * nu[-1, 1], 1.5 * nu[-1, 2]]) / (J * TAU)
        C = 30.0 * nu[-1, 2] * np.array([-nu[-1, 1], nu[-1, 0], 0.0])
        expect = np.vstack([w, A, A + C]) @ L.T  # (8, 2N)
        got = rows[:, 1:].reshape(8, -1)
        assert np.all(rows[:, 0] == 60.0)
        region = trust.expr.value(x).reshape(-1, 4)
        assert np.all(np.linalg.norm(region[:, 1:], axis=1) < 1e-3 * region[:, 0])
        tol = 1e-9 if spread == 0.0 else 1e-6  # second order in the spread: m 1e-8 N
        np.testing.assert_allclose(got, expect, atol=tol * 60.0)


def test_a_state_no_command_can_hold_stops_and_names_the_force_limit() -> None:
    """A measured spin whose centripetal need alone (m |omega| |v|) exceeds N F_max: no
    command is admissible, the planner stops as an emergency stop would and says why."""
    model = build_model(parse_config(layout(SQUARE, GOOD), "t"))
    nu0 = np.array([1.5, 0.0, 6.0])  # 30 kg * 9 m/s^2 = 270 N > 4 * 60 N
    planner = Planner(model, nu0)
    ref = np.column_stack([np.arange(7) * TAU * 1.5, np.zeros(7), np.arange(7) * TAU * 6.0])
    result = planner.step(np.zeros(3), ref)
    assert result.status == "infeasible:stop:module_force", result.status
    np.testing.assert_array_equal(result.nu[1], np.zeros(3))
    # the reversible-wheels warning counts module_force as a limit on reversals
    assert not model.warnings
    plain = build_model(parse_config({**layout(SQUARE, GOOD), "constraints": []}, "t"))
    assert any("reversible" in w for w in plain.warnings)
