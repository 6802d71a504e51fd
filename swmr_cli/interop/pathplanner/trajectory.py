"""The trajectory PathPlannerLib itself generates from a ``.path`` and a ``settings.json`` (its
ideal trajectory), sampled every tau as its ``sample`` does.

PathPlannerLib reads paths and settings by name from ``<deploy>/pathplanner/``, where
``<deploy>`` is WPILib's ``getDeployDirectory()``: in simulation the ``deploy`` folder beside
the main script (for the ``swmr`` command, beside its executable), fixed for the process. To
read a path from anywhere, without changing the working directory and without writing into
the user's folders, the two files are copied into a temporary deploy tree, and the name
``getDeployDirectory`` in PathPlannerLib's ``path`` and ``config`` modules points there while
the library loads them (restored afterwards; the library has no hook of its own). The copy of
the path has its event markers' commands removed (robot code, which the library would try to
build from unregistered named commands, with a warning for each); markers, zones and
everything that times the path are kept.
"""

from __future__ import annotations

import json
import math
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from ...bounds import MAX_STEPS
from ...errors import SwmrError
from ...terms import Array
from .files import library
from .path import PathFile, read_path
from .settings import PathPlannerRobot, read_settings

#: The name the path has in the temporary deploy tree.
_NAME = "swmr"


@dataclass(frozen=True)
class IdealTrajectory:
    """PathPlannerLib's ideal trajectory of a path, sampled on a uniform grid.

    Attributes:
        path: The path file.
        robot: The robot config it was timed with.
        states: How many states the library's trajectory has.
        duration: Its total time [s].
        samples: One row per t_k = k * tau from 0 to the last at or before ``duration``:
            t [s], x, y [m], heading [rad] (unwrapped), vx, vy [m/s, field frame],
            omega [rad/s].
    """

    path: PathFile
    robot: PathPlannerRobot
    states: int
    duration: float
    samples: Array


@contextmanager
def _deploy_directory(modules: tuple[ModuleType, ...], root: str) -> Iterator[None]:
    """PathPlannerLib's modules look for their files under ``root`` while inside."""
    name = "getDeployDirectory"
    saved = [(m, getattr(m, name)) for m in modules]
    try:
        for m in modules:
            setattr(m, name, lambda: root)
        yield
    finally:
        for m, f in saved:
            setattr(m, name, f)


def _without_commands(doc: dict[str, Any]) -> dict[str, Any]:
    """The path document with every event marker's command removed."""
    out = dict(doc)
    out["eventMarkers"] = [{**m, "command": None} for m in doc["eventMarkers"]]
    return out


def _generate(lib: ModuleType, path: PathFile, settings: Path, error: type[SwmrError]) -> Any:
    """The library's ideal trajectory of ``path`` under the robot of ``settings``."""
    with tempfile.TemporaryDirectory(prefix="swmr-pathplanner-") as tmp:
        root = Path(tmp) / "deploy"
        folder = root / "pathplanner"
        (folder / "paths").mkdir(parents=True)
        (folder / "paths" / f"{_NAME}.path").write_text(
            json.dumps(_without_commands(path.doc)), encoding="utf-8"
        )
        (folder / "settings.json").write_bytes(settings.read_bytes())
        planner_path = lib.path.PathPlannerPath
        with _deploy_directory((lib.path, lib.config), str(root)):
            planner_path.clearPathCache()  # the library caches paths by name
            try:
                config = lib.config.RobotConfig.fromGUISettings()
                loaded = planner_path.fromPathFile(_NAME)
                return loaded.getIdealTrajectory(config)
            except Exception as e:  # the library's own refusal of a file the checks passed
                raise error(
                    f"PathPlannerLib cannot time it ({type(e).__name__}: {e}); open and save "
                    "the path and the robot config in PathPlanner",
                    source=path.source,
                ) from None
            finally:
                planner_path.clearPathCache()


def sample_grid(trajectory: Any, tau: float, source: str, error: type[SwmrError]) -> Array:
    """A library trajectory sampled at k * tau, k = 0, 1, ... up to its total time, by its own
    ``sample`` (see :attr:`IdealTrajectory.samples`)."""
    duration = float(trajectory.getTotalTimeSeconds())
    steps = duration / tau
    if not steps <= MAX_STEPS:
        raise error(
            f"spans {steps:.3g} steps of planner.tau; at most {MAX_STEPS} per run", source=source
        )
    t = tau * np.arange(math.floor(steps + 1e-9) + 1)
    out = np.empty((t.size, 7))
    out[:, 0] = t
    for k, time in enumerate(t):
        s = trajectory.sample(float(time))
        pose, v = s.pose, s.fieldSpeeds
        out[k, 1:] = (pose.X(), pose.Y(), pose.rotation().radians(), v.vx, v.vy, v.omega)
    out[:, 3] = np.unwrap(out[:, 3])
    return out


def ideal_trajectory(
    path: str | Path, settings: str | Path, tau: float, error: type[SwmrError]
) -> IdealTrajectory:
    """PathPlannerLib's ideal trajectory of a ``.path`` for the robot of a ``settings.json``,
    sampled every ``tau`` [s].

    Raises:
        SwmrError: of class ``error``: PathPlannerLib not installed (naming the install
            command), an unusable file (naming it and the field), or the library's refusal.
    """
    p, s = Path(path), Path(settings)
    planned = read_path(p, error)
    robot = read_settings(s, error)
    lib = library(error, str(p))
    trajectory = _generate(lib, planned, s, error)
    if trajectory is None:  # no ideal starting state (read_path requires one)
        raise error("PathPlannerLib gives it no ideal trajectory", source=str(p))
    return IdealTrajectory(
        path=planned,
        robot=robot,
        states=len(trajectory.getStates()),
        duration=float(trajectory.getTotalTimeSeconds()),
        samples=sample_grid(trajectory, tau, str(p), error),
    )
