"""Time the module-force splits: the planner's (optimal_split cold and warm, certified_split with
a good hint, without one, and over a threshold) for K = 6, N = 4 and K = 50, N = 8, and the
audit's smallest_max_force on 1,000 rows. Medians of interleaved repeats (the machine is
shared and noisy: read the medians, not the means).

Run: python benchmarks/forces.py [--repeats 200]
"""

from __future__ import annotations

import argparse
import platform
import time
from collections.abc import Callable
from functools import partial

import numpy as np

from swmr_cli.audit.forces import smallest_max_force
from swmr_cli.planner.forces import ForceModel


def layout(N: int) -> np.ndarray:
    """An FRC-sized rectangle for N = 4, else N modules on an ellipse (0.35 m x 0.28 m)."""
    if N == 4:
        a, b = 0.3, 0.25
        return np.array([[a, b], [-a, b], [-a, -b], [a, -b]])
    th = 2 * np.pi * np.arange(N) / N
    return np.stack([0.35 * np.cos(th), 0.28 * np.sin(th)], axis=1)


def medians(cases: dict[str, Callable[[], object]], repeats: int) -> dict[str, tuple[float, float]]:
    """Median microseconds per call of each case, the cases interleaved: wall clock, and this
    process's CPU time (less inflated when other processes share the cores)."""
    wall: dict[str, list[float]] = {name: [] for name in cases}
    cpu: dict[str, list[float]] = {name: [] for name in cases}
    for f in cases.values():  # warm-up
        f()
    for _ in range(repeats):
        for name, f in cases.items():
            c0, t0 = time.process_time(), time.perf_counter()
            f()
            wall[name].append(time.perf_counter() - t0)
            cpu[name].append(time.process_time() - c0)
    return {
        name: (float(np.median(wall[name])) * 1e6, float(np.median(cpu[name])) * 1e6)
        for name in cases
    }


def planner_cases(
    fm: ForceModel, w: np.ndarray, previous: np.ndarray, threshold: float
) -> dict[str, Callable[[], object]]:
    """The planner's calls on one candidate plan: w this iterate's wrenches, previous the last
    accepted iterate's optimal split."""
    return {
        "optimal_split cold": partial(fm.optimal_split, w),
        "optimal_split warm": partial(fm.optimal_split, w, warm=previous),
        "certified_split, good hint": partial(fm.certified_split, w, hint=previous),
        "certified_split, no hint": partial(fm.certified_split, w),
        "certified_split, half over threshold": partial(fm.certified_split, w, threshold=threshold),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=200)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    print(f"# {platform.python_version()}, numpy {np.__version__}, {platform.machine()}")
    for K, N in ((6, 4), (50, 8)):
        fm = ForceModel(layout(N))
        w = rng.normal(size=(K, 3)) * [300.0, 300.0, 90.0]
        previous = fm.optimal_split(w)  # the last accepted iterate's split
        w = w * (1 + 0.01 * rng.normal(size=w.shape))  # this iterate's wrenches
        threshold = float(np.median(fm.certified_split(w).max_force))
        cases = planner_cases(fm, w, previous.forces, threshold)
        cold, warm = fm.optimal_split(w), fm.optimal_split(w, warm=previous.forces)
        print(
            f"K = {K}, N = {N}: iterations median cold {np.median(cold.iterations):.0f}, "
            f"warm {np.median(warm.iterations):.0f}"
        )
        for name, (us, cpu) in medians(cases, args.repeats).items():
            print(f"  {name:40s} {us:9.0f} us  (CPU {cpu:7.0f} us)")
    for N in (4, 8):
        r = layout(N)
        w = rng.normal(size=(1000, 3)) * [300.0, 300.0, 90.0]
        audit = {"audit": partial(smallest_max_force, r, w)}
        us, cpu = medians(audit, max(args.repeats // 10, 5))["audit"]
        print(
            f"audit smallest_max_force, 1000 rows, N = {N}: {us / 1e3:.1f} ms "
            f"(CPU {cpu / 1e3:.1f} ms)"
        )


if __name__ == "__main__":
    main()
