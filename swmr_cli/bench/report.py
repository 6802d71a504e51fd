"""The bench report: JSON, tables and Markdown."""

from __future__ import annotations

import json
import math
import os
import platform
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..model.build import Model
from ..model.config import Config
from .measures import RESULT_KEYS, MethodResult


def _version(dist: str) -> str | None:
    try:
        return metadata.version(dist)
    except metadata.PackageNotFoundError:
        return None


def machine() -> dict[str, Any]:
    """The machine the bench ran on."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    load = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    return {
        "cpu": cpu,
        "arch": platform.machine(),
        "cores": os.cpu_count(),
        "system": platform.platform(),
        "python": platform.python_version(),
        "load_average": load,
    }


def versions() -> dict[str, str | None]:
    """Versions of swmr and of every solver and modelling package the bench may use."""
    out: dict[str, str | None] = {"swmr": __version__}
    for dist in ("numpy", "scipy", "clarabel", "qpsolvers", "piqp", "casadi", "cvxpy"):
        out[dist] = _version(dist)
    return out


def report(
    outcomes: list[MethodResult],
    scenario: dict[str, Any],
    notes: list[str],
    scaling: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """The JSON document ``swmr bench -o`` writes."""
    doc: dict[str, Any] = {
        "swmr_bench": 1,
        "machine": machine(),
        "versions": versions(),
        "scenario": scenario,
        "results": [o.to_dict() for o in outcomes],
        "notes": list(notes),
    }
    if scaling is not None:
        doc["scaling"] = scaling
    return doc


def json_text(doc: dict[str, Any]) -> str:
    """The document as JSON text with every non-finite number written as null (JSON has no
    NaN or infinity: a method that diverged has no metric, rather than an invalid file)."""

    def clean(value: Any) -> Any:
        if isinstance(value, float) and not math.isfinite(value):
            return None
        if isinstance(value, dict):
            return {k: clean(v) for k, v in value.items()}
        if isinstance(value, list | tuple):
            return [clean(v) for v in value]
        return value

    return json.dumps(clean(doc), indent=1, allow_nan=False) + "\n"


def _is_one_of(value: object, types: tuple[type, ...]) -> bool:
    """A JSON value of one of ``types`` (an integer counts as a float; a bool as nothing else)."""
    if isinstance(value, bool):
        return bool in types
    if value is None:
        return type(None) in types
    if isinstance(value, float):
        return float in types and math.isfinite(value)
    if isinstance(value, int):
        return int in types or float in types
    return isinstance(value, tuple(t for t in types if t not in (bool, type(None))))


def validate(doc: object) -> list[str]:
    """Problems of a bench JSON document against its schema (empty when it conforms)."""
    problems: list[str] = []
    if not isinstance(doc, dict):
        return ["the top level must be an object"]
    if doc.get("swmr_bench") != 1:
        problems.append("swmr_bench must be 1")
    for key in ("machine", "versions", "scenario"):
        if not isinstance(doc.get(key), dict):
            problems.append(f"{key} must be an object")
    results = doc.get("results")
    if not isinstance(results, list):
        return [*problems, "results must be a list"]
    for i, entry in enumerate(results):
        if not isinstance(entry, dict):
            problems.append(f"results[{i}] must be an object")
            continue
        if set(entry) != set(RESULT_KEYS):
            problems.append(f"results[{i}] keys {sorted(entry)} differ from {sorted(RESULT_KEYS)}")
            continue
        for key, types in RESULT_KEYS.items():
            if not _is_one_of(entry[key], types):
                problems.append(f"results[{i}].{key} is {type(entry[key]).__name__}")
        if isinstance(entry.get("step_ms"), list) and not all(
            _is_one_of(v, (float,)) for v in entry["step_ms"]
        ):
            problems.append(f"results[{i}].step_ms must hold numbers")
    return problems


#: Columns of the table and the Markdown report.
COLUMNS: tuple[str, ...] = (
    "method",
    "solved",
    "median ms",
    "p90 ms",
    "max ms",
    "x proposed",
    "violating steps",
    "worst violation",
    "predicted cone miss",
    "predicted steer / limit",
    "metric (21)",
    "max pos. error [m]",
    "refines",
)


#: The terminal's tables, each under 80 columns: (title, columns of :data:`COLUMNS`). "solved"
#: says the method had a command it took for feasible in every period (no ``infeasible`` or
#: ``solver_failed`` status); "violating steps" is what the audit of ``swmr check`` finds in
#: the executed rows, so a method can say yes to the first and still break limits.
TABLES: tuple[tuple[str, tuple[str, ...]], ...] = (
    ("time per step", ("method", "solved", "median ms", "p90 ms", "max ms", "x proposed")),
    (
        "limits (audited executed rows; predicted horizons)",
        (
            "method",
            "violating steps",
            "worst violation",
            "predicted cone miss",
            "predicted steer / limit",
        ),
    ),
    ("tracking", ("method", "metric (21)", "max pos. error [m]", "refines")),
)


def table_rows(outcomes: list[MethodResult]) -> list[list[str]]:
    """Cells under :data:`COLUMNS`; "x proposed" divides each median by the median of
    ``proposed`` at the same iteration count (1 iteration for methods without one)."""
    medians = {
        o.config.iterations or 0: float(np.median(o.step_ms))
        for o in outcomes
        if o.config.method == "proposed" and o.step_ms
    }
    base1 = medians.get(1, medians[min(medians)] if medians else None)
    rows = []
    for o in outcomes:
        d = o.to_dict()
        ref = medians.get(o.config.iterations, base1) if o.config.iterations else base1
        ratio = "-" if not ref or not o.step_ms else f"{d['median_ms'] / ref:.2f}"
        metric = "-" if d["metric"] is None else f"{d['metric']:.4f}"
        refines = "-" if d["refines"] is None else ("yes" if d["refines"] else "no")
        rows.append(
            [
                o.config.label,
                "yes" if d["feasible"] else "no",
                f"{d['median_ms']:.3f}",
                f"{d['p90_ms']:.3f}",
                f"{d['max_ms']:.3f}",
                ratio,
                str(d["violating_steps"]),
                f"{d['worst_violation']:.3g}",
                f"{d['predicted_violation']:.3g}",
                f"{o.predicted.steering:.4f}",
                metric,
                f"{d['max_position_error']:.4f}",
                refines,
            ]
        )
    return rows


def plain_table(outcomes: list[MethodResult]) -> str:
    """The table as plain aligned text with every number in full (for pipes and files)."""
    rows = [list(COLUMNS), *table_rows(outcomes)]
    widths = [max(len(r[j]) for r in rows) for j in range(len(COLUMNS))]
    lines = [
        "  ".join(
            c.ljust(w) if j == 0 else c.rjust(w)
            for j, (c, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in rows
    ]
    return "\n".join(line.rstrip() for line in lines)


def markdown(doc: dict[str, Any], outcomes: list[MethodResult]) -> str:
    """The Markdown report: scenario, machine, versions, the table, notes, scaling."""
    sc, mc = doc["scenario"], doc["machine"]
    lines = [
        f"# swmr bench: {sc['robot']} on {sc['reference']}",
        "",
        f"- scenario: {sc['layout']}, {sc['steps']} steps, start {sc['start']}, "
        f"K = {sc['horizon']}, tau = {sc['tau']} s, {sc['repeat']} timed round(s) per method",
        f"- machine: {mc['cpu']}, {mc['cores']} cores, {mc['system']}, python {mc['python']}",
        "- versions: " + ", ".join(f"{k} {v}" for k, v in doc["versions"].items() if v is not None),
        "",
        "| " + " | ".join(COLUMNS) + " |",
        "|" + "---|" * len(COLUMNS),
    ]
    lines += ["| " + " | ".join(r) + " |" for r in table_rows(outcomes)]
    extra = [
        f"- {o.config.label} breaks (swmr check): {', '.join(o.failed_checks)}"
        for o in outcomes
        if o.failed_checks
    ]
    extra += [f"- note: {note}" for note in doc.get("notes", [])]
    if extra:
        lines += ["", *extra]
    scaling = doc.get("scaling")
    if scaling:
        lines += ["", f"## Scaling of proposed ({scaling['iterations']} iteration(s))", ""]
        for axis in ("K", "N"):
            s = scaling[axis]
            pts = ", ".join(
                f"{axis} = {n}: {v:.3f} ms" for n, v in zip(s["sizes"], s["median_ms"], strict=True)
            )
            lines.append(f"- {axis} ({s['fixed']}): {pts}; exponent {s['exponent']:.2f}")
    return "\n".join(lines) + "\n"


def report_scenario(
    config: Config,
    model: Model,
    layout: Path,
    ref: Path,
    samples: Any,
    start: str,
    counts: list[int],
    methods: list[str],
    repeat: int,
) -> dict[str, Any]:
    """The report's ``scenario``: what every method ran, with which settings."""
    return {
        "layout": str(layout),
        "robot": model.name,
        "wheels": list(model.wheel_names),
        "reference": str(ref),
        "steps": int(samples.shape[0] - 1),
        "start": start,
        "plant": model.plant,
        "prediction": model.prediction,
        "tau": model.tau,
        "horizon": model.K,
        "rho": model.rho,
        "steer_rate": model.steer_rate,
        "cost": [
            c.model_dump()
            for c in (config.cost if isinstance(config.cost, list) else [config.cost])
        ],
        "constraints": [c.model_dump() for c in config.constraints],
        "iterations": counts,
        "methods": methods,
        "repeat": repeat,
        "timed_steps": "every period but the first (which builds the solver), every round",
    }
