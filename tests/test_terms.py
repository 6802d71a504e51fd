"""Built-in constraint and cost terms change plans the way their equations say."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from swmr_cli.closed_loop import Simulation, simulate
from swmr_cli.kinematics import wheel_velocities
from swmr_cli.model.build import Model
from swmr_cli.references.samples import paper_bezier, resample

from .conftest import imoro_variant


def model(constraints: list[dict[str, Any]], cost: Any = None) -> Model:
    return imoro_variant([{"type": "wheel_speed", "max": 5.0}, *constraints], cost)


def run(m: Model, start: str = "rest") -> Simulation:
    return simulate(m, resample(paper_bezier(), m.tau), start)


def steering_ok(sim: Simulation, m: Model) -> bool:
    return bool(np.max(np.abs(sim.rates)) <= m.steer_rate)


@pytest.fixture(scope="module")
def free() -> Simulation:
    return run(model([]))


def test_chassis_linear_and_angular(free: Simulation) -> None:
    assert np.max(np.hypot(free.nu[:, 0], free.nu[:, 1])) > 1.5  # the limit will bind
    m = model([{"type": "chassis_velocity", "linear": 1.5, "angular": 3.0}])
    sim = run(m)
    assert np.max(np.hypot(sim.nu[:, 0], sim.nu[:, 1])) <= 1.5
    assert np.max(np.abs(sim.nu[:, 2])) <= 3.0
    assert steering_ok(sim, m)


def test_chassis_norm(free: Simulation) -> None:
    m = model([{"type": "chassis_velocity", "max": 2.0}])
    sim = run(m)
    assert np.max(np.linalg.norm(sim.nu, axis=1)) <= 2.0


def test_acceleration(free: Simulation) -> None:
    acc_free = np.linalg.norm(np.diff(free.nu, axis=0), axis=1) / 0.01
    assert acc_free.max() > 30.0
    m = model([{"type": "acceleration", "max": 30.0}])
    sim = run(m)
    acc = np.linalg.norm(np.diff(sim.nu, axis=0), axis=1) / 0.01
    assert acc.max() <= 30.0
    assert steering_ok(sim, m)
    assert np.linalg.norm(sim.poses[-1, :2] - sim.poses[0, :2]) > 0.5  # and it still drives


def test_velocity_direction(free: Simulation) -> None:
    m = model([{"type": "velocity_direction", "wheel": "rl", "beta": [1.0, 0.0]}])
    z_free = wheel_velocities(free.nu, m.positions)[:, 1]
    assert np.min(z_free @ np.array([1.0, 0.0])) < -1.0  # unconstrained, rl rolls back
    sim = run(m)
    z = wheel_velocities(sim.nu, m.positions)[:, 1]
    assert np.min(z @ np.array([1.0, 0.0])) >= 0.0


def test_velocity_direction_unknown_wheel() -> None:
    with pytest.raises(Exception, match="not in the layout") as info:
        model([{"type": "velocity_direction", "wheel": "zz", "beta": [1.0, 0.0]}])
    assert getattr(info.value, "field", "") == "constraints[1]"


def test_speed_regulation_reaches_the_target_velocity() -> None:
    m = model([], {"type": "speed_regulation", "velocity": [1.0, 0.5, 0.5]})
    sim = run(m)
    assert np.allclose(sim.nu[-1], [1.0, 0.5, 0.5], atol=1e-2)
    assert steering_ok(sim, m)


def test_effort_lowers_wheel_speeds(free: Simulation) -> None:
    costs = [{"type": "tracking"}, {"type": "effort", "wheel": 0.5}]
    m = model([], costs)
    sim = run(m)
    speeds = np.abs(sim.speeds).mean()
    assert speeds < np.abs(free.speeds).mean()
    assert steering_ok(sim, m)


ALL_TERMS: list[dict[str, Any]] = [
    {"type": "chassis_velocity", "max": 1.5, "linear": 1.2, "angular": 2.0},
    {"type": "acceleration", "max": 20.0},
    {"type": "velocity_direction", "wheel": "fr", "beta": [1.0, 0.5]},
]


@pytest.mark.parametrize("seed", range(20))
def test_fast_checks_agree_with_evaluate(seed: int) -> None:
    """A term's ``satisfied`` (the planner's check) accepts exactly what its evaluations accept,
    also at the margin's edge and with NaN."""
    from swmr_cli.terms import ConstraintTerm, Trajectory

    rng = np.random.default_rng(seed)
    m = model(ALL_TERMS)
    margin = 1e-9
    for index, term in enumerate(m.constraints):
        nu = rng.normal(scale=1.0, size=(6, 3))
        u = np.diff(nu, axis=0, prepend=np.zeros((1, 3)))
        traj = Trajectory(nu, u, np.zeros((6, 3)), m.positions, m.tau)
        evs = m.evaluate(index, traj)
        worst = (
            max(float(np.max(ev.used)) / ev.limit for ev in evs if ev.limit > 0)
            if any(ev.limit > 0 for ev in evs)
            else 1.0
        )
        # scale the trajectory so its worst use lands on, just inside or just outside the edge
        for target in (1.0 - margin, 1.0 - 2 * margin, 1.0 - margin / 2, 1.0, 0.5, 2.0):
            scale = target / worst
            t = Trajectory(nu * scale, u * scale, np.zeros((6, 3)), m.positions, m.tau)
            expected = ConstraintTerm.satisfied(term, t, margin)
            assert term.satisfied(t, margin) is expected, (type(term).__name__, target)
        bad = nu.copy()
        bad[2, 0] = np.nan
        t = Trajectory(bad, np.diff(bad, axis=0, prepend=0), np.zeros((6, 3)), m.positions, m.tau)
        assert not term.satisfied(t, margin)
        assert not ConstraintTerm.satisfied(term, t, margin)


def test_default_check_is_the_evaluations_with_margin() -> None:
    """The base-class check reads ``used <= limit - margin * |limit|`` off the evaluations."""
    from swmr_cli.terms import ConstraintTerm, Trajectory

    m = model([])
    term = m.constraints[0]  # wheel_speed, max 5 m/s
    nu = np.zeros((3, 3))
    for speed, ok in ((5.0, False), (5.0 * (1 - 2e-9), True), (5.0 * (1 - 0.5e-9), False)):
        nu[1, 0] = speed  # every wheel at this speed on row 1
        traj = Trajectory(nu, nu, np.zeros((3, 3)), m.positions, m.tau)
        assert ConstraintTerm.satisfied(term, traj, 1e-9) is ok, speed
        assert term.satisfied(traj, 1e-9) is ok, speed
