"""``chassis_velocity``: ||nu^k|| <= v_max, or separate linear and angular limits."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Annotated

import numpy as np
from pydantic import PositiveFloat, model_validator

from ..expressions import Affine, Cone, Horizon, nonneg, soc, soc_batch
from ..terms import ConstraintTerm, Evaluation, TermOptions, Trajectory, Unit


class ChassisVelocityOptions(TermOptions):
    """Options of ``chassis_velocity``; give at least one limit.

    Attributes:
        max: Bound on ||(vx, vy, omega)|| as in the paper (mixed units, as eq. 10b).
        linear: Bound on ||(vx, vy)|| [m/s].
        angular: Bound on |omega| [rad/s].
    """

    max: Annotated[PositiveFloat, Unit("m/s|rad/s")] | None = None
    linear: Annotated[PositiveFloat, Unit("m/s")] | None = None
    angular: Annotated[PositiveFloat, Unit("rad/s")] | None = None

    @model_validator(mode="after")
    def _one_limit(self) -> ChassisVelocityOptions:
        if self.max is None and self.linear is None and self.angular is None:
            raise ValueError("give at least one of max, linear, angular")
        return self


class ChassisVelocity(ConstraintTerm):
    """Bound the chassis velocity at every step of the horizon."""

    time_varying = False
    Options = ChassisVelocityOptions
    options: ChassisVelocityOptions

    def cones(self, h: Horizon) -> Sequence[Cone]:
        o = self.options
        steps = range(1, h.K + 1)
        out: list[Cone] = []
        if o.max is not None:
            t = Affine.constant(np.array([o.max]), h.n)
            out.append(soc_batch([soc(t, h.nu(k)) for k in steps]))
        if o.linear is not None:
            t = Affine.constant(np.array([o.linear]), h.n)
            out.append(soc_batch([soc(t, h.nu(k)[0:2]) for k in steps]))
        if o.angular is not None:
            w = [h.nu(k)[2] for k in steps]
            out.append(nonneg(Affine.vstack([(-1.0) * e + o.angular for e in w])))
            out.append(nonneg(Affine.vstack([e + o.angular for e in w])))
        return out

    def relaxed(self, factor: float) -> ChassisVelocity:
        """The same term with every limit given times ``factor``."""
        o = self.options
        scaled = {k: None if v is None else v * factor for k, v in o.model_dump().items()}
        return ChassisVelocity(o.model_copy(update=scaled), self.positions, self.wheel_names)

    def evaluate(self, traj: Trajectory) -> Sequence[Evaluation]:
        o = self.options
        nu = traj.nu
        out: list[Evaluation] = []
        if o.max is not None:
            out.append(Evaluation("chassis_velocity", np.linalg.norm(nu, axis=1), o.max))
        if o.linear is not None:
            lin = np.hypot(nu[:, 0], nu[:, 1])
            out.append(Evaluation("chassis_velocity.linear", lin, o.linear, "m/s"))
        if o.angular is not None:
            ang = np.abs(nu[:, 2])
            out.append(Evaluation("chassis_velocity.angular", ang, o.angular, "rad/s"))
        return out
