"""The bench run: every method on the same closed loop, interleaved rounds."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial

from ..baselines.factory import planner_factory
from ..closed_loop import Simulation, simulate
from ..model.build import Model
from ..terms import Array
from .measures import MethodResult, _refinability, evaluate, measure
from .methods import Config, _model_for, configs


def run_bench(
    model: Model,
    samples: Array,
    start: str,
    methods: Sequence[str],
    iterations: Sequence[int],
    repeat: int,
    progress: Callable[[str], None] | None = None,
) -> list[MethodResult]:
    """Run the bench on one scenario (methods already selected, see :func:`select_methods`)."""
    rows = configs(methods, iterations)
    runs: dict[Config, Callable[[], Simulation]] = {}
    for config in rows:
        make = planner_factory(config.method)
        m = _model_for(model, config)
        runs[config] = partial(simulate, m, samples, start, make_planner=make)
    first, times = measure(runs, repeat, progress)
    outcomes = [evaluate(model, c, first[c], times[c]) for c in rows]
    _refinability(outcomes)
    return outcomes
