"""First iterates while the robot moves: warm, hold, brake, steer."""

from __future__ import annotations

import numpy as np

from ...status import First
from .held import brake_profile, nearest_hold, scaled_hold
from .period import FirstIterate, Period, Strategy, _candidate_start


def warm(p: Period) -> FirstIterate | None:
    """The previous plan shifted by one period, its last velocity repeated."""
    prev = p.state.previous
    if prev is None:
        return None
    return _candidate_start(p, First.WARM, np.concatenate([prev[1:], prev[-1:]]))


def hold(p: Period) -> FirstIterate | None:
    """The current velocity held over the horizon (feasible whenever nu^0 meets the terms)."""
    return _candidate_start(p, First.HOLD, np.repeat(p.state.nu0[None], p.model.K, axis=0))


def brake(p: Period) -> FirstIterate | None:
    """nu^0 itself breaks a limit: slow down along it (keeps every wheel's heading)."""
    s = p.state
    directions = s.directions(s.wheels(s.nu0))
    step = p.step_for(directions)
    # nu^0 held is what failed: try it scaled down at once, then the best profile along it
    # (one small problem covers every ramp), and the fixed ramps only if that fails
    init = scaled_hold(p, s.nu0, step, directions, slopes=(1.0,), skip_full=True)
    if init is None:
        before = len(p.failures)
        init = brake_profile(p, step, directions)
        if init is None and len(p.failures) > before:  # not solved, so not known infeasible
            init = scaled_hold(p, s.nu0, step, directions, skip_full=True)
    return None if init is None else FirstIterate(First.BRAKE, init, step, directions)


def steer(p: Period) -> FirstIterate | None:
    """Slowing down along nu^0 is not enough (e.g. drifting into a keep-out under an
    acceleration limit): the nearest velocity, held, that steers the wheels by at most
    delta/2 and meets every term."""
    s = p.state
    directions = s.directions(s.wheels(s.nu0))
    step = p.step_for(directions)
    init = nearest_hold(p, step, directions)
    return None if init is None else FirstIterate(First.STEER, init, step, directions)


#: The strategies tried, in order, when the robot moves.
MOVING: tuple[Strategy, ...] = (warm, hold, brake, steer)
