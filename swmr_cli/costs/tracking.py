"""``tracking``: the trajectory tracking cost of eq. (18) with the prediction of eq. (19)."""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from typing import Annotated

import numpy as np
from pydantic import Field

from ..expressions import Horizon, Square
from ..terms import CostTerm, TermOptions

Weight = Annotated[float, Field(ge=0.0)]


class TrackingOptions(TermOptions):
    """Options of ``tracking``.

    Attributes:
        q: Diagonal of Q, weights of the pose error (x, y, psi) [1/m^2, 1/m^2, 1/rad^2].
        r: Diagonal of R, weights of the increment u^k (vx, vy, omega).
    """

    q: tuple[Weight, Weight, Weight] = (30.0, 30.0, 1.0)
    r: tuple[Weight, Weight, Weight] = (0.3, 0.3, 0.3)


class Tracking(CostTerm):
    """sum_k e_k' Q e_k + u_k' R u_k over the horizon (eq. 18)."""

    Options = TrackingOptions
    options: TrackingOptions

    def squares(self, h: Horizon) -> Sequence[Square]:
        q, r = self._weights(h.K)
        return [Square(h.errors(), q), Square(h.increments(), r)]

    @lru_cache(maxsize=8)  # noqa: B019 - a term lives as long as its model
    def _weights(self, K: int) -> tuple[np.ndarray, np.ndarray]:
        q = np.tile(np.asarray(self.options.q, float), K)
        r = np.tile(np.asarray(self.options.r, float), K)
        return q, r
