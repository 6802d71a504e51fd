"""swmr-keepout: keep the robot centre inside a convex region of half-planes (a plugin example)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import Field

from swmr_cli.expressions import Cone, Horizon, nonneg
from swmr_cli.terms import ConstraintTerm, Evaluation, TermOptions, Trajectory, Unit

Finite = Annotated[float, Field(allow_inf_nan=False)]


class KeepInOptions(TermOptions):
    """Options of ``keepout``.

    Attributes:
        half_planes: Rows (a_x, a_y, c): the centre (x, y) must satisfy a_x x + a_y y <= c [m].
    """

    half_planes: Annotated[list[tuple[Finite, Finite, Finite]], Field(min_length=1), Unit("m")]


class KeepIn(ConstraintTerm):
    """Robot centre inside the intersection of half-planes at every predicted pose."""

    Options = KeepInOptions
    options: KeepInOptions
    time_varying = True  # the predicted poses move with the reference window

    def cones(self, h: Horizon) -> Sequence[Cone]:
        # one block for every half-plane and predicted pose xi^2..xi^K (xi^1 follows from
        # nu^0, already commanded): rows c - a' (x, y) >= 0
        planes = np.asarray(self.options.half_planes, dtype=float)  # (P, 3): a_x, a_y, c
        G = np.kron(np.eye(h.K - 1), np.column_stack([planes[:, :2], np.zeros(len(planes))]))
        later = h.poses()[slice(3, 3 * h.K)]
        return [nonneg(np.tile(planes[:, 2], h.K - 1) - later.__rmatmul__(G))]

    def evaluate(self, traj: Trajectory) -> Sequence[Evaluation]:
        out = []
        for i, (ax, ay, c) in enumerate(self.options.half_planes):
            side = ax * traj.poses[:, 0] + ay * traj.poses[:, 1]
            side[: traj.fixed_rows] = -np.inf  # not this decision's to keep
            out.append(Evaluation(f"keepout[{i}]", side, c, "m"))
        return out
