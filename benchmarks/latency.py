"""Latency of Planner.step in closed loop under time budgets: p50 / p99 / max per configuration.

Scenarios:

- ``paper``: the paper's scenario (layouts/imoro.toml, its Bezier reference, ``--start
  reference``), runs of 100 steps, each on a new Planner after ``warm_up()``;
- ``stops``: a 1 m square driven from rest with a stop, a half turn in place and a quarter turn
  at every corner (periods at rest, turning in place, braking and driving);
- ``layouts``: every shipped layout along ``swmr ref circle`` from rest (8 s).

Configurations: no budget at 1 and 3 iterations, and 3 iterations with ``time_budget_ms`` of
each ``--budgets`` value ("default" is ``swmr serve``'s: half of tau). Each configuration runs
once untimed first; rounds are interleaved in a shuffled order. Per configuration: p50 / p99 /
max of ``solve_ms``, the share of steps over B, over 1.1 B and over 1.5 B, the floor the
warm-up measured (median over the runs), the steps over B plus their run's floor, and the
periods the budget kept from a solve (``Status.unsolved``). Then, for the budgeted ones, the
same per first iterate, and the steps over both 1.5 B and B plus the floor with what the
operating system saw during them (``getrusage``: an involuntary context switch, a page fault;
/proc/stat: steal time in the step's period, the hypervisor running something else).

``--gc on|off|freeze``: the cyclic garbage collector on (the default), off, or on with
everything made before the loop frozen (``gc.freeze()`` after the warm-up, as ``swmr serve``
does). ``--condition`` runs everything under an emulated robot computer (see
``benchmarks/emulate.py``). ``--period MS`` paces the loop (each step starts MS after the one
before, the time between slept), as a robot's control loop is paced.

Run: python benchmarks/latency.py [--steps 3000] [--rounds 2] [--gc freeze] [--period 10]
     [--budgets 1 2 5 default] [--scenarios paper stops layouts] [--condition contend]
"""

from __future__ import annotations

import argparse
import gc
import platform
import random
import resource
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from emulate import condition, describe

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
    unsolved: int = 0
    floors: list[float] = field(default_factory=list)  # each run's warm-up floor [ms]
    over_floor: int = 0  # steps (the first included) over B plus their run's floor
    kinds: dict[str, list[float]] = field(default_factory=dict)
    over_kinds: dict[str, int] = field(default_factory=dict)  # over B + floor, by first iterate
    # steps over both 1.5 B and B + floor, and of them how many the process was preempted in
    # (an involuntary context switch), took a page fault in, or shared with steal time
    long: int = 0
    causes: dict[str, int] = field(default_factory=dict)

    def add(self, res: swmr.StepResult, first: bool, limit: float | None) -> None:
        (self.firsts if first else self.steps).append(res.solve_ms)
        status = swmr.Status.parse(res.status)
        self.unsolved += status.unsolved
        self.kinds.setdefault(status.first.value, []).append(res.solve_ms)
        if limit is not None and res.solve_ms > limit:
            self.over_floor += 1
            self.over_kinds[status.first.value] = self.over_kinds.get(status.first.value, 0) + 1


#: Seconds from the start of one step to the start of the next (0: back to back).
PERIOD = 0.0
#: The collector's setting: on, off or freeze.
GC = "on"


def run(model: Model, ref: np.ndarray, start: str, fig: Figures) -> None:
    """One closed loop along ``ref`` on a new, warmed-up planner."""
    pose, nu0, angles = start_state(model, ref, start)
    planner = swmr.Planner(model, nu0, angles)
    floor = planner.warm_up().floor_ms
    fig.floors.append(floor)
    budget = model.time_budget_ms
    if GC == "freeze":
        gc.collect()
        gc.freeze()
    due = time.perf_counter()
    steal = _steal()
    for k in range(ref.shape[0] - 1):
        if PERIOD:
            due += PERIOD
        before = resource.getrusage(resource.RUSAGE_SELF)
        res = planner.step(pose, swmr.window(ref, k, model.K))
        after = resource.getrusage(resource.RUSAGE_SELF)
        fig.add(res, k == 0, None if budget is None else budget + floor)
        # steal time is counted in clock ticks (10 ms): this step's period, the sleep before
        # it included
        steal, stolen = _steal(), steal
        if budget is not None and res.solve_ms > max(1.5 * budget, budget + floor):
            fig.long += 1
            for cause, seen in (
                ("preempted", after.ru_nivcsw > before.ru_nivcsw),
                (
                    "page fault",
                    after.ru_minflt + after.ru_majflt > before.ru_minflt + before.ru_majflt,
                ),
                ("steal", steal > stolen),
            ):
                fig.causes[cause] = fig.causes.get(cause, 0) + int(seen)
        pose = swmr.integrate(pose, res.nu[0], model.tau)
        left = due - time.perf_counter()
        if left > 0.0:
            time.sleep(left)
    if GC == "freeze":
        gc.unfreeze()


def _steal() -> int:
    """The machine's steal time so far (the hypervisor running something else on its CPUs)
    [clock ticks], from /proc/stat; 0 where there is none."""
    try:
        with open("/proc/stat") as fh:
            fields = fh.readline().split()
        return int(fields[8]) if fields[0] == "cpu" and len(fields) > 8 else 0
    except OSError:
        return 0


def describe_figures(name: str, fig: Figures, budget: float | None) -> str:
    a = np.array(fig.steps)
    p50, p99 = np.percentile(a, [50, 99])
    line = f"| {name} | {p50:.3f} | {p99:.3f} | {a.max():.3f} | {np.median(fig.firsts):.3f} |"
    if budget is None:
        return line + " - | - | - | - | - | - |"
    over = [100.0 * np.count_nonzero(a > f * budget) / a.size for f in (1.0, 1.1, 1.5)]
    cells = "".join(f" {o:.1f} % |" for o in over)
    return line + cells + f" {np.median(fig.floors):.2f} | {fig.over_floor} | {fig.unsolved} |"


def circle(tau: float) -> np.ndarray:
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "circle.csv"
        subprocess.run(
            [sys.executable, "-m", "swmr_cli", "ref", "circle", "-o", str(out)],
            check=True, capture_output=True,
        )  # fmt: skip
        return swmr.resample(swmr.read_reference(out), tau)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=3000, help="steps per configuration (paper)")
    ap.add_argument("--rounds", type=int, default=2, help="interleaved rounds")
    ap.add_argument("--gc", choices=("on", "off", "freeze"), default="on")
    ap.add_argument("--period", type=float, default=0.0, help="ms from step to step (0: none)")
    ap.add_argument("--budgets", nargs="*", default=["1", "2", "5", "default"])
    ap.add_argument("--scenarios", nargs="*", default=["paper", "stops", "layouts"])
    ap.add_argument("--condition", default="quiet", help="quiet, contend or share:F")
    ap.add_argument("--busy", type=int, default=1, help="contend: busy processes on the core")
    args = ap.parse_args()
    global PERIOD, GC
    PERIOD, GC = 1e-3 * args.period, args.gc
    if args.gc == "off":
        gc.collect()
        gc.disable()
    base = swmr.load_layout(ROOT / "layouts" / "imoro.toml")
    paper = swmr.resample(swmr.read_reference(ROOT / "examples" / "paper_bezier.csv"), base.tau)
    lap_steps = 1.0 / base.tau * (4 * (1.25 + 0.5 + 0.5 + 0.3 + 0.25))
    stops = stops_reference(max(1, round(args.steps / lap_steps / args.rounds)), base.tau)
    runs_paper = max(1, args.steps // (paper.shape[0] - 1) // args.rounds)

    def budget_of(label: str, model: Model) -> float:
        return 0.5e3 * model.tau if label == "default" else float(label)

    settings: list[tuple[str, dict[str, object] | None]] = [
        ("1 iteration", {"max_iterations": 1}),
        ("3 iterations", {"max_iterations": 3}),
    ] + [(f"3 iterations, B = {b}", None) for b in args.budgets]
    jobs: dict[str, Callable[[Figures], None]] = {}
    budgets: dict[str, float | None] = {}

    def add(name: str, model: Model, job: Callable[[Model, Figures], None]) -> None:
        budgets[name] = model.time_budget_ms
        jobs[name] = lambda f, m=model: job(m, f)

    for label, change in settings:
        for scen in args.scenarios:
            models: list[Model] = (
                [swmr.load_layout(p) for p in sorted((ROOT / "layouts").glob("*.toml"))]
                if scen == "layouts"
                else [base]
            )
            for m0 in models:
                if change is None:
                    b = label.split("B = ")[1]
                    model = m0.with_settings(max_iterations=3, time_budget_ms=budget_of(b, m0))
                else:
                    model = m0.with_settings(**change)
                name = f"{scen}, {label}" if scen != "layouts" else f"{m0.name} circle, {label}"
                if scen == "paper":
                    add(
                        name,
                        model,
                        lambda m, f: [run(m, paper, "reference", f) for _ in range(runs_paper)],
                    )
                elif scen == "stops":
                    add(name, model, lambda m, f: run(m, stops, "rest", f))
                else:
                    ref = circle(model.tau)
                    add(name, model, lambda m, f, r=ref: run(m, r, "rest", f))
    with condition(args.condition, args.busy):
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
        f"backend {swmr.Planner(base).backend.name}, garbage collector {args.gc}"
    )
    print(f"# {describe(args.condition, args.busy)}")
    if PERIOD:
        print(f"# paced: one step every {args.period:g} ms")
    print(
        "| configuration | p50 [ms] | p99 | max | first | > B | > 1.1 B | > 1.5 B | floor "
        "| > B + floor | no solve |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    for name, fig in figs.items():
        print(describe_figures(name, fig, budgets[name]))
    print()
    print("Per first iterate (budgeted configurations): steps, p50 / max [ms], over B + floor")
    print()
    print("| configuration | first iterate | steps | p50 [ms] | max | > B + floor |")
    print("|---|---|---|---|---|---|")
    for name, fig in figs.items():
        if budgets[name] is None:
            continue
        for kind, times in sorted(fig.kinds.items()):
            a = np.array(times)
            over = fig.over_kinds.get(kind, 0)
            print(f"| {name} | {kind} | {a.size} | {np.median(a):.3f} | {a.max():.3f} | {over} |")
    print()
    print(
        "Steps over both 1.5 B and B + floor, and of them those preempted (an involuntary "
        "context switch), with a page fault, or in a period with steal time (hypervisor)"
    )
    print()
    print("| configuration | steps | preempted | page fault | steal |")
    print("|---|---|---|---|---|")
    for name, fig in figs.items():
        if budgets[name] is None or not fig.long:
            continue
        c = fig.causes
        print(
            f"| {name} | {fig.long} | {c.get('preempted', 0)} | {c.get('page fault', 0)} "
            f"| {c.get('steal', 0)} |"
        )


if __name__ == "__main__":
    main()
