"""Time the planner step on the paper scenario: medians, share outside Clarabel, growth in K, N.

Run: python benchmarks/bench_step.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import platform
from pathlib import Path

import numpy as np

import swmr_cli.planner as planner_mod
from swmr_cli.config import load_config, parse_config
from swmr_cli.model import Model, build_model
from swmr_cli.reference import paper_bezier, resample
from swmr_cli.simulate import simulate
from swmr_cli.solve import ConicSolver

ROOT = Path(__file__).resolve().parents[1]


def polygon_model(base: Model, count: int, radius: float = 0.37) -> Model:
    """The paper's limits and cost on ``count`` wheels on a circle."""
    phase = np.pi / count
    wheels = [
        {
            "name": f"w{i}",
            "position": [
                radius * np.cos(phase + 2 * np.pi * i / count),
                radius * np.sin(phase + 2 * np.pi * i / count),
            ],
        }
        for i in range(count)
    ]
    cfg = parse_config(
        {
            "robot": {"name": f"poly{count}", "wheels": wheels},
            "limits": {"steer_rate": base.steer_rate},
            "planner": {"tau": base.tau, "horizon": base.K, "max_iterations": 1, "rho": base.rho},
            "constraints": [{"type": "wheel_speed", "max": 5.0}],
        },
        "bench",
    )
    return build_model(cfg)


def measure(model: Model, samples: np.ndarray, repeats: int) -> tuple[float, float, float]:
    """Median step ms, median Clarabel ms, median share of the step outside Clarabel.

    The first step of each run (which builds the solver) is left out.
    """
    steps, solver = [], []
    for _ in range(repeats):
        sim = simulate(model, samples, "reference")
        steps.append(sim.solve_ms[2:])
        solver.append(sim.solver_ms[2:])
    a, b = np.concatenate(steps), np.concatenate(solver)
    return float(np.median(a)), float(np.median(b)), float(np.median((a - b) / a))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    base = build_model(load_config(ROOT / "layouts" / "imoro.toml"))
    samples = resample(paper_bezier(), base.tau)
    print(f"# {platform.processor() or platform.machine()}, python {platform.python_version()}")

    one = base.with_settings(max_iterations=1)
    measure(one, samples, 2)  # warm-up: caches, CPU clock, lazy imports
    step, clar, outside = measure(one, samples, args.repeats)
    print(
        f"paper scenario, 1 iteration, {args.repeats} x 99 steps: median step {step:.3f} ms, "
        f"Clarabel {clar:.3f} ms, outside Clarabel {100 * outside:.1f}% (median per step)"
    )

    # baseline in the same run: the same subproblems, Clarabel rebuilt for every solve
    original = planner_mod.ConicSolver
    planner_mod.ConicSolver = lambda s: ConicSolver(s, reuse=False)  # type: ignore[misc,assignment]
    try:
        rstep, _rclar, _ = measure(one, samples, args.repeats)
    finally:
        planner_mod.ConicSolver = original  # type: ignore[misc]
    print(
        f"baseline (solver rebuilt per solve): median step {rstep:.3f} ms; "
        f"update path is {rstep / step:.2f}x faster"
    )

    three = base.with_settings(max_iterations=3)
    step3, clar3, _ = measure(three, samples, args.repeats)
    print(f"paper scenario, 3 iterations: median step {step3:.3f} ms, Clarabel {clar3:.3f} ms")

    print("\ngrowth in K (N = 4, 1 iteration)")
    ref6 = step
    for K in (6, 12, 25, 50):
        s, c, _ = measure(one.with_settings(K=K), samples, max(1, args.repeats // 2))
        print(
            f"  K = {K:3d}: step {s:7.3f} ms  Clarabel {c:7.3f} ms  "
            f"step/K ratio vs K=6: {(s / K) / (ref6 / 6):.2f}"
        )
    print("\ngrowth in N (K = 6, 1 iteration, wheels on a 0.37 m circle)")
    per_wheel = {}
    for N in (3, 4, 6, 8):
        s, c, _ = measure(polygon_model(one, N), samples, max(1, args.repeats // 2))
        per_wheel[N] = s / N
        print(
            f"  N = {N}: step {s:7.3f} ms  Clarabel {c:7.3f} ms  "
            f"step/N ratio vs N=3: {per_wheel[N] / per_wheel[3]:.2f}"
        )


if __name__ == "__main__":
    main()
