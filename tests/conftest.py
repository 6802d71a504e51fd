"""Shared fixtures: the shipped paper layout, its reference, and an independent plan audit."""

from __future__ import annotations

import csv
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swmr_cli.backends import ConicProgram, SolveResult, SolverOptions, SolveStatus
from swmr_cli.model.build import Model, build_model
from swmr_cli.model.config import load_config
from swmr_cli.planner.stateful import Planner

ROOT = Path(__file__).resolve().parents[1]
SHARED_REF = ROOT.parent / "shared" / "reference" / "paper_bezier.csv"


LAYOUT = ROOT / "layouts" / "imoro.toml"
REF = ROOT / "examples" / "paper_bezier.csv"


def run_cli(*args: str) -> tuple[int, str]:
    """``swmr ARGS`` through typer's CliRunner: (exit code, output)."""
    from typer.testing import CliRunner

    from swmr_cli.cli import app

    res = CliRunner().invoke(app, list(args))
    return res.exit_code, res.output


@pytest.fixture(scope="session")
def imoro() -> Model:
    return build_model(load_config(ROOT / "layouts" / "imoro.toml"))


def read_plan(path: Path) -> dict[str, np.ndarray]:
    """Columns of a plan CSV; numeric columns as float arrays."""
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    out: dict[str, np.ndarray] = {}
    for key in rows[0]:
        try:
            out[key] = np.array([float(r[key]) for r in rows])
        except ValueError:
            out[key] = np.array([r[key] for r in rows])
    return out


def audit_plan(
    cols: dict[str, np.ndarray],
    positions: np.ndarray,
    names: list[str],
    steer_rate: float,
    speed_max: float | None,
    tau: float,
) -> list[str]:
    """Recompute every limit from a plan's own columns (shares no code with the planner)."""
    problems = []
    vx, vy, om = cols["vx"], cols["vy"], cols["omega"]
    for n, name in enumerate(names):
        dx, dy = positions[n]
        zx, zy = vx - om * dy, vy + om * dx
        ang, spd, rate = cols[f"{name}_angle"], cols[f"{name}_speed"], cols[f"{name}_rate"]
        # alignment: the wheel's heading and signed speed reproduce H_n nu
        if np.max(np.hypot(spd * np.cos(ang) - zx, spd * np.sin(ang) - zy)) > 1e-9:
            problems.append(f"{name}: wheel columns disagree with H_n nu")
        if not np.allclose(rate[1:], np.diff(ang) / tau, rtol=0, atol=1e-9):
            problems.append(f"{name}: rate column is not the angle difference")
        if np.max(np.abs(np.diff(ang))) / tau > steer_rate:
            problems.append(f"{name}: steering rate over the limit")
        if speed_max is not None and np.max(np.hypot(zx, zy)) > speed_max:
            problems.append(f"{name}: wheel speed over the limit")
    # poses follow from the velocities, each held over its period: by forward Euler (eq. 19)
    # or along the arc of the SE(2) exponential (the exact plant, swmr plan's default)
    x, y, psi = cols["x"], cols["y"], cols["psi"]
    t = tau * np.asarray(cols["omega"])[:-1]
    safe = np.where(t == 0.0, 1e-300, t)  # sin t / t -> 1, (1 - cos t) / t -> 0
    arcs = {
        "euler": (np.ones_like(t), np.zeros_like(t)),
        "exact": (np.sin(safe) / safe, (1 - np.cos(safe)) / safe),
    }
    misses = []
    for a, b in arcs.values():
        bx, by = a * vx[:-1] - b * vy[:-1], b * vx[:-1] + a * vy[:-1]
        ex = x[:-1] + tau * (np.cos(psi[:-1]) * bx - np.sin(psi[:-1]) * by)
        ey = y[:-1] + tau * (np.sin(psi[:-1]) * bx + np.cos(psi[:-1]) * by)
        misses.append(max(np.max(np.abs(ex - x[1:])), np.max(np.abs(ey - y[1:]))))
    if min(misses) > 1e-9:
        problems.append("poses do not follow from the velocities")
    return problems


#: The paper's robot, for tests that build variants of its layout in code.
IMORO_WHEELS = [
    {"name": "fl", "position": [0.3275, 0.1675]},
    {"name": "rl", "position": [-0.3275, 0.1675]},
    {"name": "fr", "position": [0.3275, -0.1675]},
    {"name": "rr", "position": [-0.3275, -0.1675]},
]


def imoro_variant(constraints: list[dict[str, object]] | None = None, cost: object = None) -> Model:
    """The paper's robot (5*pi rad/s, defaults elsewhere) with other terms; ``constraints``
    empty or None means wheel_speed 5 m/s alone."""
    from swmr_cli.model.config import parse_config

    doc: dict[str, object] = {
        "robot": {"wheels": IMORO_WHEELS},
        "limits": {"steer_rate": 5 * np.pi},
        "constraints": [{"type": "wheel_speed", "max": 5.0}]
        if constraints is None
        else constraints,
    }
    if cost is not None:
        doc["cost"] = cost
    return build_model(parse_config(doc, "test"))


def check_simulation(model: Model, sim: object, path: Path) -> None:
    """Write ``sim`` as a plan CSV and audit it as ``swmr check`` does; fail on any violation."""
    from swmr_cli.audit.checks import audit
    from swmr_cli.audit.planfile import load_plan
    from swmr_cli.plans.writer import write_plan_csv

    write_plan_csv(path, sim, model.wheel_names)  # type: ignore[arg-type]
    report = audit(model, load_plan(path))
    assert report.ok, [c.row() for c in report.failed]


def _fuzz_profiles() -> None:
    """Hypothesis profiles for tests/test_fuzz.py: ``ci`` (default: derandomized, so the suite
    stays fast and repeatable) and ``long`` (SWMR_FUZZ=long: random; test_fuzz.examples then
    asks for 20 times as many examples)."""
    import os

    try:
        from hypothesis import HealthCheck, settings
    except ImportError:  # the fuzz tests skip themselves
        return
    slow = [HealthCheck.too_slow, HealthCheck.data_too_large]
    settings.register_profile(
        "ci", derandomize=True, deadline=None, suppress_health_check=slow, print_blob=True
    )
    settings.register_profile("long", deadline=None, suppress_health_check=slow, print_blob=True)
    settings.load_profile("long" if os.environ.get("SWMR_FUZZ") == "long" else "ci")


_fuzz_profiles()


@pytest.fixture(scope="session")
def plans(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """The paper scenario planned by ``swmr plan`` once per session, as CSV and as JSON."""
    folder = tmp_path_factory.mktemp("plans")
    out = {}
    for kind in ("csv", "json"):
        out[kind] = folder / f"p.{kind}"
        code, text = run_cli("plan", str(LAYOUT), "--ref", str(REF), "-o", str(out[kind]), "-q")
        assert code == 0, text
    return out


class FakeClock:
    """A fake ``time`` module: the planner's clock advances only when something advances it
    (a fake backend's solve, a test), so budget behaviour does not depend on the machine.
    With ``tick`` > 0 every reading also advances it by ``tick`` [s]: code that reads the clock
    takes time, the same on every machine."""

    def __init__(self, tick: float = 0.0) -> None:
        self.now = 100.0
        self.tick = tick

    def perf_counter(self) -> float:
        self.now += self.tick
        return self.now

    def sleep(self, seconds: float) -> None:
        self.now += seconds


class SlowBackend:
    """A backend whose every solve takes ``cost`` seconds of the fake clock, cut at its time
    limit when ``honour`` (as Clarabel's time limit does), or not (a blocking solve)."""

    name = "slow"

    def __init__(self, clock: FakeClock, cost: float, honour: bool):
        from swmr_cli.backends.clarabel_ import ClarabelBackend

        self.inner, self.clock, self.cost, self.honour = ClarabelBackend(), clock, cost, honour
        self.limits: list[float | None] = []

    def setup(self, program: ConicProgram, options: SolverOptions) -> SlowBackend:
        self.session = self.inner.setup(program, options)
        return self

    def update(self, **data: np.ndarray | None) -> None:
        self.session.update(**data)

    def solve(self, time_limit: float | None = None) -> SolveResult:
        from dataclasses import replace

        self.limits.append(time_limit)
        result = self.session.solve(None)
        spent = self.cost
        if self.honour and time_limit is not None and time_limit < spent:
            spent = time_limit
            result = replace(result, status=SolveStatus.MAX_TIME)
        self.clock.now += spent
        return result


def planner_modules() -> list[Any]:
    """Every module of the planner (swmr_cli.planner and its starts)."""
    import importlib
    import pkgutil

    import swmr_cli.planner

    return [
        importlib.import_module(m.name)
        for m in pkgutil.walk_packages(swmr_cli.planner.__path__, "swmr_cli.planner.")
    ]


def patch_planner(monkeypatch: pytest.MonkeyPatch, name: str, value: object) -> None:
    """Set ``name`` to ``value`` in every planner module that has it (a module-level import
    binds its own name: each must be patched)."""
    for module in planner_modules():
        if hasattr(module, name):
            monkeypatch.setattr(module, name, value)


def fake_clock(monkeypatch: pytest.MonkeyPatch) -> FakeClock:
    """A fake clock for the planner's rooms (it advances only when something advances it)."""
    from swmr_cli.errors import WATCHDOG

    clock = FakeClock()
    patch_planner(monkeypatch, "time", clock)
    # the watchdog keeps real time (its timer is the kernel's): off under the fake clock
    monkeypatch.setattr(WATCHDOG, "usable", lambda: False)
    return clock


def budgeted(model: Model, backend: SlowBackend) -> tuple[Planner, np.ndarray, np.ndarray]:
    """A planner on the paper scenario, started on the reference, with the fake backend:
    (planner, the reference samples, the start pose)."""
    from swmr_cli.references.samples import paper_bezier, resample

    ref = resample(paper_bezier(), model.tau)
    nu0 = (ref[1, 1:4] - ref[0, 1:4]) / model.tau
    planner = Planner(model, nu0, backend=backend)  # type: ignore[arg-type]
    return planner, ref, ref[0, 1:4].copy()
