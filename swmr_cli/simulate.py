"""Closed loop over a reference: one planner step per control period, poses by eq. (19)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import ConfigError
from .kinematics import signed_speeds, wheel_velocities
from .model import Model
from .planner import Planner, StepResult
from .reference import window
from .terms import Array, Trajectory


@dataclass(frozen=True)
class Simulation:
    """An executed plan, one row per step k = 0..T (row 0 is the start).

    Attributes:
        t: Times t_k [s].
        poses: World poses (x, y, psi) at t_k [m, m, rad].
        nu: Chassis velocity nu^k, held over [t_k, t_k+1) [m/s, m/s, rad/s].
        angles: Steering angle per wheel [rad], shape (T+1, N).
        speeds: Signed ground speed per wheel along its heading [m/s].
        rates: (angle_k - angle_(k-1)) / tau [rad/s] (0 in row 0).
        reference: Reference poses at t_k.
        iterations, solve_ms, cost, status: Per row, from the step that planned nu^k.
        solver_ms, solver_iterations: Per row, Clarabel's wall time [ms] and interior-point
            iterations in that step.
        predictions: Planned nu^1..nu^K of each step, shape (T, K, 3).
    """

    t: Array
    poses: Array
    nu: Array
    angles: Array
    speeds: Array
    rates: Array
    reference: Array
    iterations: np.ndarray
    solve_ms: Array
    solver_ms: Array
    solver_iterations: np.ndarray
    cost: Array
    status: list[str]
    predictions: Array

    def metric(self, q: Array, r: Array) -> float:
        """Metric (21): sum over k = 1..T of e_k' Q e_k + u_k' R u_k."""
        e = self.poses[1:] - self.reference[1:]
        u = np.diff(self.nu, axis=0)
        return float(np.sum(e * e * q) + np.sum(u * u * r))


def integrate(pose: Array, nu: Array, tau: float) -> Array:
    """Pose after holding chassis velocity nu for tau (first order, as eq. 19)."""
    c, s = np.cos(pose[2]), np.sin(pose[2])
    return pose + tau * np.array([c * nu[0] - s * nu[1], s * nu[0] + c * nu[1], nu[2]])


def start_state(model: Model, samples: Array, start: str) -> tuple[Array, Array, Array | None]:
    """Initial (pose, nu0, angles) for ``start`` = ``rest`` (config's [initial]) or ``reference``.

    ``reference`` starts on the reference's first pose at its first finite-difference velocity
    with the wheels aligned to it (the paper's setting).
    """
    pose = samples[0, 1:4].copy()
    if start == "reference":
        d = (samples[1, 1:4] - samples[0, 1:4]) / model.tau
        c, s = np.cos(pose[2]), np.sin(pose[2])
        nu0 = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
        _check_start(
            model,
            pose,
            nu0,
            None,
            "the reference's first velocity",
            "slow the reference's start or use --start rest",
            "--start",
        )
        return pose, nu0, None
    nu0 = model.initial_velocity.copy()
    _check_start(
        model,
        pose,
        nu0,
        model.initial_angles,
        "initial.velocity",
        "lower [initial] velocity",
        "initial.velocity",
    )
    return pose, nu0, model.initial_angles


def _check_start(
    model: Model, pose: Array, nu0: Array, angles: Array | None, what: str, fix: str, field: str
) -> None:
    """A start state must itself be feasible: within every limit, wheels aligned."""
    z = wheel_velocities(nu0, model.positions)
    if angles is not None:
        speed = np.hypot(z[:, 0], z[:, 1])
        across = np.abs(-np.sin(angles) * z[:, 0] + np.cos(angles) * z[:, 1])
        bad = np.flatnonzero(across > 1e-9 + 1e-9 * speed)
        if bad.size:
            name = model.wheel_names[int(bad[0])]
            raise ConfigError(
                f"wheel {name!r} does not point along its velocity at the start; give angles "
                "aligned with initial.velocity, or omit initial.angles",
                field="initial.angles",
            )
    traj = Trajectory(nu0[None], np.zeros((1, 3)), pose[None], model.positions, model.tau)
    for index in range(len(model.constraints)):
        for ev in model.evaluate(index, traj):
            if np.any(ev.used > ev.limit):
                raise ConfigError(
                    f"{what} breaks {ev.name} ({float(np.max(ev.used)):.6g} > {ev.limit:.6g} "
                    f"{ev.unit}); {fix}",
                    field=field,
                )


def simulate(
    model: Model,
    samples: Array,
    start: str = "rest",
    progress: Callable[[int, int], None] | None = None,
    trace: list[object] | None = None,
    make_planner: Callable[[Model, Array, Array | None], Any] | None = None,
) -> Simulation:
    """Follow a resampled reference (rows t, x, y, psi on the tau grid) in closed loop.

    Args:
        model: The planner model.
        samples: Reference on the planner's grid, shape (T+1, 4).
        start: ``rest`` or ``reference``, see :func:`start_state`.
        progress: Called with (done, total) after every step.
        trace: Optional list receiving every iteration record of every step.
        make_planner: Builds the planner from (model, nu0, angles) instead of
            :class:`Planner` (e.g. a baseline of :mod:`swmr_cli.baselines` with the same
            ``step``, ``nu0`` and ``angles``).
    """
    T = samples.shape[0] - 1
    pose, nu0, angles0 = start_state(model, samples, start)
    planner = (make_planner or Planner)(model, nu0, angles0)
    poses = [pose]
    nus = [planner.nu0.copy()]
    angles = [planner.angles.copy()]
    results: list[StepResult] = []
    for k in range(T):
        res = planner.step(pose, window(samples, k, model.K), trace)
        pose = integrate(pose, nus[-1], model.tau)
        results.append(res)
        poses.append(pose)
        nus.append(res.nu[1].copy())
        angles.append(res.angles.copy())
        if progress is not None:
            progress(k + 1, T)
    nu = np.array(nus)
    ang = np.array(angles)
    z = wheel_velocities(nu, model.positions)
    rates = np.vstack([np.zeros((1, model.N)), np.diff(ang, axis=0) / model.tau])
    return Simulation(
        t=samples[:, 0].copy(),
        poses=np.array(poses),
        nu=nu,
        angles=ang,
        speeds=signed_speeds(z, ang),
        rates=rates,
        reference=samples[:, 1:4].copy(),
        iterations=np.array([0] + [r.iterations for r in results]),
        solve_ms=np.array([0.0] + [r.solve_ms for r in results]),
        solver_ms=np.array([0.0] + [r.solver_ms for r in results]),
        solver_iterations=np.array([0] + [r.solver_iterations for r in results]),
        cost=np.array([0.0] + [r.cost for r in results]),
        status=["start"] + [r.status for r in results],
        predictions=np.array([r.nu[1:] for r in results]).reshape(T, model.K, 3),
    )
