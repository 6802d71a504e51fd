"""The native backend against Clarabel on the subproblems the planner really solves.

Captures every subproblem of the planner (a recording backend around Clarabel) along
``examples/paper_bezier.csv`` with ``layouts/imoro.toml`` and along ``swmr ref circle`` on
every shipped layout, at 1 and 3 iterations per period, and along the paper reference with
the horizons of ``--horizon`` (imoro, 3 iterations). Then, in one run, times Clarabel's
``update + solve`` against the native backend's on each captured program, interleaved (each
program's two solves back to back, the order alternating between rounds), both through
their sessions exactly as ``SubproblemSolver`` calls them (no time limit, the planner's
default), and reports per capture: the median over programs of each program's median time
[us], the ratio per program (median, 10th and 90th percentiles), the interior-point
iterations, and the agreement with a tight Clarabel (tolerances 1e-9): the objective's
relative difference and the primal violation (both solvers, at the planner's 1e-6).

Also measures the import time of ``swmr_cli.backends._native`` and of ``native.py`` (fresh
interpreters) and the extension's build time (``setup.py build_ext`` into a temporary
directory).

Quote medians and ratios from one run only: the machine's load changes between runs.

Run: python benchmarks/solver.py [--rounds 5] [--horizon 25 50] [--circle-steps 300]
     [--json solver.json] [--quick]
"""

from __future__ import annotations

import argparse
import json
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import clarabel
import numpy as np

import swmr_cli as swmr
from swmr_cli.backends import ConeKind, ConicProgram, SolveResult, SolverOptions, primal_violation
from swmr_cli.backends.clarabel_ import ClarabelBackend
from swmr_cli.backends.native import NativeBackend, available
from swmr_cli.planner.session import subproblem_options
from swmr_cli.references.generators import generate
from swmr_cli.references.samples import read_reference

ROOT = Path(__file__).resolve().parents[1]


class Recorder:
    """A backend around Clarabel that keeps every (program, options) it is asked to solve."""

    name = "recorder"

    def __init__(self) -> None:
        self.inner = ClarabelBackend()
        self.programs: list[tuple[ConicProgram, SolverOptions]] = []

    def setup(self, program: ConicProgram, options: SolverOptions) -> Any:
        session = self.inner.setup(program, options)
        outer, state = self, {"A": program.A, "b": program.b, "q": program.q}

        class Session:
            def update(self, *, A_data: Any = None, b: Any = None, q: Any = None) -> None:
                if A_data is not None:
                    A = state["A"].copy()
                    A.data = np.array(A_data, dtype=float)
                    state["A"] = A
                if b is not None:
                    state["b"] = np.array(b, dtype=float)
                if q is not None:
                    state["q"] = np.array(q, dtype=float)
                session.update(A_data=A_data, b=b, q=q)

            def solve(self, time_limit: float | None = None) -> SolveResult:
                prog = ConicProgram(program.P, state["q"], state["A"], state["b"], program.cones)
                outer.programs.append((prog, options))
                return session.solve(time_limit)

        return Session()


def capture(model: Any, samples: np.ndarray) -> list[ConicProgram]:
    """The planner's subproblems (not its small problems) along ``samples``, from rest."""
    rec = Recorder()
    swmr.simulate(
        model,
        samples,
        "rest",
        make_planner=lambda m, nu0, a: swmr.Planner(m, nu0, a, backend=rec),
    )
    return [p for p, o in rec.programs if o.tolerance is not None]


def objective(p: ConicProgram, x: np.ndarray) -> float:
    Pu = p.P
    return float(0.5 * x @ (Pu @ x + Pu.T @ x - Pu.diagonal() * x) + p.q @ x)


def tight(p: ConicProgram) -> np.ndarray:
    """Clarabel's solution at tolerances 1e-9 (the reference of the agreement)."""
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.presolve_enable = False
    for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
        setattr(s, name, 1e-9)
    kinds = {
        ConeKind.ZERO: clarabel.ZeroConeT,
        ConeKind.NONNEG: clarabel.NonnegativeConeT,
        ConeKind.SOC: clarabel.SecondOrderConeT,
    }
    cones = [kinds[c.kind](c.dim) for c in p.cones]
    return np.array(clarabel.DefaultSolver(p.P, p.q, p.A, p.b, cones, s).solve().x)


@dataclass
class Row:
    """One capture's figures."""

    case: str
    shape: str
    programs: int
    substituted: bool
    clarabel_us: float
    native_us: float
    ratio_median: float
    ratio_p10: float
    ratio_p90: float
    iterations_clarabel: float
    iterations_native: float
    objective_rel_native: float
    objective_rel_clarabel: float
    violation_native: float
    violation_clarabel: float
    statuses_native: dict[str, int] = field(default_factory=dict)


def time_capture(
    case: str, programs: list[ConicProgram], options: SolverOptions, rounds: int
) -> Row:
    """Interleaved timing of one capture (one pattern) and the agreement figures."""
    first = programs[0]
    cl = ClarabelBackend().setup(first, options)
    na = NativeBackend().setup(first, options)
    sessions = {"clarabel": cl, "native": na}
    times: dict[str, list[list[float]]] = {k: [[] for _ in programs] for k in sessions}
    last: dict[str, list[SolveResult | None]] = {k: [None] * len(programs) for k in sessions}
    for r in range(rounds):
        for i, p in enumerate(programs):
            order = ("clarabel", "native") if (r + i) % 2 == 0 else ("native", "clarabel")
            for name in order:
                s = sessions[name]
                t0 = time.perf_counter()
                s.update(A_data=p.A.data, b=p.b, q=p.q)
                res = s.solve(None)
                times[name][i].append(time.perf_counter() - t0)
                last[name][i] = res
    med = {k: [statistics.median(t) for t in v] for k, v in times.items()}
    ratios = np.array(med["clarabel"]) / np.array(med["native"])
    rel = {"clarabel": 0.0, "native": 0.0}
    viol = {"clarabel": 0.0, "native": 0.0}
    its: dict[str, list[int]] = {"clarabel": [], "native": []}
    statuses: dict[str, int] = {}
    for i, p in enumerate(programs):
        xt = tight(p)
        ft = objective(p, xt)
        for name in sessions:
            res = last[name][i]
            assert res is not None
            its[name].append(res.iterations)
            if name == "native":
                statuses[res.status.value] = statuses.get(res.status.value, 0) + 1
            if res.x is None:
                rel[name] = float("inf")
                continue
            rel[name] = max(rel[name], abs(objective(p, res.x) - ft) / max(1.0, abs(ft)))
            scale = 1.0 + float(np.abs(p.b).max(initial=0.0))
            viol[name] = max(viol[name], primal_violation(p, res.x) / scale)
    return Row(
        case=case,
        shape=f"n={first.n} m={first.m}",
        programs=len(programs),
        substituted=bool(getattr(na, "substituted", False)),
        clarabel_us=1e6 * statistics.median(med["clarabel"]),
        native_us=1e6 * statistics.median(med["native"]),
        ratio_median=float(np.median(ratios)),
        ratio_p10=float(np.percentile(ratios, 10)),
        ratio_p90=float(np.percentile(ratios, 90)),
        iterations_clarabel=float(np.mean(its["clarabel"])),
        iterations_native=float(np.mean(its["native"])),
        objective_rel_native=rel["native"],
        objective_rel_clarabel=rel["clarabel"],
        violation_native=viol["native"],
        violation_clarabel=viol["clarabel"],
        statuses_native=statuses,
    )


def import_times() -> dict[str, float]:
    """Import time [ms] in fresh interpreters: the extension alone, and native.py (with
    numpy and the package already imported, i.e. what importing the backend adds)."""
    code_ext = (
        "import time, importlib.util, sys\n"
        "import swmr_cli.backends.base\n"
        "t = time.perf_counter()\n"
        "import swmr_cli.backends._native\n"
        "print(1e3 * (time.perf_counter() - t))\n"
    )
    code_mod = (
        "import time\n"
        "import numpy, swmr_cli.errors, swmr_cli.backends.base\n"
        "t = time.perf_counter()\n"
        "import swmr_cli.backends.native\n"
        "print(1e3 * (time.perf_counter() - t))\n"
    )
    out = {}
    for key, code in (("extension_ms", code_ext), ("native_py_ms", code_mod)):
        vals = []
        for _ in range(5):
            res = subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, check=True
            )
            vals.append(float(res.stdout.strip().splitlines()[-1]))
        out[key] = statistics.median(vals)
    return out


def build_time() -> float:
    """Wall time [s] of building the extension from scratch (setup.py build_ext, forced, into
    a temporary directory)."""
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "setup.py", "-q", "build_ext", "--force", "--build-lib", tmp,
             "--build-temp", tmp],
            cwd=ROOT,
            check=True,
            capture_output=True,
        )  # fmt: skip
        return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rounds", type=int, default=5, help="timed solves per program")
    parser.add_argument("--horizon", type=int, nargs="*", default=[25, 50])
    parser.add_argument(
        "--circle-steps", type=int, default=300, help="periods of the circle reference"
    )
    parser.add_argument("--json", type=Path, default=Path("solver.json"))
    parser.add_argument("--quick", action="store_true", help="imoro only, fewer periods")
    args = parser.parse_args()
    if not available():
        sys.exit("the native extension is not built")

    paper = read_reference(ROOT / "examples" / "paper_bezier.csv")
    circle = generate("circle")
    layouts = sorted((ROOT / "layouts").glob("*.toml"))
    if args.quick:
        layouts = [ROOT / "layouts" / "imoro.toml"]
        args.circle_steps = min(args.circle_steps, 60)
    cases: list[tuple[str, Any, np.ndarray]] = []
    imoro = swmr.load_layout(ROOT / "layouts" / "imoro.toml")
    for iters in (1, 3):
        m = imoro.with_settings(max_iterations=iters)
        cases.append((f"paper imoro it={iters}", m, swmr.resample(paper, m.tau)))
    for path in layouts:
        base = swmr.load_layout(path)
        for iters in (1, 3):
            m = base.with_settings(max_iterations=iters)
            samples = swmr.resample(circle, m.tau)[: args.circle_steps + m.K + 1]
            cases.append((f"circle {path.stem} it={iters}", m, samples))
    for K in args.horizon:
        m = imoro.with_settings(K=K, max_iterations=3)
        samples = swmr.resample(paper, m.tau)
        cases.append((f"paper imoro K={K} it=3", m, samples))

    rows: list[Row] = []
    options = subproblem_options()
    print(f"{'case':32s} {'shape':16s} {'progs':>5s} {'sub':>3s} {'clarabel':>9s} "
          f"{'native':>8s} {'ratio':>6s} {'p10':>5s} {'p90':>5s} {'its c/n':>9s} "
          f"{'obj rel n/c':>17s} {'viol n':>8s}")  # fmt: skip
    for name, model, samples in cases:
        programs = capture(model, samples)
        if not programs:
            continue
        row = time_capture(name, programs, options, args.rounds)
        rows.append(row)
        print(
            f"{row.case:32s} {row.shape:16s} {row.programs:5d}"
            f" {'y' if row.substituted else 'n':>3s}"
            f" {row.clarabel_us:7.0f}us {row.native_us:6.0f}us {row.ratio_median:6.2f}"
            f" {row.ratio_p10:5.2f} {row.ratio_p90:5.2f}"
            f" {row.iterations_clarabel:4.1f}/{row.iterations_native:4.1f}"
            f" {row.objective_rel_native:8.1e}/{row.objective_rel_clarabel:8.1e}"
            f" {row.violation_native:8.1e}",
            flush=True,
        )
    imports = import_times()
    build = build_time()
    print(f"import: _native {imports['extension_ms']:.2f} ms, native.py "
          f"{imports['native_py_ms']:.1f} ms; build_ext {build:.1f} s")  # fmt: skip
    report = {
        "machine": {"python": platform.python_version(), "platform": platform.platform()},
        "rounds": args.rounds,
        "options": asdict(options),
        "rows": [asdict(r) for r in rows],
        "import_ms": imports,
        "build_s": build,
    }
    args.json.write_text(json.dumps(report, indent=2))
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
