"""The paper's baselines (swmr_cli.baselines): P^K's numbers, the closed loop, known answers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from swmr_cli.baselines.common import Problem, supported
from swmr_cli.baselines.elmpc import ELMPC, elmpc2
from swmr_cli.baselines.factory import planner_factory
from swmr_cli.baselines.slsqp import SLSQP
from swmr_cli.closed_loop import integrate, simulate
from swmr_cli.errors import ConfigError
from swmr_cli.kinematics import steer_rotations
from swmr_cli.references.samples import read_reference, resample

from .conftest import REF, check_simulation, imoro_variant, run_cli

Q = np.array([30.0, 30.0, 1.0])
R = np.array([0.3, 0.3, 0.3])


def _line(duration: float = 0.4, vx: float = 1.2, vy: float = 0.6) -> np.ndarray:
    t = np.linspace(0.0, duration, round(duration / 0.01) + 1)
    return np.column_stack([t, vx * t, vy * t, np.zeros_like(t)])


@pytest.fixture(scope="module")
def paper(imoro) -> np.ndarray:  # type: ignore[no-untyped-def]
    return resample(read_reference(REF), imoro.tau)


def _ipopt():  # type: ignore[no-untyped-def]
    pytest.importorskip("casadi", reason="casadi is in the bench extra (pip install swmr[bench])")
    from swmr_cli.baselines.ipopt import IPOPT

    return IPOPT


def _cvxpy():  # type: ignore[no-untyped-def]
    pytest.importorskip("cvxpy", reason="cvxpy is in the bench extra (pip install swmr[bench])")
    from swmr_cli.baselines.cvxpy_ import CVXPY

    return CVXPY


# -- P^K's numbers --------------------------------------------------------------------------


def test_quadratic_cost_is_eq_18_with_eq_19(imoro) -> None:  # type: ignore[no-untyped-def]
    """1/2 x'Px + q'x + c0 equals g summed step by step, for random states and plans."""
    rng = np.random.default_rng(1)
    pb = Problem(imoro, "test")
    K = imoro.K
    for _ in range(5):
        nu0, pose = rng.normal(size=3), rng.normal(size=3)
        ref = rng.normal(size=(K + 1, 3))
        x = rng.normal(size=3 * K)
        P, q, c0 = pb.quadratic(nu0, pose, ref)
        nus = np.vstack([nu0, x.reshape(K, 3)])
        g, p = 0.0, pose.copy()
        for k in range(1, K + 1):
            c, s = np.cos(pose[2]), np.sin(pose[2])  # eq. 19 freezes the heading at psi_0
            v = nus[k - 1]
            p = p + imoro.tau * np.array([c * v[0] - s * v[1], s * v[0] + c * v[1], v[2]])
            e, u = p - ref[k], nus[k] - nus[k - 1]
            g += e @ (Q * e) + u @ (R * u)
        assert 0.5 * x @ P @ x + q @ x + c0 == pytest.approx(g, rel=1e-12)


def test_bilinear_values_and_jacobians(imoro) -> None:  # type: ignore[no-untyped-def]
    """Eq. (13) per wheel, step and i against a direct loop; Jacobians against differences."""
    rng = np.random.default_rng(2)
    pb = Problem(imoro, "test")
    K, N = imoro.K, imoro.N
    R1, R2 = steer_rotations(imoro.delta)
    x = rng.normal(size=3 * K)
    d = rng.normal(size=(N, 2))
    z = [None] + [imoro.H @ x[3 * k : 3 * k + 3] for k in range(K)]
    direct = []
    for k in range(1, K + 1):
        for n in range(N):
            a = d[n] if k == 1 else z[k - 1][n]
            direct += [(R1 @ a) @ z[k][n], (R2 @ a) @ z[k][n]]
    assert np.allclose(pb.bilinear(x, d), direct, rtol=1e-13, atol=1e-13)
    h = 1e-6
    for f, jac in (
        (lambda v: pb.bilinear(v, d), pb.bilinear_jacobian(x, d)),
        (pb.speed_squares, pb.speed_jacobian(x)),
    ):
        num = np.column_stack([(f(x + h * e) - f(x - h * e)) / (2 * h) for e in np.eye(3 * K)])
        assert np.allclose(jac, num, atol=1e-6)


def test_unsupported_terms_are_refused() -> None:
    model = imoro_variant([{"type": "wheel_speed", "max": 5.0}, {"type": "acceleration", "max": 3}])
    with pytest.raises(ConfigError) as info:
        supported(model, "elmpc")
    assert info.value.field == "constraints[1]"
    assert "wheel_speed" in info.value.message and "method proposed" in info.value.message
    with pytest.raises(ConfigError):
        ELMPC(model)
    supported(imoro_variant(), "elmpc")  # wheel_speed alone is fine


# -- closed loop ----------------------------------------------------------------------------


@pytest.mark.parametrize("method", ["elmpc", "elmpc2", "slsqp", "ipopt", "cvxpy"])
def test_straight_line_is_tracked(imoro, method: str) -> None:  # type: ignore[no-untyped-def]
    """A line within the wheel limits, started on it: every baseline holds the velocity, so the
    error stays at rounding level until the reference stops at its end."""
    if method == "ipopt":
        _ipopt()
    if method == "cvxpy":
        _cvxpy()
    line = _line()
    sim = simulate(imoro, line, "reference", make_planner=planner_factory(method))
    err = np.hypot(*(sim.poses - sim.reference)[:, :2].T)
    cruise = sim.t.size - 1 - imoro.K - 2  # before the horizon sees the stop
    assert np.max(err[:cruise]) < 1e-6
    assert np.allclose(sim.nu[1:cruise], [1.2, 0.6, 0.0], atol=1e-5)
    parts = [s.split(":") for s in sim.status[1:]]
    assert parts[0][0] == "hold" and all(p[0] == "warm" for p in parts[1:])
    assert all(p[1] in ("converged", "max_iterations") for p in parts)
    assert all(p[2].split()[0] == method for p in parts)


def test_step_interface(imoro) -> None:  # type: ignore[no-untyped-def]
    """nu (K+1, 3) starting at the current velocity, angles aligned with the command."""
    planner = ELMPC(imoro, np.array([1.0, 0.0, 0.0]))
    pose = np.zeros(3)
    ref = np.column_stack([0.01 * np.arange(imoro.K + 1), np.zeros((imoro.K + 1, 2))])
    for _ in range(3):
        before = planner.nu0.copy()
        res = planner.step(pose, ref)
        assert res.nu.shape == (imoro.K + 1, 3) and res.angles.shape == (imoro.N,)
        assert np.array_equal(res.nu[0], before)
        assert np.array_equal(planner.nu0, res.nu[1])
        z = imoro.H @ res.nu[1]
        across = -np.sin(res.angles) * z[:, 0] + np.cos(res.angles) * z[:, 1]
        assert np.max(np.abs(across)) < 1e-12
        assert res.solve_ms > 0 and res.iterations == 1
        pose = integrate(pose, before, imoro.tau)
        ref = ref + np.array([0.01, 0.0, 0.0])


def test_elmpc_plan_through_the_cli(tmp_path: Path) -> None:
    """swmr plan --method elmpc writes a plan that swmr check audits (a line it can follow)."""
    ref = tmp_path / "line.csv"
    line = _line(0.3)
    ref.write_text(
        "t,x,y,psi\n" + "\n".join(",".join(repr(float(v)) for v in r) for r in line) + "\n"
    )
    out = tmp_path / "p.csv"
    layout = str(Path(__file__).resolve().parents[1] / "layouts" / "imoro.toml")
    code, text = run_cli(
        "plan",
        layout,
        "--ref",
        str(ref),
        "--method",
        "elmpc",
        "--start",
        "reference",
        "-o",
        str(out),
    )
    assert code == 0, text
    code, text = run_cli("check", layout, str(out))
    assert code == 0, text
    js = tmp_path / "p.json"
    args = ["plan", layout, "--ref", str(ref), "--method", "elmpc", "--start", "reference"]
    code, text = run_cli(*args, "-o", str(js))
    assert code == 0, text
    assert json.loads(js.read_text())["header"]["method"] == "elmpc"
    code, text = run_cli("check", layout, str(js))
    assert code == 0, text


def test_elmpc_plan_refuses_other_terms(tmp_path: Path) -> None:
    layout = str(Path(__file__).resolve().parents[1] / "layouts" / "rover6.toml")
    code, text = run_cli(
        "plan", layout, "--ref", str(REF), "--method", "elmpc", "-o", str(tmp_path / "p.csv")
    )
    assert code == 2
    assert len(text.strip().splitlines()) == 1 and "rover6.toml" in text and "constraints[" in text
    assert not (tmp_path / "p.csv").exists()


@pytest.fixture(scope="module")
def proposed_metrics(imoro, paper) -> dict[int, float]:  # type: ignore[no-untyped-def]
    """Metric (21) of proposed at 1 and 3 iterations on the paper scenario's first 0.3 s."""
    # the baselines solve P^K with eq. (19): proposed with the same prediction
    return {
        it: simulate(
            imoro.with_settings(max_iterations=it, prediction="first_order"),
            paper[:31],
            "reference",
        ).metric(Q, R)
        for it in (1, 3)
    }


def test_paper_scenario_metrics(imoro, paper, proposed_metrics, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """On the paper scenario (the first 0.3 s), e-LMPC's metric (21) is within 1 % of proposed
    at 3 iterations and SLSQP's within 2 %; proposed refines and its plan passes swmr check."""
    short = paper[:31]
    assert proposed_metrics[3] < proposed_metrics[1]
    for make, rel in ((ELMPC, 0.01), (elmpc2, 0.01), (SLSQP, 0.02)):
        assert simulate(imoro, short, "reference", make_planner=make).metric(Q, R) == (
            pytest.approx(proposed_metrics[3], rel=rel)
        )
    check_simulation(imoro, simulate(imoro, short, "reference"), tmp_path / "proposed.csv")


def test_ipopt_metric_near_proposed(imoro, paper, proposed_metrics) -> None:  # type: ignore[no-untyped-def]
    """IPOPT's local optimum of P^K: metric (21) within 1 % of proposed at 3 iterations."""
    ipopt = simulate(imoro, paper[:31], "reference", make_planner=_ipopt()).metric(Q, R)
    assert ipopt == pytest.approx(proposed_metrics[3], rel=0.01)


def test_cvxpy_is_the_same_subproblem(imoro, paper) -> None:  # type: ignore[no-untyped-def]
    """CVXPY + Clarabel on the subproblem (17): metric (21) within 0.05 % of proposed running
    the paper's Algorithm 1 (no step extension, no cost tolerance) at each iteration count."""
    make = _cvxpy()
    for it in (1, 3):
        model = imoro.with_settings(
            max_iterations=it, step_extension=1.0, cost_tolerance=0.0, prediction="first_order"
        )
        sim = simulate(model, paper[:31], "reference", make_planner=make)
        own = simulate(model, paper[:31], "reference").metric(Q, R)
        assert sim.metric(Q, R) == pytest.approx(own, rel=5e-4)


def test_elmpc_breaks_the_linearised_speed_limit(imoro, paper) -> None:  # type: ignore[no-untyped-def]
    """The wheel-speed cone enters e-LMPC only linearised at the warm start, so its executed
    commands exceed 5 m/s on the paper scenario, which the proposed planner never does."""
    sim = simulate(imoro, paper, "reference", make_planner=ELMPC)
    speed = np.hypot(*np.moveaxis((sim.nu @ imoro.wheel_map).reshape(-1, imoro.N, 2), 2, 0))
    assert 5.0 < speed.max() < 5.01
    proposed = simulate(imoro, paper, "reference")
    z = (proposed.nu @ imoro.wheel_map).reshape(-1, imoro.N, 2)
    assert np.hypot(z[..., 0], z[..., 1]).max() <= 5.0
