"""How the proposed planner's step grows with the horizon K and the number of wheels N."""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import numpy as np

from ..closed_loop import Simulation, simulate
from ..model.build import Model
from ..terms import Array
from .measures import measure
from .methods import Config

#: Horizons and wheel counts of ``--scaling``.
SCALING_K: tuple[int, ...] = (6, 12, 25, 50)


SCALING_N: tuple[int, ...] = (3, 4, 6, 8)


def polygon_model(model: Model, count: int, radius: float) -> Model:
    """``model``'s limits, cost, planner settings and wheel_speed terms on ``count`` wheels
    spaced evenly on a circle of ``radius`` [m]."""
    from dataclasses import replace

    from ..constraints.wheel_speed import WheelSpeed
    from ..kinematics import characteristic_matrices

    phase = math.pi / count
    angles = phase + 2 * math.pi * np.arange(count) / count
    positions = radius * np.column_stack([np.cos(angles), np.sin(angles)])
    names = tuple(f"w{i}" for i in range(count))
    terms = tuple(
        WheelSpeed(t.options, positions, names)
        for t in model.constraints
        if isinstance(t, WheelSpeed)
    )
    return replace(
        model,
        name=f"{model.name}-{count}",
        wheel_names=names,
        positions=positions,
        H=characteristic_matrices(positions),
        constraints=terms,
        initial_angles=None,
        constraint_refs=(),
    )


def growth_exponent(sizes: Sequence[int], ms: Sequence[float]) -> float:
    """Least-squares slope of log(ms) against log(size): time ~ size^slope."""
    slope = np.polyfit(np.log(np.asarray(sizes, float)), np.log(np.asarray(ms, float)), 1)[0]
    return float(slope)


def run_scaling(
    model: Model,
    samples: Array,
    start: str,
    iterations: int,
    repeat: int,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Median step time of ``proposed`` over :data:`SCALING_K` (this layout) and
    :data:`SCALING_N` (wheels on a circle, see :func:`polygon_model`), with the fitted
    growth exponents."""
    base = model.with_settings(max_iterations=iterations)
    radius = float(np.mean(np.hypot(model.positions[:, 0], model.positions[:, 1])))
    runs: dict[Config, Callable[[], Simulation]] = {}
    sized: dict[Config, tuple[str, int]] = {}
    for K in SCALING_K:
        c = Config(f"K={K}", None)
        mk = base.with_settings(K=K)
        runs[c] = partial(simulate, mk, samples, start)
        sized[c] = ("K", K)
    for N in SCALING_N:
        c = Config(f"N={N}", None)
        mn = polygon_model(base, N, radius)
        runs[c] = partial(simulate, mn, samples, start)
        sized[c] = ("N", N)
    _, times = measure(runs, repeat, progress)
    out: dict[str, Any] = {"iterations": iterations, "wheel_radius": radius}
    for axis, fixed in (("K", f"N = {model.N}"), ("N", f"K = {model.K}")):
        points = [(size, float(np.median(times[c]))) for c, (a, size) in sized.items() if a == axis]
        out[axis] = {
            "fixed": fixed,
            "sizes": [p[0] for p in points],
            "median_ms": [p[1] for p in points],
            "exponent": growth_exponent([p[0] for p in points], [p[1] for p in points]),
        }
    return out
