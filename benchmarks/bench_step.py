"""Time the planner step on the paper scenario: medians, share outside the solver, growth in K, N.

Run: python benchmarks/bench_step.py [--repeats 5]
"""

from __future__ import annotations

import argparse
import platform
import random
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path

import numpy as np

import swmr_cli.planner.stateful as planner_mod
from swmr_cli.backends import Backend, SolverOptions, default_backend
from swmr_cli.closed_loop import Simulation, simulate
from swmr_cli.model.build import Model, build_model
from swmr_cli.model.config import load_config, parse_config
from swmr_cli.planner.session import SubproblemSolver
from swmr_cli.program.structure import Structure
from swmr_cli.references.samples import paper_bezier, resample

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


@dataclass
class Figures:
    """Per-step samples of one configuration, pooled over rounds (first step of a run left out,
    it builds the solver)."""

    step: list[np.ndarray] = field(default_factory=list)
    solver: list[np.ndarray] = field(default_factory=list)
    ipm: list[np.ndarray] = field(default_factory=list)

    def add(self, sim: Simulation) -> None:
        self.step.append(sim.solve_ms[2:])
        self.solver.append(sim.solver_ms[2:])
        self.ipm.append(sim.solver_iterations[2:])

    @property
    def median_step(self) -> float:
        return float(np.median(np.concatenate(self.step)))

    @property
    def median_solver(self) -> float:
        return float(np.median(np.concatenate(self.solver)))

    @property
    def outside(self) -> float:
        """Median over steps of the share of the step spent outside the solver."""
        a, b = np.concatenate(self.step), np.concatenate(self.solver)
        return float(np.median((a - b) / a))

    @property
    def mean_ipm(self) -> float:
        return float(np.mean(np.concatenate(self.ipm)))


def measure(runs: dict[str, Callable[[], Simulation]], rounds: int) -> dict[str, Figures]:
    """Run every configuration once per round, in a shuffled order each round, so that a
    shared machine's drift in speed, and whatever one configuration leaves behind for the next
    (caches, garbage), hit all of them alike; each is run once untimed first."""
    for run in runs.values():
        run()
    out = {name: Figures() for name in runs}
    order = list(runs)
    rng = random.Random(0)
    for _ in range(rounds):
        rng.shuffle(order)
        for name in order:
            out[name].add(runs[name]())
    return out


def rebuilt(model: Model, samples: np.ndarray) -> Simulation:
    """Baseline: the same subproblems with the solver set up again for every solve."""
    original = planner_mod.SubproblemSolver

    def fresh(s: Structure, backend: Backend, options: SolverOptions) -> SubproblemSolver:
        return SubproblemSolver(s, backend, reuse=False, options=options)

    setattr(planner_mod, "SubproblemSolver", fresh)  # noqa: B010
    try:
        return simulate(model, samples, "reference")
    finally:
        setattr(planner_mod, "SubproblemSolver", original)  # noqa: B010


#: The solver the planner uses by default here (the compiled one when it was built).
SOLVER = default_backend().name


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeats", type=int, default=5, help="rounds (each runs 99 steps)")
    args = ap.parse_args()
    base = build_model(load_config(ROOT / "layouts" / "imoro.toml"))
    samples = resample(paper_bezier(), base.tau)
    print(f"# {platform.processor() or platform.machine()}, python {platform.python_version()}")
    print(f"# {args.repeats} rounds of 99 steps per configuration, in shuffled order per round")

    one = base.with_settings(max_iterations=1)
    three = base.with_settings(max_iterations=3)
    # the paper's setting (Euler plant, eq. 19), and in it the paper's Algorithm 1 as well
    setting = {"plant": "euler", "prediction": "first_order"}
    paper_one = one.with_settings(**setting)
    paper_alg = paper_one.with_settings(step_extension=1.0, cost_tolerance=0.0)
    paper = measure(
        {
            "one": lambda: simulate(one, samples, "reference"),
            "rebuilt": lambda: rebuilt(one, samples),
            "three": lambda: simulate(three, samples, "reference"),
            "paper-one": lambda: simulate(paper_one, samples, "reference"),
            "paper-alg": lambda: simulate(paper_alg, samples, "reference"),
        },
        args.repeats,
    )
    f1, fr, f3 = paper["one"], paper["rebuilt"], paper["three"]
    for name, label in (
        ("paper-one", "paper's setting (--plant euler --prediction first_order)"),
        ("paper-alg", "paper's setting and Algorithm 1 (no extension, no cost tolerance)"),
    ):
        f = paper[name]
        print(
            f"{label}, 1 iteration: median step {f.median_step:.3f} ms, {SOLVER} "
            f"{f.median_solver:.3f} ms, outside {SOLVER} {100 * f.outside:.1f}%"
        )
    print(
        f"paper scenario, 1 iteration: median step {f1.median_step:.3f} ms, "
        f"{SOLVER} {f1.median_solver:.3f} ms, outside {SOLVER} {100 * f1.outside:.1f}% "
        f"(median per step), {f1.mean_ipm:.2f} interior-point iterations per step"
    )
    print(
        f"baseline (solver rebuilt per solve): median step {fr.median_step:.3f} ms; "
        f"update path is {fr.median_step / f1.median_step:.2f}x faster"
    )
    print(
        f"paper scenario, 3 iterations: median step {f3.median_step:.3f} ms, "
        f"{SOLVER} {f3.median_solver:.3f} ms"
    )

    horizons = (6, 12, 25, 50)
    models = {K: one.with_settings(K=K) for K in horizons}
    growth = measure(
        {str(K): partial(simulate, models[K], samples, "reference") for K in horizons},
        max(1, args.repeats // 2),
    )
    print("\ngrowth in K (N = 4, 1 iteration)")
    print("  the last ratio divides out the solver's interior-point iteration count")
    g6 = growth["6"]
    for K in horizons:
        g = growth[str(K)]
        per_step = (g.median_step / K) / (g6.median_step / 6)
        per_ipm = (g.median_solver / K / g.mean_ipm) / (g6.median_solver / 6 / g6.mean_ipm)
        print(
            f"  K = {K:3d}: step {g.median_step:7.3f} ms  {SOLVER} {g.median_solver:7.3f} ms  "
            f"IPM iterations {g.mean_ipm:5.2f}  step/K vs K=6: {per_step:.2f}  "
            f"{SOLVER}/K per IPM iteration vs K=6: {per_ipm:.2f}"
        )

    counts = (3, 4, 6, 8)
    wheels = {N: polygon_model(one, N) for N in counts}
    growth = measure(
        {str(N): partial(simulate, wheels[N], samples, "reference") for N in counts},
        max(1, args.repeats // 2),
    )
    print("\ngrowth in N (K = 6, 1 iteration, wheels on a 0.37 m circle)")
    g3 = growth["3"]
    for N in counts:
        g = growth[str(N)]
        print(
            f"  N = {N}: step {g.median_step:7.3f} ms  {SOLVER} {g.median_solver:7.3f} ms  "
            f"step/N vs N=3: {(g.median_step / N) / (g3.median_step / 3):.2f}"
        )


if __name__ == "__main__":
    main()
