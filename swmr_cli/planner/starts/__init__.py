"""First iterates of a period: the strategy chain (moving: warm, warm_brake, hold, brake, steer;
at rest: a drive-off or turning in place; else a stop)."""

from __future__ import annotations

import numpy as np

from ...status import First, Outcome
from .moving import MOVING
from .period import FirstIterate, Period, _broken, infeasible_detail
from .rest import from_rest


def first_iterate(p: Period) -> FirstIterate:
    """The first strategy that has a feasible first iterate, in the documented order.

    Moving: warm, warm_brake (under a force limit), hold, brake, steer; otherwise a stop
    (``infeasible``). At rest: :func:`from_rest`.
    """
    if not np.count_nonzero(p.state.moving):
        return from_rest(p)
    for strategy in MOVING:
        start = strategy(p)
        if start is not None:
            return start
    # Nothing feasible (e.g. a keep-out the last prediction missed): command a stop, as an
    # emergency stop would, and flag the row with the limits that made it so.
    # A solver failure on the way is named: the stop may not be the limits' fault.
    why = p.failures[0] if p.failures else None
    stop = np.zeros((p.model.K, 3))
    held = np.repeat(p.state.nu0[None], p.model.K, axis=0)
    broken = infeasible_detail(_broken(p, held) + _broken(p, stop), why)
    return FirstIterate(First.INFEASIBLE, stop, None, None, Outcome.STOP, broken)
