"""First iterates while the robot moves: warm, warm_brake, hold, brake, steer."""

from __future__ import annotations

import numpy as np

from ...status import First, Outcome
from ..feasibility import is_feasible
from .held import RAMP_SLOPES, brake_profile, nearest_hold, scaled_hold
from .period import FirstIterate, Period, Strategy, _candidate_start


def warm(p: Period) -> FirstIterate | None:
    """The previous plan shifted by one period, its last velocity repeated."""
    prev = p.state.previous
    if prev is None:
        return None
    return _candidate_start(p, First.WARM, np.concatenate([prev[1:], prev[-1:]]))


#: Scales of the previous plan's last velocity tried as the shifted plan's new last step when
#: repeating it fails (a force limit: holding a turn needs its centripetal force): gentle
#: decelerations first, a stop last.
TAIL_SCALES = (0.999, 0.995, 0.99, 0.98, 0.95, 0.9, 0.8, 0.5, 0.0)


def warm_brake(p: Period) -> FirstIterate | None:
    """Under a force limit: the previous plan shifted by one period, its new last step its
    last velocity scaled down, first by 1 - 1/J (the first step of the braking profile the
    exact check held ahead of that plan: this candidate passes whenever the plan did and the
    state is the one it planned from, see docs/theory.md), then by :data:`TAIL_SCALES`."""
    prev = p.state.previous
    first = p.model.tail_scale
    if prev is None or first is None:
        return None
    for scale in (first, *TAIL_SCALES):
        start = _candidate_start(p, First.WARM, np.concatenate([prev[1:], scale * prev[-1:]]))
        if start is not None:
            return start
    return None


def hold(p: Period) -> FirstIterate | None:
    """The current velocity held over the horizon (feasible whenever nu^0 meets the terms)."""
    return _candidate_start(p, First.HOLD, np.repeat(p.state.nu0[None], p.model.K, axis=0))


def brake(p: Period) -> FirstIterate | None:
    """nu^0 itself breaks a limit: slow down along it (keeps every wheel's heading)."""
    s = p.state
    directions = s.directions(s.wheels(s.nu0))
    step = p.step_for(directions)
    # nu^0 held is what failed: try it scaled down at once, then the best profile along it
    # (one small problem covers every ramp), and the fixed ramps only if that fails. Under a
    # time budget the solver-free ramps come before the small problem: a feasible command
    # matters more than the best one
    init = scaled_hold(p, s.nu0, step, directions, slopes=(1.0,), skip_full=True)
    if init is None and p.deadline is not None:
        init = scaled_hold(p, s.nu0, step, directions, slopes=RAMP_SLOPES[1:], skip_full=True)
    if init is None:
        before = len(p.failures)
        init = brake_profile(p, step, directions)
        # not solved, so not known infeasible (under a budget the ramps were tried above)
        if init is None and len(p.failures) > before and p.deadline is None:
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
MOVING: tuple[Strategy, ...] = (warm, warm_brake, hold, brake, steer)


def budget_brake(p: Period) -> FirstIterate | None:
    """Periods on end without a solve (see :mod:`..budget`): the quickest ramp along nu^0
    down to rest, nu^k = max(0, 1 - slope k) nu^0 for the slopes of :data:`RAMP_SLOPES`
    (a stop at once first), that passes the exact check; None when none does (the caller
    keeps its plan). No solver: every step is a non-negative multiple of nu^0, so each
    wheel keeps its heading and the steering cones hold; the check decides the rest."""
    s, m = p.state, p.model
    directions = s.directions(s.wheels(s.nu0))
    step = p.step_for(directions)
    k = np.arange(1.0, m.K + 1.0)[:, None]
    for slope in RAMP_SLOPES:
        cand = np.maximum(0.0, 1.0 - slope * k) * s.nu0
        if is_feasible(m, step, directions, cand):
            return FirstIterate(First.BRAKE, cand, step, directions, Outcome.BUDGET_BRAKE)
    return None
