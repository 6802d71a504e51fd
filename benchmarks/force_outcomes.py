"""How Algorithm 1's periods end under ``module_force``: the paper's curve at 60 N.

benchmarks/imoro_module_force.toml (iMoro with a 60 N module force limit that binds on the
paper's curve), ``--start reference``, no time budget, one closed-loop run of 100 steps: the
outcome of every period (how many end ``kept``), the metric (21) and the largest position
error. Deterministic (no timing in it).

Run: python benchmarks/force_outcomes.py [--iterations N]
"""

from __future__ import annotations

import argparse
import collections
from pathlib import Path

import numpy as np

import swmr_cli as swmr
from swmr_cli.closed_loop import simulate

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--iterations", type=int, default=None, help="max_iterations (layout's: 3)")
    args = ap.parse_args()
    model = swmr.load_layout(ROOT / "benchmarks" / "imoro_module_force.toml")
    settings: dict[str, object] = {"time_budget_ms": None}
    if args.iterations is not None:
        settings["max_iterations"] = args.iterations
    model = model.with_settings(**settings)
    samples = swmr.resample(swmr.read_reference(ROOT / "examples" / "paper_bezier.csv"), model.tau)
    sim = simulate(model, samples, start="reference")
    outcomes = collections.Counter(sim.status[1:])
    q, r = np.array([30.0, 30.0, 1.0]), np.array([0.3, 0.3, 0.3])
    err = np.hypot(*(sim.poses[:, :2] - sim.reference[:, :2]).T)
    kept = sum(v for k, v in outcomes.items() if ":kept:" in f":{k}")
    print(f"# {len(sim.status) - 1} periods, max_iterations {model.max_iterations}")
    for name, count in sorted(outcomes.items()):
        print(f"{name}: {count}")
    print(f"kept: {kept}")
    print(f"metric (21): {sim.metric(q, r):.4f}, max position error: {1e3 * err.max():.1f} mm")


if __name__ == "__main__":
    main()
