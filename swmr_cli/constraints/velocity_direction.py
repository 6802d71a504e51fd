"""``velocity_direction``: beta' H_n nu^k >= 0 for one wheel (Section II-C)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import Field, model_validator

from ..expressions import Affine, Cone, Horizon, nonneg
from ..terms import ConstraintTerm, Evaluation, TermOptions, Trajectory

Finite = Annotated[float, Field(allow_inf_nan=False)]


class VelocityDirectionOptions(TermOptions):
    """Options of ``velocity_direction``.

    Attributes:
        wheel: Name of the wheel.
        beta: Direction (chassis frame) the wheel's velocity must not oppose.
    """

    wheel: str
    beta: tuple[Finite, Finite]

    @model_validator(mode="after")
    def _nonzero(self) -> VelocityDirectionOptions:
        if self.beta == (0.0, 0.0):
            raise ValueError("beta must not be the zero vector")
        return self


class VelocityDirection(ConstraintTerm):
    """Keep one wheel's ground velocity in the half-plane beta' z >= 0."""

    Options = VelocityDirectionOptions
    options: VelocityDirectionOptions
    time_varying = False

    def __init__(self, options: TermOptions, positions: np.ndarray, wheel_names: Sequence[str]):
        super().__init__(options, positions, wheel_names)
        if self.options.wheel not in self.wheel_names:
            raise ValueError(
                f"wheel {self.options.wheel!r} is not in the layout {self.wheel_names}; "
                "use one of those names"
            )
        self.index = self.wheel_names.index(self.options.wheel)
        self.beta = np.asarray(self.options.beta, dtype=float)

    def cones(self, h: Horizon) -> Sequence[Cone]:
        rows = [self.beta @ h.wheel(self.index, k) for k in range(1, h.K + 1)]
        return [nonneg(Affine.vstack(rows))]

    def evaluate(self, traj: Trajectory) -> Sequence[Evaluation]:
        z = traj.wheels()[:, self.index]
        name = self.options.wheel
        return [Evaluation(f"velocity_direction[{name}]", -(z @ self.beta), 0.0, "", name)]
