"""Plan files: the CSV contract, written atomically (temporary file, then rename)."""

from __future__ import annotations

import csv
import io
import json
import os
import tempfile
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from .errors import OutputError
from .simulate import Simulation


def plan_columns(wheel_names: Sequence[str]) -> list[str]:
    """Header of the plan CSV contract."""
    cols = ["k", "t", "x", "y", "psi", "vx", "vy", "omega"]
    for name in wheel_names:
        cols += [f"{name}_angle", f"{name}_speed", f"{name}_rate"]
    return [*cols, "ref_x", "ref_y", "ref_psi", "iterations", "solve_ms", "cost", "status"]


def plan_rows(sim: Simulation) -> list[list[object]]:
    """Rows of the plan CSV (floats kept at full precision, so an audit sees what was planned)."""
    rows: list[list[object]] = []
    wheels = np.stack([sim.angles, sim.speeds, sim.rates], axis=2).reshape(sim.t.size, -1)
    for k in range(sim.t.size):
        numbers = [sim.t[k], *sim.poses[k], *sim.nu[k], *wheels[k], *sim.reference[k]]
        row: list[object] = [k, *(repr(float(v)) for v in numbers)]
        row += [int(sim.iterations[k]), repr(float(sim.solve_ms[k])), repr(float(sim.cost[k]))]
        row.append(sim.status[k])
        rows.append(row)
    return rows


def atomic_write(path: str | Path, text: str) -> None:
    """Write ``text`` to ``path`` so that readers see the old file or the whole new one."""
    atomic_write_all([(Path(path), text)])


def atomic_write_all(files: Sequence[tuple[Path, str]]) -> None:
    """Write several files all-or-nothing: every temporary file first, then the renames.

    Raises:
        OutputError: naming the path that cannot be written; no target is touched then.
    """
    umask = os.umask(0)
    os.umask(umask)
    temps: list[tuple[str, Path]] = []
    try:
        for path, text in files:
            if path.is_dir():
                raise OutputError("is a folder; give a file name", source=str(path))
            try:
                fd, tmp = tempfile.mkstemp(
                    prefix=f".{path.name}.", suffix=".tmp", dir=path.parent or "."
                )
            except OSError as err:
                raise OutputError(f"cannot write there: {err.strerror}", source=str(path)) from None
            temps.append((tmp, path))
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; a plan is an ordinary file
            with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
                fh.write(text)
        for tmp, path in temps:
            try:
                os.replace(tmp, path)
            except OSError as err:
                raise OutputError(f"cannot write: {err.strerror}", source=str(path)) from None
    finally:
        for tmp, _ in temps:
            Path(tmp).unlink(missing_ok=True)


def plan_csv(sim: Simulation, wheel_names: Sequence[str]) -> str:
    """A simulation as plan CSV text (the contract of ``swmr plan``)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(plan_columns(wheel_names))
    w.writerows(plan_rows(sim))
    return buf.getvalue()


def write_plan_csv(path: str | Path, sim: Simulation, wheel_names: Sequence[str]) -> None:
    """Write a simulation as a plan CSV, atomically."""
    atomic_write(path, plan_csv(sim, wheel_names))


def plan_json(
    sim: Simulation,
    wheel_names: Sequence[str],
    header: dict[str, object],
    predictions: bool = False,
) -> str:
    """The plan as JSON: the CSV contract's columns and rows, with a header object.

    Format: ``{"swmr_plan": 1, "header": {...}, "columns": [...], "rows": [[...], ...]}`` and,
    with ``predictions``, ``"predictions"``: per step the planned nu^1..nu^K, shape (T, K, 3).
    """
    cols = plan_columns(wheel_names)
    wheels = np.stack([sim.angles, sim.speeds, sim.rates], axis=2).reshape(sim.t.size, -1)
    numbers = np.column_stack([sim.t, sim.poses, sim.nu, wheels, sim.reference])
    rows = [
        [
            k,
            *numbers[k].tolist(),
            int(sim.iterations[k]),
            float(sim.solve_ms[k]),
            float(sim.cost[k]),
            sim.status[k],
        ]
        for k in range(sim.t.size)
    ]
    doc: dict[str, object] = {"swmr_plan": 1, "header": header, "columns": cols, "rows": rows}
    if predictions:
        doc["predictions"] = sim.predictions.tolist()
    return json.dumps(doc, indent=1, allow_nan=False) + "\n"


def predictions_csv(sim: Simulation) -> str:
    """Every step's predicted horizon: ``k,j,t,vx,vy,omega`` (planned at t_k for t_k + j*tau)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["k", "j", "t", "vx", "vy", "omega"])
    T, K, _ = sim.predictions.shape
    tau = float(sim.t[1] - sim.t[0]) if sim.t.size > 1 else 0.0
    for k in range(T):
        for j in range(K):
            t = sim.t[k] + (j + 1) * tau
            w.writerow([k, j + 1, repr(float(t)), *(repr(float(v)) for v in sim.predictions[k, j])])
    return buf.getvalue()


def predictions_path(plan_path: str | Path) -> Path:
    """Where ``--predictions`` writes next to a CSV plan: ``NAME.predictions.csv``."""
    p = Path(plan_path)
    return p.with_name(p.stem + ".predictions.csv")
