"""The step-time cost of the force model: the paper scenario with and without ``module_force``.

layouts/imoro.toml against benchmarks/imoro_module_force.toml (the same robot with a 60 N
module force limit that binds on the paper's curve), both on the compiled backend at the
layout's 3 iterations, ``--start reference``, no time budget: ``--rounds`` closed-loop runs of
100 steps per layout, interleaved in a shuffled order, every run on a new warmed-up planner.
Reports the median and p90 step (``solve_ms``) per layout and the ratio of the medians, measured
in the same run.

Run: python benchmarks/force_step.py [--rounds 5]
"""

from __future__ import annotations

import argparse
import gc
import platform
import random
from pathlib import Path

import numpy as np
from step_backends import run

import swmr_cli as swmr

ROOT = Path(__file__).resolve().parents[1]
LAYOUTS = {
    "without": ROOT / "layouts" / "imoro.toml",
    "module_force": ROOT / "benchmarks" / "imoro_module_force.toml",
}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=5, help="closed-loop runs per layout")
    args = ap.parse_args()
    models = {
        name: swmr.load_layout(path).with_settings(time_budget_ms=None)
        for name, path in LAYOUTS.items()
    }
    samples = swmr.resample(
        swmr.read_reference(ROOT / "examples" / "paper_bezier.csv"), models["without"].tau
    )
    steps: dict[str, list[float]] = {name: [] for name in models}
    for model in models.values():  # an untimed run of each first
        run(model, samples, "native")
    rng = random.Random(0)
    order = list(models)
    for _ in range(args.rounds):
        rng.shuffle(order)
        for name in order:
            gc.collect()
            steps[name] += [s for s, _ in run(models[name], samples, "native")]
    print(
        f"# {platform.machine()}, python {platform.python_version()}, swmr {swmr.__version__}; "
        f"paper reference, {args.rounds} runs of {samples.shape[0] - 1} steps per layout"
    )
    print("| layout | step median [ms] | p90 [ms] |")
    print("|---|---|---|")
    med = {}
    for name, values in steps.items():
        a = np.array(values)
        med[name] = float(np.median(a))
        print(f"| {name} | {med[name]:.3f} | {np.percentile(a, 90):.3f} |")
    print(
        f"\nratio of medians (module_force / without): {med['module_force'] / med['without']:.2f}"
    )


if __name__ == "__main__":
    main()
