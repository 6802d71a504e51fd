"""``wheel_speed``: ||H_n nu^k|| <= z_max for every wheel and step (eq. 20b)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import PositiveFloat

from .. import kernels
from ..expressions import Affine, Cone, Horizon, soc, soc_batch
from ..terms import Array, ConstraintTerm, Evaluation, TermOptions, Trajectory, Unit


class WheelSpeedOptions(TermOptions):
    """Options of ``wheel_speed``.

    Attributes:
        max: Largest ground speed of any wheel [m/s].
    """

    max: Annotated[PositiveFloat, Unit("m/s")]


class WheelSpeed(ConstraintTerm):
    """Bound every wheel's ground speed (a second-order cone per wheel and step)."""

    time_varying = False
    Options = WheelSpeedOptions
    options: WheelSpeedOptions

    def cones(self, h: Horizon) -> Sequence[Cone]:
        limit = Affine.constant(np.array([self.options.max]), h.n)
        return [
            soc_batch([soc(limit, h.wheel(n, k)) for k in range(1, h.K + 1) for n in range(h.N)])
        ]

    def relaxed(self, factor: float) -> WheelSpeed:
        """The same term with ``max`` times ``factor``."""
        options = self.options.model_copy(update={"max": self.options.max * factor})
        return WheelSpeed(options, self.positions, self.wheel_names)

    def satisfied(self, traj: Trajectory, margin: float) -> bool:
        """All wheels at once, on the same numbers as :meth:`evaluate` (np.hypot is the C
        library's hypot, which the compiled kernel calls too)."""
        fastest = _fastest(traj.wheels())
        limit = self.options.max
        return bool(fastest <= limit - margin * limit)

    def evaluate(self, traj: Trajectory) -> Sequence[Evaluation]:
        z = traj.wheels()
        speed = np.hypot(z[..., 0], z[..., 1])
        return [
            Evaluation(f"wheel_speed[{name}]", speed[:, n], self.options.max, "m/s", name)
            for n, name in enumerate(self.wheel_names)
        ]


def _fastest(z: Array) -> float:
    """The largest wheel speed hypot(z_x, z_y) over z (..., 2) [m/s]; NaN if any is."""
    C = kernels.compiled
    if C is not None:
        try:
            return float(C.max_hypot(z))
        except kernels.REFUSED:  # not float64, not contiguous or empty: numpy below
            pass
    return float(np.maximum.reduce(np.hypot(z[..., 0], z[..., 1]), axis=None))
