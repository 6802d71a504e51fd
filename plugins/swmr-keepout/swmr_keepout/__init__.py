"""swmr-keepout: keep the robot centre inside a convex region of half-planes (a plugin example)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import Field

from swmr_cli.expressions import Affine, Cone, Horizon, nonneg
from swmr_cli.terms import ConstraintTerm, Evaluation, TermOptions, Trajectory

Finite = Annotated[float, Field(allow_inf_nan=False)]


class KeepInOptions(TermOptions):
    """Options of ``keepout``.

    Attributes:
        half_planes: Rows (a_x, a_y, c): the centre (x, y) must satisfy a_x x + a_y y <= c [m].
    """

    half_planes: Annotated[list[tuple[Finite, Finite, Finite]], Field(min_length=1)]


class KeepIn(ConstraintTerm):
    """Robot centre inside the intersection of half-planes at every predicted pose."""

    Options = KeepInOptions
    options: KeepInOptions
    time_varying = True  # the predicted poses move with the reference window

    def cones(self, h: Horizon) -> Sequence[Cone]:
        rows = []
        for ax, ay, c in self.options.half_planes:
            G = np.array([[ax, ay, 0.0]])
            for k in range(2, h.K + 1):  # xi^1 follows from nu^0, already commanded
                rows.append(c - (h.pose(k).__rmatmul__(G)))
        return [nonneg(Affine.vstack(rows))]

    def evaluate(self, traj: Trajectory) -> Sequence[Evaluation]:
        out = []
        for i, (ax, ay, c) in enumerate(self.options.half_planes):
            side = ax * traj.poses[:, 0] + ay * traj.poses[:, 1]
            side[: traj.fixed_rows] = -np.inf  # not this decision's to keep
            out.append(Evaluation(f"keepout[{i}]", side, c, "m"))
        return out
