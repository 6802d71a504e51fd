"""swmr: real-time, provably feasible motion planning for steerable-wheeled mobile robots.

The public API, for a control loop of your own::

    import swmr_cli as swmr

    model = swmr.load_layout("layouts/imoro.toml")
    planner = swmr.Planner(model)
    result = planner.step(pose, reference_window, swmr.Measured(velocity=v, angles=a))
    result.command, result.modules  # chassis velocity; per-wheel angle, speed, rate

docs/python.md has a complete 100 Hz loop. The names load on first use (PEP 562), so that
``swmr --help`` and ``swmr version`` do not import the solver stack.
"""

from __future__ import annotations

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .errors import (
    ConfigError,
    OutputError,
    PlanError,
    PluginError,
    ReferenceFileError,
    SolverError,
    StateError,
    SwmrError,
)
from .status import First, Outcome, Status

if TYPE_CHECKING:
    from .backends import Backend, SolveStatus
    from .closed_loop import Simulation, simulate
    from .model.build import Model, build_model
    from .motion import integrate
    from .planner.budget import BudgetWarning
    from .planner.results import Measured, ModuleState, StepResult, WarmUp
    from .planner.stateful import Planner
    from .references.samples import read_reference, resample, window

try:
    __version__ = version("swmr")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

#: Where each lazily loaded public name lives.
_LAZY = {
    "Backend": ".backends",
    "SolveStatus": ".backends",
    "Model": ".model.build",
    "build_model": ".model.build",
    "integrate": ".motion",
    "Measured": ".planner.results",
    "ModuleState": ".planner.results",
    "StepResult": ".planner.results",
    "WarmUp": ".planner.results",
    "BudgetWarning": ".planner.budget",
    "Planner": ".planner.stateful",
    "read_reference": ".references.samples",
    "resample": ".references.samples",
    "window": ".references.samples",
    "Simulation": ".closed_loop",
    "simulate": ".closed_loop",
}


def __getattr__(name: str) -> Any:
    """The public names of the planner's stack, imported on first use."""
    if name in _LAZY:
        value = getattr(import_module(_LAZY[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def load_layout(path: str | Path) -> Model:
    """Read, validate and compile a layout TOML file into the planner's model.

    Args:
        path: The layout file.

    Raises:
        ConfigError: the file is missing, malformed or inconsistent (the message names the
            file, the field and the fix).
        PluginError: a plugin it names is unknown or broken.
    """
    from .model.build import build_model
    from .model.config import load_config

    return build_model(load_config(path), str(path))


__all__ = [
    "Backend",
    "BudgetWarning",
    "ConfigError",
    "First",
    "Measured",
    "Model",
    "ModuleState",
    "Outcome",
    "OutputError",
    "PlanError",
    "Planner",
    "PluginError",
    "ReferenceFileError",
    "Simulation",
    "SolveStatus",
    "SolverError",
    "StateError",
    "Status",
    "StepResult",
    "SwmrError",
    "WarmUp",
    "__version__",
    "build_model",
    "integrate",
    "load_layout",
    "read_reference",
    "resample",
    "simulate",
    "window",
]
