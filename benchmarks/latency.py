"""Latency of Planner.step in closed loop: median, p90, p99, max and first call, with budgets.

Two scenarios, each about 10,000 steps per configuration:

- ``paper``: the paper's scenario (layouts/imoro.toml, its Bezier reference, ``--start
  reference``), 100 runs of 100 steps, each with a new Planner (so "first" is the first call
  after constructing one and calling its ``warm_up()``, as a robot's program does once);
- ``stops``: one run of about 100 s on a square driven with stops and spins in place at the
  corners, from rest (periods at rest, turning in place, braking and driving).

Configurations: 1 and 3 iterations without a budget, and 3 iterations with
``time_budget_ms`` = 1 and 2. Every configuration runs once untimed first; rounds are
interleaved in a shuffled order.

``--period MS`` paces the loop as a robot's control loop is paced: each step starts MS after
the one before (the time between is slept), so the planner's code and data are no longer in
the caches when a step begins, as on a robot whose loop does other work between periods.
``--only TEXT`` runs only the configurations whose name contains TEXT.

Run: python benchmarks/latency.py [--steps 10000] [--rounds 2] [--no-gc] [--period 10]
[--only "paper, 1"]
"""

from __future__ import annotations

import argparse
import gc
import platform
import random
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

import swmr_cli as swmr
from swmr_cli.closed_loop import start_state
from swmr_cli.model.build import Model

ROOT = Path(__file__).resolve().parents[1]


def stops_reference(laps: int, tau: float) -> np.ndarray:
    """A 1 m square: each edge at 0.8 m/s, a 0.5 s stop, a half turn in place in 0.5 s, a
    0.3 s stop; rows t, x, y, psi on the tau grid."""
    pieces: list[np.ndarray] = []
    pose = np.zeros(3)
    t = 0.0

    def hold(duration: float, rate: np.ndarray) -> None:
        nonlocal pose, t
        for _ in range(round(duration / tau)):
            pieces.append(np.r_[t, pose])
            c, s = np.cos(pose[2]), np.sin(pose[2])
            world = np.array([c * rate[0] - s * rate[1], s * rate[0] + c * rate[1], rate[2]])
            pose = pose + tau * world
            t += tau

    for _ in range(laps):
        for _ in range(4):
            hold(1.25, np.array([0.8, 0.0, 0.0]))
            hold(0.5, np.zeros(3))
            hold(0.5, np.array([0.0, 0.0, np.pi / 0.5]))  # half a turn, 6.3 rad/s
            hold(0.3, np.zeros(3))
            # after the half turn the chassis faces back; go left instead, as on a square
            hold(0.25, np.array([0.0, 0.0, -np.pi / 2 / 0.25]))
    pieces.append(np.r_[t, pose])
    return np.array(pieces)


@dataclass
class Figures:
    """Per-step wall times of one configuration [ms], with what each step was."""

    steps: list[float] = field(default_factory=list)
    firsts: list[float] = field(default_factory=list)
    outside: list[float] = field(default_factory=list)
    kinds: dict[str, list[float]] = field(default_factory=dict)
    over: int = 0

    def add(self, res: swmr.StepResult, first: bool) -> None:
        (self.firsts if first else self.steps).append(res.solve_ms)
        if res.solver_ms > 0.0:
            self.outside.append(1.0 - res.solver_ms / res.solve_ms)
        kind = swmr.Status.parse(res.status).first.value
        self.kinds.setdefault(kind, []).append(res.solve_ms)


#: Seconds from the start of one step to the start of the next (0: back to back).
PERIOD = 0.0


def run(model: Model, ref: np.ndarray, start: str, fig: Figures) -> None:
    """One closed loop along ``ref`` on a new, warmed-up planner."""
    pose, nu0, angles = start_state(model, ref, start)
    planner = swmr.Planner(model, nu0, angles)
    planner.warm_up()
    due = time.perf_counter()
    for k in range(ref.shape[0] - 1):
        if PERIOD:
            due += PERIOD
        res = planner.step(pose, swmr.window(ref, k, model.K))
        fig.add(res, k == 0)
        pose = swmr.integrate(pose, res.nu[0], model.tau)
        left = due - time.perf_counter()
        if left > 0.0:
            time.sleep(left)


def run_paper(model: Model, ref: np.ndarray, runs: int, fig: Figures) -> None:
    for _ in range(runs):
        run(model, ref, "reference", fig)


def run_stops(model: Model, ref: np.ndarray, fig: Figures) -> None:
    run(model, ref, "rest", fig)


def describe(name: str, fig: Figures, budget: float | None) -> str:
    a = np.array(fig.steps)
    p50, p90, p99 = np.percentile(a, [50, 90, 99])
    line = (
        f"{name:34s} median {p50:6.3f}  p90 {p90:6.3f}  p99 {p99:6.3f}  max {a.max():7.3f}  "
        f"first {np.median(fig.firsts):6.3f} (max {max(fig.firsts):6.3f}) ms  "
        f"outside solver {100 * np.median(fig.outside):4.1f}%"
    )
    if budget is not None:
        over = np.count_nonzero(a > budget + 0.3)
        line += f"  over B+0.3 ms: {over}/{a.size}"
    kinds = "  ".join(f"{k} {np.median(v):.3f} (n={len(v)})" for k, v in sorted(fig.kinds.items()))
    return line + "\n" + " " * 36 + "median per first iterate [ms]: " + kinds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=10_000, help="steps per configuration")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds")
    ap.add_argument(
        "--no-gc",
        action="store_true",
        help="run with Python's cyclic garbage collector off, as a real-time loop may (the "
        "planner's step makes no reference cycles)",
    )
    ap.add_argument("--period", type=float, default=0.0, help="ms from step to step (0: none)")
    ap.add_argument("--only", default="", help="run only configurations whose name contains this")
    args = ap.parse_args()
    global PERIOD
    PERIOD = 1e-3 * args.period
    if args.no_gc:
        gc.collect()
        gc.disable()
    base = swmr.load_layout(ROOT / "layouts" / "imoro.toml")
    paper = swmr.resample(swmr.read_reference(ROOT / "examples" / "paper_bezier.csv"), base.tau)
    lap_steps = 1.0 / base.tau * (4 * (1.25 + 0.5 + 0.5 + 0.3 + 0.25))
    stops = stops_reference(max(1, round(args.steps / lap_steps)), base.tau)
    settings: dict[str, dict[str, object]] = {
        "1 iteration": {"max_iterations": 1},
        "3 iterations": {"max_iterations": 3},
        "3 iterations, budget 1 ms": {"max_iterations": 3, "time_budget_ms": 1.0},
        "3 iterations, budget 2 ms": {"max_iterations": 3, "time_budget_ms": 2.0},
    }
    runs_paper = max(1, args.steps // (paper.shape[0] - 1) // args.rounds)
    jobs: dict[str, Callable[[Figures], None]] = {}
    budgets: dict[str, float | None] = {}
    for label, change in settings.items():
        model = base.with_settings(**change)
        budgets[f"paper, {label}"] = change.get("time_budget_ms")  # type: ignore[assignment]
        budgets[f"stops, {label}"] = change.get("time_budget_ms")  # type: ignore[assignment]
        jobs[f"paper, {label}"] = lambda f, m=model: run_paper(m, paper, runs_paper, f)
        jobs[f"stops, {label}"] = lambda f, m=model: run_stops(m, stops, f)
    jobs = {name: job for name, job in jobs.items() if args.only in name}
    if not jobs:
        ap.error(f"--only {args.only!r} matches no configuration; names are: {', '.join(budgets)}")
    for job in jobs.values():  # untimed warm-up run of each
        job(Figures())
    figs = {name: Figures() for name in jobs}
    order = list(jobs)
    rng = random.Random(0)
    for _ in range(args.rounds):
        rng.shuffle(order)
        for name in order:
            jobs[name](figs[name])
    print(
        f"# {platform.machine()}, python {platform.python_version()}, swmr {swmr.__version__}, "
        f"garbage collector {'off' if args.no_gc else 'on'}"
    )
    print(
        f"# paper: {runs_paper * args.rounds} runs of {paper.shape[0] - 1} steps; stops: "
        f"{args.rounds} runs of {stops.shape[0] - 1} steps; {args.rounds} interleaved rounds"
    )
    if PERIOD:
        print(f"# paced: one step every {args.period:g} ms")
    for name, fig in figs.items():
        print(describe(name, fig, budgets[name]))


if __name__ == "__main__":
    main()
