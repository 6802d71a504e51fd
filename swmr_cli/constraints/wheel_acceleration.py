"""``wheel_acceleration``: ||H_n (nu^k - nu^(k-1))|| <= a_max * tau for every wheel and step."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import PositiveFloat

from ..expressions import Affine, Cone, Horizon, soc, soc_batch
from ..terms import ConstraintTerm, Evaluation, TermOptions, Trajectory, Unit


class WheelAccelerationOptions(TermOptions):
    """Options of ``wheel_acceleration``.

    Attributes:
        max: Largest change of any wheel's ground velocity per second, what its drive (and
            steering) can deliver [m/s^2]. A drive reversal from +v to -v needs 2 v / max [s].
    """

    max: Annotated[PositiveFloat, Unit("m/s^2")]


class WheelAcceleration(ConstraintTerm):
    """Bound every wheel's acceleration: ||z_n^k - z_n^(k-1)|| <= max * tau, z_n = H_n nu
    (a second-order cone per wheel and step, convex in nu)."""

    Options = WheelAccelerationOptions
    time_varying = True
    options: WheelAccelerationOptions

    def cones(self, h: Horizon) -> Sequence[Cone]:
        # The wheels of u^1 carry -H_n nu^0, so the block changes every period; its matrix does
        # not: build it once per horizon and refresh only the constant (the planner then
        # reuses the matrix's conversion: same object, same entries).
        cache: dict[int, tuple[Cone, np.ndarray, np.ndarray]] = self.__dict__.setdefault(
            "_cache", {}
        )
        if h.K not in cache:
            t = Affine.constant(np.array([self.options.max * h.tau]), h.n)
            cones = []
            for k in range(1, h.K + 1):
                u = h.u(k)
                for n in range(h.N):
                    dx, dy = self.positions[n]
                    H = np.array([[1.0, 0.0, -dy], [0.0, 1.0, dx]])
                    cones.append(soc(t, u.__rmatmul__(H)))
            # rows of H_n u^1 (step 1), and the wheels' lever arms (z_n = H_n nu: e_z x r_n)
            first = 3 * np.arange(h.N)[:, None] + np.array([1, 2])
            arms = np.column_stack([-self.positions[:, 1], self.positions[:, 0]])
            cache[h.K] = (soc_batch(cones), first, arms)
        block, first, arms = cache[h.K]
        nu0 = h.nu0
        c = block.expr.c.copy()
        c[first] = -(nu0[:2] + nu0[2] * arms)  # -z_n^0
        return [Cone("soc", Affine(block.expr.M, c), block.dim)]

    def relaxed(self, factor: float) -> WheelAcceleration:
        """The same term with ``max`` times ``factor``."""
        options = self.options.model_copy(update={"max": self.options.max * factor})
        return WheelAcceleration(options, self.positions, self.wheel_names)

    def _changes(self, traj: Trajectory) -> np.ndarray:
        """||H_n u^k|| / tau per row and wheel, shape (T, N) [m/s^2]."""
        u = traj.u
        d = self.positions
        dz = np.stack([u[:, 0:1] - u[:, 2:3] * d[:, 1], u[:, 1:2] + u[:, 2:3] * d[:, 0]], axis=-1)
        return np.asarray(np.hypot(dz[..., 0], dz[..., 1]) / traj.tau)

    def satisfied(self, traj: Trajectory, margin: float) -> bool:
        """All wheels at once, on the same numbers as :meth:`evaluate`."""
        limit = self.options.max
        return bool(np.maximum.reduce(self._changes(traj), axis=None) <= limit - margin * limit)

    def evaluate(self, traj: Trajectory) -> Sequence[Evaluation]:
        acc = self._changes(traj)
        return [
            Evaluation(f"wheel_acceleration[{name}]", acc[:, n], self.options.max, "m/s^2", name)
            for n, name in enumerate(self.wheel_names)
        ]
