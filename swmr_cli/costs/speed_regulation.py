"""``speed_regulation``: track a desired chassis velocity over the horizon."""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from typing import Annotated

import numpy as np
from pydantic import Field

from ..expressions import Horizon, Square
from ..terms import CostTerm, TermOptions

Weight = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]


class SpeedRegulationOptions(TermOptions):
    """Options of ``speed_regulation``.

    Attributes:
        velocity: Desired chassis velocity (vx, vy, omega) [m/s, m/s, rad/s].
        w: Weights of the velocity error.
        r: Weights of the increments u^k.
    """

    velocity: tuple[Finite, Finite, Finite]
    w: tuple[Weight, Weight, Weight] = (1.0, 1.0, 1.0)
    r: tuple[Weight, Weight, Weight] = (0.01, 0.01, 0.01)


class SpeedRegulation(CostTerm):
    """sum_k (nu^k - v_d)' W (nu^k - v_d) + u_k' R u_k."""

    Options = SpeedRegulationOptions
    options: SpeedRegulationOptions

    def squares(self, h: Horizon) -> Sequence[Square]:
        w, r, target = self._data(h.K)
        return [Square(h.nus() - target, w), Square(h.increments(), r)]

    @lru_cache(maxsize=8)  # noqa: B019 - a term lives as long as its model
    def _data(self, K: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        o = self.options
        return (
            np.tile(np.asarray(o.w, float), K),
            np.tile(np.asarray(o.r, float), K),
            np.tile(np.asarray(o.velocity, float), K),
        )
