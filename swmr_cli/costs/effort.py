"""``effort``: penalise wheel ground speeds and increments (an energy-like regulariser)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import Field

from ..expressions import Affine, Horizon, Square
from ..terms import CostTerm, TermOptions

Weight = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]


class EffortOptions(TermOptions):
    """Options of ``effort``.

    Attributes:
        wheel: Weight of sum_n ||z_n^k||^2 [s^2/m^2].
        r: Weights of the increments u^k.
    """

    wheel: Weight = 0.01
    r: tuple[Weight, Weight, Weight] = (0.0, 0.0, 0.0)


class Effort(CostTerm):
    """sum_k sum_n wheel * ||H_n nu^k||^2 + u_k' R u_k."""

    Options = EffortOptions
    options: EffortOptions

    def squares(self, h: Horizon) -> Sequence[Square]:
        # the wheel rows depend on K only (nu^k has no constant for k >= 1): build them once
        cache: dict[int, tuple[Affine, np.ndarray, np.ndarray]] = self.__dict__.setdefault(
            "_cache", {}
        )
        if h.K not in cache:
            wheels = Affine.vstack([h.wheel(n, k) for k in range(1, h.K + 1) for n in range(h.N)])
            o = self.options
            cache[h.K] = (wheels, np.full(wheels.size, o.wheel), np.tile(np.asarray(o.r), h.K))
        wheels, w, r = cache[h.K]
        return [Square(wheels, w), Square(h.increments(), r)]
