"""Instructions per planner step, counted by valgrind's callgrind (deterministic: unlike wall
time, the count does not move with the machine's load).

The paper scenario of ``benchmarks/step_backends.py`` (layouts/imoro.toml,
examples/paper_bezier.csv, ``--start reference``, no time budget). Each configuration (backend,
iterations) runs twice under callgrind, once with one closed loop of 100 steps and once with
``--reps + 1`` (every run after a ``warm_up()`` and one untimed loop, ``PYTHONHASHSEED=0``):
the difference of the two totals over the extra steps is the count per step, with the start-up
(imports, layout, warm-up) cancelled out. ``in C solver`` is the inclusive count of the native
extension's ``ws_update`` and ``ws_solve`` (the compiled solver itself; the Python of
``backends/native.py`` counts outside); for Clarabel, the inclusive count of its Rust solve
and update calls.

Run: python benchmarks/step_instructions.py [--reps 2] [--iterations 1 3]
     [--backends native clarabel] [--layout layouts/imoro.toml]
     (needs ``valgrind``; about a minute per configuration)
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

#: Symbols whose inclusive count is the solver's own work (native: the C workspace calls;
#: Clarabel: its Python binding's solve and update entry points).
SOLVER_SYMBOLS = {
    "native": ("ws_update", "ws_solve"),
    "clarabel": (
        "clarabel::python::impl_default_py::PyDefaultSolver::__pymethod_solve__",
        "clarabel::python::impl_default_py::PyDefaultSolver::__pymethod_update__",
    ),
}


def inner(layout: Path, backend: str, iterations: int, loops: int) -> None:
    """Under callgrind: warm up, then ``loops`` closed loops of the paper reference."""
    import swmr_cli as swmr
    from swmr_cli.backends import backend_by_name
    from swmr_cli.closed_loop import start_state

    model = swmr.load_layout(layout).with_settings(max_iterations=iterations, time_budget_ms=None)
    samples = swmr.resample(swmr.read_reference(ROOT / "examples" / "paper_bezier.csv"), model.tau)
    planner = swmr.Planner(model, backend=backend_by_name(backend))
    for _ in range(loops):
        pose, nu0, angles = start_state(model, samples, "reference")
        planner.reset(nu0, angles)
        for k in range(samples.shape[0] - 1):
            res = planner.step(pose, swmr.window(samples, k, model.K))
            pose = swmr.integrate(pose, res.nu[0], model.tau)
    print(samples.shape[0] - 1)


def _counts(out: Path, symbols: tuple[str, ...]) -> tuple[int, int]:
    """(total Ir, inclusive Ir of the solver symbols) of one callgrind output file."""
    text = subprocess.run(
        ["callgrind_annotate", "--inclusive=yes", "--threshold=100", str(out)],
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    found = re.search(r"^([\d,]+) \(100\.0%\)\s+PROGRAM TOTALS", text, re.M)
    assert found is not None, "callgrind_annotate printed no total"
    total = int(found[1].replace(",", ""))
    solver = 0
    for line in text.splitlines():
        m = re.match(r"^\s*([\d,]+) \([\s\d.]+%\)\s+[^:\s]*:(.*) \[[^]]*\]$", line)
        if m and m[2] in symbols:  # each function once, with its inclusive count
            solver += int(m[1].replace(",", ""))
    return total, solver


def measure(layout: Path, backend: str, iterations: int, reps: int) -> tuple[float, float, int]:
    """(Ir per step, Ir per step in the solver, steps per loop) of one configuration."""
    env = dict(os.environ, PYTHONHASHSEED="0")
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for loops in (1, 1 + reps):
            out = Path(tmp) / f"cg.{loops}"
            run = subprocess.run(
                [
                    "valgrind",
                    "--tool=callgrind",
                    f"--callgrind-out-file={out}",
                    sys.executable,
                    __file__,
                    "--inner",
                    str(layout),
                    backend,
                    str(iterations),
                    str(loops),
                ],
                check=True,
                capture_output=True,
                text=True,
                env=env,
            )
            steps = int(run.stdout.split()[-1])
            results.append(_counts(out, SOLVER_SYMBOLS[backend]))
    (t0, s0), (t1, s1) = results
    n = reps * steps
    return (t1 - t0) / n, (s1 - s0) / n, steps


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--inner":
        inner(Path(sys.argv[2]), sys.argv[3], int(sys.argv[4]), int(sys.argv[5]))
        return
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--reps", type=int, default=2, help="extra closed loops counted")
    ap.add_argument("--iterations", type=int, nargs="+", default=[1, 3])
    ap.add_argument("--backends", nargs="+", default=["native", "clarabel"])
    ap.add_argument("--layout", type=Path, default=ROOT / "layouts" / "imoro.toml")
    args = ap.parse_args()
    print(f"# {args.layout.name}, paper reference; callgrind, {args.reps} loops counted")
    print("| iterations | backend | Ir per step | in the solver | outside |")
    print("|---|---|---|---|---|")
    for it in args.iterations:
        for backend in args.backends:
            per, solver, _ = measure(args.layout, backend, it, args.reps)
            print(f"| {it} | {backend} | {per:,.0f} | {solver:,.0f} | {per - solver:,.0f} |")


if __name__ == "__main__":
    main()
