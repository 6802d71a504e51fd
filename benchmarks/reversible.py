"""Reversible wheels against directional cones: steering travel, metric (21), error, step time.

Run: python benchmarks/reversible.py [--repeats 3] [--layout layouts/imoro_reversible.toml]
    [--prediction first_order exact]

Each scenario runs with ``[robot] reversible = true`` and ``false`` on the same layout (so both
have the same limits, wheel_acceleration included), ``--start reference``, the closed loop of
``swmr plan`` (its plant: the default, exact), for each ``[planner] prediction``. Steering
travel is the sum of |angle change| per wheel over the run [rad]. Step times are medians over
``--repeats`` rounds, in a shuffled order per round, the first step of a run (which sets the
solver up) left out.
"""

from __future__ import annotations

import argparse
import platform
import random
from dataclasses import replace
from pathlib import Path

import numpy as np

from swmr_cli.closed_loop import Simulation, simulate
from swmr_cli.model.build import Model, build_model
from swmr_cli.model.config import load_config
from swmr_cli.references.generators import moving_icr, polyline
from swmr_cli.references.samples import resample

ROOT = Path(__file__).resolve().parents[1]
PREDICTIONS = ("first_order", "exact")


def back_and_forth(tau: float) -> np.ndarray:
    """0.4 m forward, back through the start and forward again along x in 1.5 s (the
    planner tests' reversal scenario)."""
    t = np.arange(0.0, 1.5 + 1e-9, tau)
    s = 0.4 * np.sin(2 * np.pi * t / 1.5)
    return np.column_stack([t, s, np.zeros_like(t), np.zeros_like(t)])


def scenarios(model: Model) -> dict[str, np.ndarray]:
    """Reference samples on the planner's grid, by name."""
    return {
        # swmr ref moving-icr: the ICR crosses the rear-right wheel (-0.3275, -0.1675) along x
        "moving-icr (rr)": resample(moving_icr(), model.tau),
        "back-and-forth 0.4 m": back_and_forth(model.tau),
        # swmr ref polyline --waypoints "0,0;0.6,0;0,0.1" --speed 0.5 --heading fixed
        "polyline doubling back": resample(
            polyline("0,0;0.6,0;0,0.1", speed=0.5, heading="fixed"), model.tau
        ),
    }


def figures(model: Model, sim: Simulation) -> dict[str, object]:
    """Steering travel per wheel, metric (21), max position error of one run."""
    cost = model.cost.options
    q = np.asarray(cost.q, dtype=float)  # type: ignore[attr-defined]
    r = np.asarray(cost.r, dtype=float)  # type: ignore[attr-defined]
    travel = np.abs(np.diff(sim.angles, axis=0)).sum(axis=0)
    err = np.hypot(*(sim.poses[:, :2] - sim.reference[:, :2]).T)
    stops = sum(s.endswith(":stop") for s in sim.status)
    return {"travel": travel, "metric": sim.metric(q, r), "error": err.max(), "stops": stops}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--layout", default=str(ROOT / "layouts" / "imoro_reversible.toml"))
    parser.add_argument(
        "--prediction", nargs="+", default=["first_order", "exact"], choices=PREDICTIONS
    )
    args = parser.parse_args()
    base = build_model(load_config(args.layout))
    models = {
        (pred, flag): replace(base, reversible=flag, prediction=pred)
        for pred in args.prediction
        for flag in (False, True)
    }
    refs = scenarios(base)
    runs = [(name, key) for name in refs for key in models]
    first = {run: simulate(models[run[1]], refs[run[0]], "reference") for run in runs}
    times: dict[tuple[str, tuple[str, bool]], list[float]] = {run: [] for run in runs}
    rng = random.Random(0)
    for _ in range(args.repeats):
        order = list(runs)
        rng.shuffle(order)
        for run in order:
            sim = simulate(models[run[1]], refs[run[0]], "reference")
            times[run].extend(sim.solve_ms[2:].tolist())  # row 0 is the start, row 1 setup
    print(f"# {platform.machine()}, python {platform.python_version()}, layout {args.layout}")
    print(f"# {args.repeats} rounds per configuration, shuffled; step times are medians")
    names = ", ".join(base.wheel_names)
    print(
        f"| scenario | prediction | reversible | steering travel [rad] ({names}) | "
        "metric (21) | max error [m] | stops | median step [ms] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name, (pred, flag) in runs:
        f = figures(models[(pred, flag)], first[(name, (pred, flag))])
        travel = " / ".join(f"{v:.3f}" for v in f["travel"])  # type: ignore[attr-defined]
        step = np.median(times[(name, (pred, flag))])
        print(
            f"| {name} | {pred} | {str(flag).lower()} | {travel} | {f['metric']:.5f} | "
            f"{f['error']:.4f} | {f['stops']} | {step:.3f} |"
        )


if __name__ == "__main__":
    main()
