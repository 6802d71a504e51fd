"""The header of a JSON plan: the layout, limits and planner settings it was made with, and its
summary (the header comes last in the file: the summary is known only at the end)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from .. import __version__
from ..model.build import Model
from ..model.config import Config
from ..planformat import HEADER_KEYS


def plan_header(
    config: Config,
    model: Model,
    start: str,
    ref: Path,
    figures: dict[str, Any],
    method: str = "proposed",
) -> dict[str, Any]:
    """The header of a plan of ``model`` (read from ``config``) along ``ref``.

    Args:
        start: ``rest`` or ``reference`` (as ``plan --start``).
        figures: The plan's summary (``PlanFigures.result()``).
        method: The planner that made it (``plan --method``).
    """
    header = {
        "version": __version__,
        "robot": {
            "name": model.name,
            "wheels": [
                {"name": n, "position": [float(v) for v in model.positions[i]]}
                for i, n in enumerate(model.wheel_names)
            ],
        },
        "limits": config.limits.model_dump(),
        "planner": {
            "tau": model.tau,
            "horizon": model.K,
            "max_iterations": model.max_iterations,
            "rho": model.rho,
            "tolerance": model.tolerance,
            "time_budget_ms": model.time_budget_ms,
            "prediction": model.prediction,
        },
        "plant": model.plant,
        "cost": [
            c.model_dump()
            for c in (config.cost if isinstance(config.cost, list) else [config.cost])
        ],
        "constraints": [c.model_dump() for c in config.constraints],
        "start": start,
        "reference": str(ref),
        "summary": figures,
        "method": method,
    }
    assert tuple(header) == HEADER_KEYS  # the contract of planformat
    return header
