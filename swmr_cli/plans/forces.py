"""The module forces a plan file carries (layouts with ``module_force``): per executed row, the
planner's split (:meth:`swmr_cli.constraints.module_force.ModuleForce.split`, the smallest max
module force) of the wrench of the step into that row."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from ..closed_loop import Rows, Simulation
from ..model.build import Model
from ..terms import Array, Trajectory


def _term(model: Model) -> object | None:
    """The layout's first ``module_force`` term, or None."""
    for term, kind in zip(model.constraints, model.constraint_types, strict=False):
        if kind == "module_force":
            return term
    return None


def row_forces(model: Model, previous_nu: Array, nu: Array) -> Array | None:
    """Module forces (n, N, 2) [N], chassis frame, of rows ``nu`` (n, 3) after the velocity
    ``previous_nu`` (the row before the first; row 0's own velocity for u = 0), or None when
    the layout has no ``module_force``."""
    term = _term(model)
    if term is None:
        return None
    prev = np.vstack([np.asarray(previous_nu, dtype=float)[None], nu[:-1]])
    traj = Trajectory(
        nu=nu, u=nu - prev, poses=np.zeros_like(nu), positions=model.positions, tau=model.tau
    )
    forces, _ = term.split(traj)  # type: ignore[attr-defined]
    return np.asarray(forces)


def force_columns(model: Model) -> Callable[[Rows], Array] | None:
    """The writer's module force columns for this layout (None without ``module_force``)."""
    if _term(model) is None:
        return None

    def forces(b: Rows) -> Array:
        out = row_forces(model, b.previous_nu, b.nu)
        assert out is not None
        return out

    return forces


def simulation_forces(model: Model, sim: Simulation) -> Array | None:
    """Module forces of every row of a run (row 0 with u = 0), or None."""
    return row_forces(model, sim.nu[0], sim.nu)
