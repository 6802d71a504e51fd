"""One (point, reference) of a sweep, as a worker plans it: the point's layout validated as a
file's is, the closed loop, its figures (as ``swmr plan`` summarises a plan) and its audit
(the code of ``swmr check``), as one results row.

This is the function a Dask worker runs; it imports nothing of Dask, so that the same code
plans a point in the client (``--workers 0``) and on any worker.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..bench.measures import audited, plan_data
from ..closed_loop import Simulation, simulate
from ..errors import ConfigError, ReferenceFileError, SwmrError, one_line
from ..figures.summary import Stops, plan_summary
from ..model.build import Model, build_model
from ..model.config import parse_config
from .refs import Reference


@dataclass(frozen=True)
class Task:
    """What a worker needs to plan one row (plain data: it travels to the worker).

    Attributes:
        key: The row's resume key (a hash of the layout, the reference and the run settings).
        point: The point's index in the sweep's grid (or pairing).
        values: The point's parameter values, by parameter name.
        reference: The reference (data, not a path).
        layout: The point's layout as a TOML dict.
        source: What its errors name, e.g. ``layouts/imoro.toml (point 3)``.
        start: ``rest`` or ``reference``, as ``swmr plan --start``.
        plant: How the simulated robot moves (``swmr plan --plant``).
    """

    key: str
    point: int
    values: dict[str, float | int]
    reference: Reference
    layout: dict[str, Any]
    source: str
    start: str
    plant: str

    def row(self, status: str, error: str | None = None) -> dict[str, Any]:
        """The row's leading columns, with a status and (for a point not planned) why."""
        return {
            "point": self.point,
            **self.values,
            "reference": self.reference.name,
            "status": status,
            "error": None if error is None else one_line(error),
            "key": self.key,
        }


def plan_task(task: Task) -> dict[str, Any]:
    """Plan one row; every failure becomes the row's status and error (a point refused as a
    layout or a start state is ``invalid``, anything else that goes wrong ``failed``), so a
    worker returns a row whatever the point holds."""
    try:
        config = parse_config(task.layout, task.source)
        model = build_model(config, task.source).with_settings(plant=task.plant)
        samples = task.reference.samples(model.tau)
        sim = simulate(model, samples, task.start)
    except (ConfigError, ReferenceFileError) as e:
        if e.field == "--start":  # the sweep file's start, on this reference
            e.field, e.source = "start", e.source or task.reference.name
        e.source = e.source or task.source
        return task.row("invalid", e.one_line())
    except SwmrError as e:
        e.source = e.source or task.source
        return task.row("failed", e.one_line())
    except Exception as e:  # a bug must not stop the sweep: it is the row's error
        return task.row("failed", f"internal error: {type(e).__name__}: {e}")
    return {**task.row("ok"), **measures(model, sim)}


def measures(model: Model, sim: Simulation) -> dict[str, Any]:
    """A plan's figures as results columns (see :data:`swmr_cli.sweepformat.RESULT_COLUMNS`):
    the summary ``swmr plan`` prints, the audit of ``swmr check`` and the step times."""
    figures = plan_summary(model, sim)
    stops = Stops()
    stops.add(sim.rows())
    violating, _, failed = audited(model, plan_data(model, sim, "sweep"))
    pos, head = figures["position_error"], figures["heading_error"]
    active = [t for t in figures["binding"]["terms"] if t["active"]]
    ms = np.asarray(sim.solve_ms[1:], dtype=float)
    return {
        "steps": int(figures["steps"]),
        "max_position_error": float(pos["max"]),
        "rms_position_error": float(pos["rms"]),
        "final_position_error": float(pos["final"]),
        "max_heading_error": float(head["max"]),
        "rms_heading_error": float(head["rms"]),
        "metric_21": None if figures["metric_21"] is None else float(figures["metric_21"]),
        "binding": active[0]["term"] if active else None,
        "binding_share": float(active[0]["share"]) if active else 0.0,
        "binding_limits": "; ".join(f"{t['term']} {t['share']:.3f}" for t in active) or None,
        "violating_steps": int(violating),
        "failed_checks": ", ".join(failed) or None,
        "step_ms_median": float(np.median(ms)) if ms.size else None,
        "step_ms_p99": float(np.percentile(ms, 99)) if ms.size else None,
        "iterations_mean": figures["iterations_mean"],
        "infeasible_periods": int(stops.count),
        "failed_periods": int(stops.failed),
        "outcomes": "; ".join(f"{k} {v}" for k, v in figures["status"]["outcome"].items()),
        "depends_on_timing": model.time_budget_ms is not None,
    }


def worker_facts() -> tuple[str, str | None]:
    """What a worker plans with: its swmr version and its ``SWMR_PLUGINS`` (run on every
    worker before a sweep, so that a cluster with another swmr is named)."""
    from .. import __version__

    return __version__, os.environ.get("SWMR_PLUGINS")
