"""PathPlanner through PathPlannerLib: what the extra costs and how swmr's reference agrees.

Measures, on PathPlanner's example project (tests/data/pathplanner):

- the import time of PathPlannerLib (``pathplannerlib.path`` and ``.config``, which import the
  WPILib stack) in fresh interpreters, against a bare one and one importing numpy, as medians;
- the time swmr takes to turn a ``.path`` into a reference (the library's ideal trajectory,
  sampled every tau), median per path;
- the agreement of swmr's reference with the library's own samples, loaded by the library
  from the example's deploy tree (largest difference in x, y and heading);
- with cvxpy (extra ``bench``), the largest module force PathPlannerLib's own trajectory needs
  under the force model of ``module_force`` (per-module force discs, force and torque
  balance, finite differences of the tau-sampled velocities with the rotating frame's
  omega x v at the mean velocity), against the motor and friction caps of ``swmr init
  --from-pathplanner``; an independent computation, not swmr check's;
- with ``--install``, the size and time of ``pip install robotpy-pathplannerlib`` into a fresh
  virtual environment (downloads from the package index).

Run: python benchmarks/pathplanner.py [--repeats 7] [--install]
"""

from __future__ import annotations

import argparse
import math
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from swmr_cli.errors import ReferenceFileError
from swmr_cli.interop.pathplanner.settings import MODULES, drive_motor, read_settings
from swmr_cli.interop.pathplanner.trajectory import ideal_trajectory

ROOT = Path(__file__).resolve().parents[1]
DEPLOY = ROOT / "tests" / "data" / "pathplanner" / "deploy"
PROJECT = DEPLOY / "pathplanner"
PATHS = ("Pickup", "Score")


def fresh_seconds(code: str, repeats: int) -> float:
    """Median wall time of ``python -c code`` in a fresh interpreter [s]."""
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", code], check=True, capture_output=True)
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def library_samples(name: str, tau: float) -> np.ndarray:
    """The library's own samples (t, x, y, heading, vx, vy, omega) of the example path."""
    import pathplannerlib.config as ppconfig
    import pathplannerlib.path as pppath

    saved = pppath.getDeployDirectory, ppconfig.getDeployDirectory
    pppath.getDeployDirectory = ppconfig.getDeployDirectory = lambda: str(DEPLOY)
    try:
        pppath.PathPlannerPath.clearPathCache()
        config = ppconfig.RobotConfig.fromGUISettings()
        traj = pppath.PathPlannerPath.fromPathFile(name).getIdealTrajectory(config)
    finally:
        pppath.getDeployDirectory, ppconfig.getDeployDirectory = saved
        pppath.PathPlannerPath.clearPathCache()
    rows = []
    k = 0
    while k * tau <= traj.getTotalTimeSeconds():
        s = traj.sample(k * tau)
        v = s.fieldSpeeds
        rows.append(
            (k * tau, s.pose.X(), s.pose.Y(), s.pose.rotation().radians(), v.vx, v.vy, v.omega)
        )
        k += 1
    return np.array(rows)


def worst_module_force(samples: np.ndarray, tau: float) -> tuple[float, float]:
    """(force [N], time [s]): the largest over the periods of the smallest max-module force of
    any split of the period's wrench."""
    import cvxpy as cp

    robot = read_settings(PROJECT / "settings.json")
    r = np.array(robot.modules)
    psi = samples[:, 3]
    c, s = np.cos(psi), np.sin(psi)
    v = np.column_stack(
        [c * samples[:, 4] + s * samples[:, 5], -s * samples[:, 4] + c * samples[:, 5]]
    )
    om = samples[:, 6]
    F, t = cp.Variable((len(MODULES), 2)), cp.Variable()
    w = cp.Parameter(3)
    torque = cp.sum(cp.multiply(r[:, 0], F[:, 1]) - cp.multiply(r[:, 1], F[:, 0]))
    cons = [cp.sum(F[:, 0]) == w[0], cp.sum(F[:, 1]) == w[1], torque == w[2]]
    cons += [cp.norm(F[i]) <= t for i in range(len(MODULES))]
    problem = cp.Problem(cp.Minimize(t), cons)
    worst, at = 0.0, 0.0
    for k in range(1, samples.shape[0]):
        vm, omm = (v[k] + v[k - 1]) / 2, (om[k] + om[k - 1]) / 2
        a = (v[k] - v[k - 1]) / tau + omm * np.array([-vm[1], vm[0]])
        alpha = (om[k] - om[k - 1]) / tau
        w.value = np.array([robot.mass * a[0], robot.mass * a[1], robot.moi * alpha])
        problem.solve()
        if float(t.value) > worst:
            worst, at = float(t.value), float(samples[k, 0])
    return worst, at


def install_figures() -> None:
    """Size and time of installing robotpy-pathplannerlib into a fresh venv."""
    with tempfile.TemporaryDirectory() as tmp:
        venv = Path(tmp) / "venv"
        subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
        pip = [str(venv / "bin" / "python"), "-m", "pip"]
        subprocess.run([*pip, "install", "-q", "-U", "pip"], check=True, capture_output=True)
        site = next((venv / "lib").glob("python*/site-packages"))

        def size() -> int:
            return sum(p.stat().st_size for p in site.rglob("*") if p.is_file())

        before = size()
        start = time.perf_counter()
        subprocess.run(
            [*pip, "install", "-q", "--no-cache-dir", "robotpy-pathplannerlib"],
            check=True,
            capture_output=True,
        )
        seconds = time.perf_counter() - start
        listed = subprocess.run([*pip, "list"], check=True, capture_output=True, text=True)
        names = [line.split()[0] for line in listed.stdout.splitlines()[2:]]
        numpy_size = sum(
            p.stat().st_size for d in site.glob("numpy*") for p in d.rglob("*") if p.is_file()
        )
        added = size() - before
        print(
            f"install: {seconds:.1f} s wall, {added / 1e6:.0f} MB in site-packages "
            f"({(added - numpy_size) / 1e6:.0f} MB without numpy), "
            f"{len(names) - 2} packages besides pip and setuptools"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--install", action="store_true", help="also time a fresh install")
    args = parser.parse_args()
    print(f"python {platform.python_version()}, {platform.machine()}, repeats {args.repeats}")
    bare = fresh_seconds("pass", args.repeats)
    base = fresh_seconds("import numpy", args.repeats)  # swmr imports numpy anyway
    lib = fresh_seconds("import pathplannerlib.path, pathplannerlib.config", args.repeats)
    print(
        f"import PathPlannerLib: median {lib:.3f} s in a fresh interpreter, "
        f"{lib - bare:.3f} s over a bare one ({bare:.3f} s), {lib - base:.3f} s over one that "
        f"imported numpy ({base:.3f} s)"
    )
    robot = read_settings(PROJECT / "settings.json")
    motor = drive_motor(robot)
    caps = {
        "motor": motor.torque * robot.gearing / robot.wheel_radius,
        "friction": robot.grip_force,
    }
    for name in PATHS:
        path = PROJECT / "paths" / f"{name}.path"
        for tau in (0.01, 0.02):
            seconds = []
            for _ in range(args.repeats):
                start = time.perf_counter()
                ideal = ideal_trajectory(path, PROJECT / "settings.json", tau, ReferenceFileError)
                seconds.append(time.perf_counter() - start)
            own = library_samples(name, tau)
            ref = ideal.samples
            lin = float(np.max(np.abs(ref[:, 1:3] - own[:, 1:3])))
            turns = (ref[:, 3] - own[:, 3]) / (2 * math.pi)
            ang = float(np.max(np.abs(turns - np.round(turns)))) * 2 * math.pi
            line = (
                f"{name} tau {tau:g}: {ref.shape[0]} samples of {ideal.states} states "
                f"({ideal.duration:.4g} s); reference median {statistics.median(seconds):.4f} s; "
                f"against the library's samples: {ref.shape == own.shape} shape, "
                f"max |dx, dy| {lin:.3g} m, max |dheading| {ang:.3g} rad"
            )
            try:
                force, at = worst_module_force(ref, tau)
            except ImportError:
                line += "; module force: needs cvxpy (extra bench)"
            else:
                uses = ", ".join(f"{100 * force / v:.1f} % of the {k} cap" for k, v in caps.items())
                line += f"; worst module force {force:.1f} N at t = {at:.2f} s ({uses})"
            print(line)
    if args.install:
        install_figures()


if __name__ == "__main__":
    main()
