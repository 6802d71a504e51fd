"""The plan file contract, data only: columns, header keys, format version.

One home for what the writer, the audit, the bench, the plot and the interop readers all read.
A plan holds one row per step k = 0..T (row 0 is the start); CSV has a header row, JSON is
``{"swmr_plan": 1, "columns": [...], "rows": [...], "predictions": [...], "header": {...}}``.
"""

from __future__ import annotations

from collections.abc import Sequence
from enum import StrEnum

#: The JSON plan's version key, and the version this code writes and reads.
VERSION_KEY = "swmr_plan"
PLAN_VERSION = 1

#: The step and its time [s].
STEP: tuple[str, ...] = ("k", "t")
#: The world pose at t_k [m, m, rad]; the pose check runs when all three are present.
POSE: tuple[str, ...] = ("x", "y", "psi")
#: The chassis velocity nu^k, held over [t_k, t_k+1) [m/s, m/s, rad/s].
VELOCITY: tuple[str, ...] = ("vx", "vy", "omega")
#: Columns every plan must have.
REQUIRED: tuple[str, ...] = (*STEP, *VELOCITY)
#: Per wheel, after ``<wheel name>_``: angle [rad], signed speed [m/s], rate [rad/s].
WHEEL_PARTS: tuple[str, ...] = ("angle", "speed", "rate")
#: The same as column suffixes.
WHEEL_SUFFIXES: tuple[str, ...] = tuple(f"_{part}" for part in WHEEL_PARTS)
#: Per wheel, after ``<wheel name>_``, in layouts with ``module_force``: the module's force in
#: the split the planner found for the step into row k (row 0: u = 0), chassis frame [N].
FORCE_PARTS: tuple[str, ...] = ("fx", "fy")
#: The reference pose at t_k [m, m, rad].
REFERENCE: tuple[str, ...] = ("ref_x", "ref_y", "ref_psi")
#: What the step that planned nu^k did: subproblems, wall time [ms], whether that time was
#: over the layout's ``time_budget_ms`` (0 or 1; 0 without a budget), g, status.
OUTCOME: tuple[str, ...] = ("iterations", "solve_ms", "over_budget", "cost", "status")
#: The predictions file beside a CSV plan (``PLAN.predictions.csv``): the step that planned,
#: the horizon step j, its time [s] and nu^(k+j).
PREDICTION_COLUMNS: tuple[str, ...] = ("k", "j", "t", *VELOCITY)

#: The keys of a JSON plan's header, in the order written.
HEADER_KEYS: tuple[str, ...] = (
    "version",
    "robot",
    "limits",
    "planner",
    "plant",
    "cost",
    "constraints",
    "start",
    "reference",
    "summary",
    "method",
)


def wheel_column(wheel: str, part: str) -> str:
    """A wheel's column: ``wheel_column("fl", "angle")`` is ``fl_angle``."""
    return f"{wheel}_{part}"


def plan_columns(wheel_names: Sequence[str], forces: bool = False) -> list[str]:
    """Every column of a plan of these wheels, in file order (with ``forces``, the module
    force columns :data:`FORCE_PARTS` of every wheel after the wheel columns)."""
    wheels = [wheel_column(w, part) for w in wheel_names for part in WHEEL_PARTS]
    pushes = [wheel_column(w, part) for w in wheel_names for part in FORCE_PARTS] if forces else []
    return [*STEP, *POSE, *VELOCITY, *wheels, *pushes, *REFERENCE, *OUTCOME]


class PlanFormat(StrEnum):
    """A plan file's format."""

    csv = "csv"
    json = "json"
    traj = "traj"
    ros = "ros"


#: The format each extension means (``ros`` writes ``.json``).
EXTENSIONS = {".csv": PlanFormat.csv, ".json": PlanFormat.json, ".traj": PlanFormat.traj}
