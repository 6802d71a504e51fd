"""The planner's step on the compiled backend against the same step on Clarabel.

The paper scenario (layouts/imoro.toml, examples/paper_bezier.csv, ``--start reference``) at 1
and 3 iterations per period, on the native backend and on Clarabel, without a time budget:
``--rounds`` closed-loop runs of 100 steps per configuration, the configurations interleaved
in a shuffled order each round, every run on a new planner after ``warm_up()``. Reports per
configuration the median step (``solve_ms``), the median time inside the backend
(``solver_ms``) and outside it, and the ratio of Clarabel's median step to the native one's
(measured in the same run). ``--condition`` runs it all under an emulated robot computer
(see ``benchmarks/emulate.py``): ``quiet``, ``contend`` (``--busy`` spinning processes on the
same core) or ``share:F`` (a cgroup limiting the CPU to the fraction F of one core).

Run: python benchmarks/step_backends.py [--rounds 15] [--condition quiet|contend|share:0.2]
     [--busy 1] [--layout layouts/imoro.toml]
"""

from __future__ import annotations

import argparse
import gc
import platform
import random
from pathlib import Path

import numpy as np
from emulate import condition, describe

import swmr_cli as swmr
from swmr_cli.backends import backend_by_name
from swmr_cli.closed_loop import start_state

ROOT = Path(__file__).resolve().parents[1]


def run(model: swmr.Model, samples: np.ndarray, backend: str) -> list[tuple[float, float]]:
    """One closed loop on a new, warmed-up planner: (step, solver) [ms] per step."""
    pose, nu0, angles = start_state(model, samples, "reference")
    planner = swmr.Planner(model, nu0, angles, backend=backend_by_name(backend))
    planner.warm_up()
    out = []
    for k in range(samples.shape[0] - 1):
        res = planner.step(pose, swmr.window(samples, k, model.K))
        out.append((res.solve_ms, res.solver_ms))
        pose = swmr.integrate(pose, res.nu[0], model.tau)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--rounds", type=int, default=15, help="closed-loop runs per configuration")
    ap.add_argument("--condition", default="quiet", help="quiet, contend or share:F")
    ap.add_argument("--busy", type=int, default=1, help="contend: busy processes on the core")
    ap.add_argument("--layout", type=Path, default=ROOT / "layouts" / "imoro.toml")
    args = ap.parse_args()
    base = swmr.load_layout(args.layout)
    samples = swmr.resample(swmr.read_reference(ROOT / "examples" / "paper_bezier.csv"), base.tau)
    configs = [(b, it) for it in (1, 3) for b in ("native", "clarabel")]
    models = {it: base.with_settings(max_iterations=it, time_budget_ms=None) for it in (1, 3)}
    figures: dict[tuple[str, int], list[tuple[float, float]]] = {c: [] for c in configs}
    with condition(args.condition, args.busy):
        for backend, it in configs:  # an untimed run of each first
            run(models[it], samples, backend)
        rng = random.Random(0)
        order = list(configs)
        for _ in range(args.rounds):
            rng.shuffle(order)
            for backend, it in order:
                gc.collect()
                figures[(backend, it)] += run(models[it], samples, backend)
    print(
        f"# {platform.machine()}, python {platform.python_version()}, swmr {swmr.__version__}; "
        f"{args.layout.name}, paper reference, {args.rounds} runs of {samples.shape[0] - 1} "
        "steps per configuration, interleaved"
    )
    print(f"# {describe(args.condition, args.busy)}")
    print("| iterations | backend | step median [ms] | p99 | in the solver [ms] | outside [ms] |")
    print("|---|---|---|---|---|---|")
    medians = {}
    for backend, it in configs:
        a = np.array(figures[(backend, it)])
        step, solver = np.median(a[:, 0]), np.median(a[:, 1])
        medians[(backend, it)] = step
        outside = np.median(a[:, 0] - a[:, 1])
        p99 = np.percentile(a[:, 0], 99)
        print(f"| {it} | {backend} | {step:.3f} | {p99:.3f} | {solver:.3f} | {outside:.3f} |")
    for it in (1, 3):
        ratio = medians[("clarabel", it)] / medians[("native", it)]
        print(f"step on Clarabel / step on native, {it} iteration(s): {ratio:.2f}x")


if __name__ == "__main__":
    main()
