"""``acceleration``: ||u^k|| <= a_max * tau on every increment of the horizon."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import PositiveFloat

from ..expressions import Affine, Cone, Horizon, soc, soc_batch
from ..terms import ConstraintTerm, Evaluation, TermOptions, Trajectory, Unit


class AccelerationOptions(TermOptions):
    """Options of ``acceleration``.

    Attributes:
        max: Bound on ||(ax, ay, alpha)|| of the chassis velocity's increments per second
            (mixed units, as the paper's eq. 10b; the chassis-frame change, without the
            rotating frame's omega x v: no physics of mass or traction. For a real robot's
            limit use ``module_force``) [m/s^2, rad/s^2].
    """

    max: Annotated[PositiveFloat, Unit("m/s^2|rad/s^2")]


class Acceleration(ConstraintTerm):
    """Bound the chassis acceleration: ||nu^k - nu^(k-1)|| <= max * tau (the paper's setting;
    for traction and motor limits see ``module_force``)."""

    Options = AccelerationOptions
    time_varying = True
    options: AccelerationOptions

    def cones(self, h: Horizon) -> Sequence[Cone]:
        # u^1 carries -nu^0, so the block changes every period; its matrix does not: build it
        # once per horizon and only refresh the constant.
        cache: dict[int, Cone] = self.__dict__.setdefault("_cache", {})
        if h.K not in cache:
            t = Affine.constant(np.array([self.options.max * h.tau]), h.n)
            cache[h.K] = soc_batch([soc(t, h.u(k)) for k in range(1, h.K + 1)])
        block = cache[h.K]
        c = block.expr.c.copy()
        c[1:4] = -h.nu0  # rows t, u^1 of the first cone
        return [Cone("soc", Affine(block.expr.M, c), block.dim)]

    def relaxed(self, factor: float) -> Acceleration:
        """The same term with ``max`` times ``factor``."""
        options = self.options.model_copy(update={"max": self.options.max * factor})
        return Acceleration(options, self.positions, self.wheel_names)

    def evaluate(self, traj: Trajectory) -> Sequence[Evaluation]:
        acc = np.linalg.norm(traj.u, axis=1) / traj.tau
        return [Evaluation("acceleration", acc, self.options.max, "m/s^2|rad/s^2")]
