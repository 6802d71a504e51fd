"""Clarabel settings for the planner's subproblems: time and metric (21) of each variant.

Runs the paper scenario (``--start reference``, 1 and 3 iterations) with each variant of the
settings in ``backends/clarabel_.py``, in interleaved shuffled rounds, and prints the median
wall time inside Clarabel per step, the median step, metric (21) and the interior-point
iterations; a variant is acceptable only if metric (21) is unchanged to 4 decimals.

Run: python benchmarks/clarabel_settings.py [--rounds 5]
"""

from __future__ import annotations

import argparse
import random
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

import swmr_cli as swmr
from swmr_cli.backends import clarabel_

ROOT = Path(__file__).resolve().parents[1]

VARIANTS: dict[str, dict[str, Any]] = {
    "as shipped": {},
    "no equilibration": {"equilibrate_enable": False},
    "equilibration 3 passes": {"equilibrate_max_iter": 3},
    "direct method qdldl": {"direct_solve_method": "qdldl"},
    "direct method faer": {"direct_solve_method": "faer"},
    "static regularisation 1e-7": {"static_regularization_constant": 1e-7},
    "no iterative refinement": {"iterative_refinement_enable": False},
    "refinement to 1e-6": {
        "iterative_refinement_reltol": 1e-6,
        "iterative_refinement_abstol": 1e-6,
    },
    "one refinement step": {"iterative_refinement_max_iter": 1},
}


def run(
    model: swmr.Model, ref: np.ndarray, change: dict[str, Any]
) -> tuple[float, float, float, float]:
    original: Callable[..., Any] = clarabel_._settings

    def patched(options: Any) -> Any:
        settings = original(options)
        if options.presolve is False:  # the planner's subproblems only
            for key, value in change.items():
                setattr(settings, key, value)
        return settings

    clarabel_._settings = patched  # type: ignore[assignment]
    try:
        sim = swmr.simulate(model, ref, "reference")
    finally:
        clarabel_._settings = original  # type: ignore[assignment]
    q, r = np.array(model.cost.options.q), np.array(model.cost.options.r)  # type: ignore[attr-defined]
    return (
        float(np.median(sim.solver_ms[2:])),
        float(np.median(sim.solve_ms[2:])),
        sim.metric(q, r),
        float(np.mean(sim.solver_iterations[2:])),
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    base = swmr.load_layout(ROOT / "layouts" / "imoro.toml")
    ref = swmr.resample(swmr.read_reference(ROOT / "examples" / "paper_bezier.csv"), base.tau)
    jobs = [(name, it) for name in VARIANTS for it in (1, 3)]
    out: dict[tuple[str, int], list[tuple[float, float, float, float]]] = {j: [] for j in jobs}
    rng = random.Random(0)
    for j in jobs:
        run(base.with_settings(max_iterations=j[1]), ref, VARIANTS[j[0]])  # untimed
    for _ in range(args.rounds):
        rng.shuffle(jobs)
        for name, it in jobs:
            model = base.with_settings(max_iterations=it)
            out[(name, it)].append(run(model, ref, VARIANTS[name]))
    for name in VARIANTS:
        for it in (1, 3):
            rows = np.array(out[(name, it)])
            solver, step, metric, ipm = np.median(rows, axis=0)
            print(
                f"{name:28s} {it} it: Clarabel {solver:.3f} ms  step {step:.3f} ms  "
                f"metric {metric:.4f}  IPM iterations {ipm:.2f}"
            )


if __name__ == "__main__":
    main()
