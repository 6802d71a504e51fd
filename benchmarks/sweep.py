"""swmr sweep: a sweep planned serially, on 1 and on 2 local Dask workers.

Run: python benchmarks/sweep.py [--points 200] [--repeats 3] [--workers 1 2]

The sweep is imoro (layouts/imoro.toml) on a quarter circle of 0.3 m radius in 0.4 s (40
periods) from the reference's start, over a grid of steering rates and wheel-speed limits of
``--points`` points. Each configuration plans the whole sweep ``--repeats`` times, in a
shuffled order per round (so drift in the machine's speed hits all alike), through the code of
``swmr sweep`` (``run_sweep``, a fresh results store each time): ``serial`` in this process
without Dask (``--workers 0``), then ``LocalCluster`` s of N single-threaded worker processes.
A cluster's start (its processes, their imports) is timed apart from the sweep; the first
round's rows are checked to be the serial rows (the step times apart).

Reported, as medians over the rounds: the wall time of the sweep, the time per point, the
speed-up over serial, the speed-up per worker, and the overhead per point of going through
Dask (wall time x workers / points minus the serial time per point).
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import random
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from swmr_cli.sweep.run import DaskPool, Serial, run_sweep
from swmr_cli.sweep.spec import load_sweep
from swmr_cli.sweep.store import Store
from swmr_cli.sweep.target import GridSearch

ROOT = Path(__file__).resolve().parents[1]
TIMED = ("step_ms_median", "step_ms_p99")


def sweep_file(folder: Path, points: int) -> Path:
    """A grid of about ``points`` points: steering rates x wheel-speed limits."""
    rates = max(1, round(math.sqrt(points * 2)))
    speeds = max(1, points // rates)
    path = folder / "bench_sweep.toml"
    path.write_text(
        f'layout = "{ROOT / "layouts" / "imoro.toml"}"\n'
        'references = [{ generator = "circle", radius = 0.3, duration = 0.4, turns = 0.25, '
        'heading = "fixed", name = "quarter" }]\n'
        'start = "reference"\n[vary]\n'
        f'"limits.steer_rate" = {{ from = 4.0, to = 15.0, num = {rates} }}\n'
        f'"constraints[0].max" = {{ from = 2.5, to = 5.0, num = {speeds} }}\n'
    )
    return path


def _cpu(pool: Any) -> float:
    """CPU time used so far by this process and the pool's worker processes [s] (a figure
    other processes on a shared machine do not change, unlike the wall time)."""
    own = time.process_time()
    if isinstance(pool, DaskPool):
        own += sum(pool.client.run(time.process_time).values())
    return own


def plan_all(path: Path, pool: Any, folder: Path) -> tuple[float, float, list[dict[str, Any]]]:
    """Plan the sweep once on ``pool``: (wall time [s], CPU time [s], rows)."""
    sweep = load_sweep(path)
    store = Store(folder / f"r{time.monotonic_ns()}.csv", fresh=True)
    cpu0 = _cpu(pool)
    t0 = time.perf_counter()
    run_sweep(GridSearch(sweep), _Keep(pool), store, lambda row, reused: None)
    wall = time.perf_counter() - t0
    cpu = _cpu(pool) - cpu0
    store.close(True)
    return wall, cpu, sorted(store.rows.values(), key=lambda r: r["point"])


class _Keep:
    """A pool that ``run_sweep`` may close without closing it (one cluster for every round)."""

    def __init__(self, pool: Any):
        self.pool = pool
        self.threads = pool.threads

    def submit(self, task: Any) -> None:
        self.pool.submit(task)

    def finished(self) -> Any:
        return self.pool.finished()

    def close(self) -> None:
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2])
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        path = sweep_file(folder, args.points)
        n = len(GridSearch(load_sweep(path)).ready(10**9))
        pools: dict[str, Any] = {"serial": Serial()}
        starts: dict[str, float] = {}
        for w in args.workers:
            t0 = time.perf_counter()
            pools[f"{w} worker(s)"] = DaskPool(workers=w)
            starts[f"{w} worker(s)"] = time.perf_counter() - t0
        (folder / "warm").mkdir()
        warm = sweep_file(folder / "warm", 8)
        for pool in pools.values():  # untimed: the workers import the planner's stack
            plan_all(warm, pool, folder)
        walls: dict[str, list[float]] = {name: [] for name in pools}
        cpus: dict[str, list[float]] = {name: [] for name in pools}
        reference: list[dict[str, Any]] | None = None
        order = list(pools)
        rng = random.Random(0)
        try:
            for r in range(args.repeats):
                rng.shuffle(order)
                for name in order:
                    wall, cpu, rows = plan_all(path, pools[name], folder)
                    walls[name].append(wall)
                    cpus[name].append(cpu)
                    plain = [{k: v for k, v in row.items() if k not in TIMED} for row in rows]
                    if reference is None:
                        reference = plain
                    assert plain == reference, f"{name}: rows differ from the first run's"
                    print(f"# round {r + 1}: {name} {wall:.2f} s, CPU {cpu:.2f} s", flush=True)
        finally:
            for pool in pools.values():
                pool.close()
    cores = os.cpu_count()
    print(
        f"# {platform.machine()}, {cores} cores, python {platform.python_version()}, "
        f"load average {os.getloadavg()[0]:.2f} at the end"
    )
    print(f"# {n} points, {args.repeats} rounds per configuration (shuffled), medians")
    serial = statistics.median(walls["serial"])
    serial_cpu = statistics.median(cpus["serial"])
    print(
        "| configuration | start [s] | sweep [s] | per point [ms] | speed-up | per worker "
        "| overhead per point [ms] | CPU per point [ms] |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for name in pools:
        wall, cpu = statistics.median(walls[name]), statistics.median(cpus[name])
        w = 1 if name == "serial" else int(name.split()[0])
        speedup = serial / wall
        overhead = "" if name == "serial" else f"{1e3 * (wall * w - serial) / n:.1f}"
        start = f"{starts[name]:.2f}" if name in starts else ""
        print(
            f"| {name} | {start} | {wall:.2f} | {1e3 * wall / n:.1f} | {speedup:.2f}x "
            f"| {speedup / w:.2f} | {overhead} | {1e3 * cpu / n:.1f} |"
        )
    extra = [
        f"{k}: {1e3 * (statistics.median(cpus[k]) - serial_cpu) / n:.1f} ms"
        for k in pools
        if k != "serial"
    ]
    print(
        f"# CPU per point: this process and the workers; Dask's CPU per point over serial: "
        f"{', '.join(extra)}"
    )


if __name__ == "__main__":
    main()
