"""``tracking``: the trajectory tracking cost of eq. (18) with the prediction of eq. (19)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import Field

from ..expressions import Horizon, Square
from ..terms import CostTerm, TermOptions, Unit

Weight = Annotated[float, Field(ge=0.0)]


class TrackingOptions(TermOptions):
    """Options of ``tracking``.

    Attributes:
        q: Diagonal of Q, weights of the pose error (x, y, psi) [1/m^2, 1/m^2, 1/rad^2].
        r: Diagonal of R, weights of the increment u^k (vx, vy, omega).
    """

    q: Annotated[tuple[Weight, Weight, Weight], Unit("1/m^2, 1/m^2, 1/rad^2")] = (30.0, 30.0, 1.0)
    r: tuple[Weight, Weight, Weight] = (0.3, 0.3, 0.3)


class Tracking(CostTerm):
    """sum_k e_k' Q e_k + u_k' R u_k over the horizon (eq. 18)."""

    Options = TrackingOptions
    options: TrackingOptions

    def squares(self, h: Horizon) -> Sequence[Square]:
        # The error square is the same every period (the reference enters through the dynamics
        # of eq. 19), so it is built once per horizon; the increments carry -nu^0.
        cache: dict[int, tuple[Square, np.ndarray]] = self.__dict__.setdefault("_cache", {})
        if h.K not in cache:
            q = np.tile(np.asarray(self.options.q, float), h.K)
            r = np.tile(np.asarray(self.options.r, float), h.K)
            cache[h.K] = (Square(h.errors(), q), r)
        errors, r = cache[h.K]
        return [errors, Square(h.increments(), r)]
