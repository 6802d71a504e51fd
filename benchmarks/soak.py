"""Soak: 100,000 closed-loop steps on a looping lemniscate with spins, audited in chunks.

Reports the steps at which any check of ``swmr check`` is violated (must be 0), the peak
resident memory after 10 % and 100 % of the steps, and the median step time of the first and
the last 10 % (the drift between them should stay under 10 %), as wall time and as this
process's CPU time, and, as a control for the machine's load changing during the run, a fresh
planner's median over the first 10 % timed right after the run.

The loop is the library's: ``swmr_cli.Planner.step`` on the reference window, the pose
advanced by ``swmr_cli.integrate``, rows kept only until their chunk is audited (as
``simulate.closed_loop`` streams them); each chunk starts with the last row of the previous
one, so every step between two rows is audited once.

Run: python benchmarks/soak.py [--steps 100000] [--chunk 5000] [--layout layouts/imoro.toml]
"""

from __future__ import annotations

import argparse
import platform
import resource
import time
from pathlib import Path

import numpy as np

import swmr_cli as swmr
from swmr_cli.audit.planfile import PlanData
from swmr_cli.bench.measures import audited
from swmr_cli.closed_loop import start_state
from swmr_cli.kinematics import signed_speeds, wheel_velocities
from swmr_cli.model.build import Model
from swmr_cli.references.generators import lemniscate
from swmr_cli.references.samples import window

ROOT = Path(__file__).resolve().parents[1]


def looping_reference(steps: int, tau: float, loop_s: float, spin: float) -> np.ndarray:
    """A lemniscate run again and again for ``steps`` periods, the heading spinning at
    ``spin`` [rad/s] throughout (psi keeps rising from loop to loop); rows t, x, y, psi."""
    one = lemniscate(size=1.0, duration=loop_s, dt=tau, heading="spinning", spin_rate=spin)
    per = one.shape[0] - 1  # the last sample of a loop is the first of the next
    laps = -(-steps // per) + 1
    parts = []
    for lap in range(laps):
        part = one[:-1].copy()
        part[:, 0] += lap * loop_s
        part[:, 3] += lap * spin * loop_s
        parts.append(part)
    ref = np.concatenate(parts)[: steps + 1]
    ref[:, 0] = tau * np.arange(ref.shape[0])  # one grid, no rounding drift between laps
    return ref


def peak_rss_mb() -> float:
    """Peak resident memory of this process so far [MB] (Linux reports KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def chunk_plan(
    model: Model, rows: list[tuple[int, float, np.ndarray, np.ndarray, np.ndarray]]
) -> PlanData:
    """Rows (k, t, pose, nu, angles) as the columns ``swmr check`` reads."""
    k = np.array([r[0] for r in rows], dtype=float)
    t = np.array([r[1] for r in rows])
    poses = np.array([r[2] for r in rows])
    nu = np.array([r[3] for r in rows])
    angles = np.array([r[4] for r in rows])
    cols = {
        "k": k,
        "t": t,
        "x": poses[:, 0],
        "y": poses[:, 1],
        "psi": poses[:, 2],
        "vx": nu[:, 0],
        "vy": nu[:, 1],
        "omega": nu[:, 2],
    }
    tau = model.tau
    for n, name in enumerate(model.wheel_names):
        speeds = np.array(
            [
                signed_speeds(wheel_velocities(v, model.positions), a)[n]
                for v, a in zip(nu, angles, strict=True)
            ]
        )
        cols[f"{name}_angle"] = angles[:, n]
        cols[f"{name}_speed"] = speeds
        cols[f"{name}_rate"] = np.concatenate([[0.0], np.diff(angles[:, n]) / tau])
    return PlanData(path="<soak>", columns=cols)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--chunk", type=int, default=5_000)
    ap.add_argument("--layout", type=Path, default=ROOT / "layouts" / "imoro.toml")
    # 20 s per loop: the first and last 10 % of 100,000 steps are 5 whole loops each (and the
    # heading, a turn per 4 s, is in phase with the loop), so they time the same motions.
    ap.add_argument("--loop", type=float, default=20.0, help="Seconds per lemniscate loop.")
    ap.add_argument("--spin", type=float, default=np.pi / 2, help="Heading rate [rad/s].")
    a = ap.parse_args()
    model = swmr.load_layout(a.layout)
    samples = looping_reference(a.steps, model.tau, a.loop, a.spin)
    print(
        f"# {platform.machine()}, python {platform.python_version()}, layout {a.layout.name}, "
        f"{a.steps} steps of {model.tau} s, lemniscate 1 m in {a.loop:g} s spinning at "
        f"{a.spin:.4g} rad/s, from rest"
    )
    pose, nu, angles = start_state(model, samples, "rest")
    planner = swmr.Planner(model, nu, angles)
    nu = np.array(planner.nu0, dtype=float)
    angles = np.array(planner.angles, dtype=float)
    step_ms = np.empty(a.steps)
    cpu_ms = np.empty(a.steps)
    rows = [(0, float(samples[0, 0]), pose.copy(), nu.copy(), angles.copy())]
    violating, failed, statuses = 0, set(), {}
    rss10 = float("nan")
    tenth = max(a.steps // 10, 1)
    for k in range(a.steps):
        ref = window(samples, k, model.K)
        t0, c0 = time.perf_counter(), time.process_time()
        res = planner.step(pose, ref)
        step_ms[k] = 1e3 * (time.perf_counter() - t0)
        cpu_ms[k] = 1e3 * (time.process_time() - c0)
        pose = swmr.integrate(pose, nu, model.tau)
        nu = np.array(res.nu[1], dtype=float)
        angles = np.array(res.angles, dtype=float)
        first = res.status.split(":")[0]
        statuses[first] = statuses.get(first, 0) + 1
        rows.append((k + 1, float(samples[k + 1, 0]), pose.copy(), nu.copy(), angles.copy()))
        if len(rows) > a.chunk or k == a.steps - 1:
            bad, _, names = audited(model, chunk_plan(model, rows))
            violating += bad
            failed.update(names)
            rows = rows[-1:]
        if k + 1 == tenth:
            rss10 = peak_rss_mb()
    rss100 = peak_rss_mb()
    head = float(np.median(step_ms[:tenth]))
    tail = float(np.median(step_ms[-tenth:]))
    cpu_head = float(np.median(cpu_ms[:tenth]))
    cpu_tail = float(np.median(cpu_ms[-tenth:]))
    print(
        f"steps with an audit violation: {violating}"
        + (f" ({', '.join(sorted(failed))})" if failed else "")
    )
    print(f"first iterates: {', '.join(f'{s} {n}' for s, n in sorted(statuses.items()))}")
    print(f"peak RSS: {rss10:.1f} MB at 10 %, {rss100:.1f} MB at 100 %")
    print(
        f"median step: {head:.3f} ms (first 10 %), {tail:.3f} ms (last 10 %), "
        f"drift {100 * (tail / head - 1):+.1f} %"
    )
    print(
        f"median step CPU time: {cpu_head:.3f} ms (first 10 %), {cpu_tail:.3f} ms (last 10 %), "
        f"drift {100 * (cpu_tail / cpu_head - 1):+.1f} %"
    )
    print(f"p99 step: {np.percentile(step_ms, 99):.3f} ms, max {step_ms.max():.3f} ms")
    # Control: a fresh planner runs the first 10 % again, right after the last 10 %, so the
    # long-lived planner's last tenth is compared with the same motions timed under the same
    # machine conditions (on a shared machine the load changes over minutes).
    control = fresh_first_tenth(model, samples, tenth)
    print(
        f"control (a fresh planner on the first 10 %, timed after the run): median step "
        f"{control:.3f} ms; last 10 % of the long run vs it: {100 * (tail / control - 1):+.1f} %"
    )


def fresh_first_tenth(model: Model, samples: np.ndarray, steps: int) -> float:
    """Median wall time [ms] of a new planner's first ``steps`` steps along ``samples``."""
    pose, nu, angles = start_state(model, samples, "rest")
    planner = swmr.Planner(model, nu, angles)
    nu = np.array(planner.nu0, dtype=float)
    ms = np.empty(steps)
    for k in range(steps):
        ref = window(samples, k, model.K)
        t0 = time.perf_counter()
        res = planner.step(pose, ref)
        ms[k] = 1e3 * (time.perf_counter() - t0)
        pose = swmr.integrate(pose, nu, model.tau)
        nu = np.array(res.nu[1], dtype=float)
    return float(np.median(ms))


if __name__ == "__main__":
    main()
