"""The formats a plan is written in (CSV, JSON, Choreo ``.traj``, ROS 2), chosen by ``--format``
and the extension, and the plan files ``swmr check`` and ``swmr plot`` read (a Choreo ``.traj``
is read as the layout's robot runs it)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..closed_loop import Simulation
from ..errors import ConfigError, SwmrError
from ..model.build import Model
from ..model.config import Config
from ..outputs import check_targets, is_stdout
from ..planformat import EXTENSIONS, PlanFormat
from .writer import predictions_path


def plan_format(fmt: PlanFormat | None, output: Path) -> PlanFormat:
    """The plan format from ``--format`` and the extension, which must agree.

    Raises:
        ConfigError: an unknown extension, or one ``--format`` disagrees with.
    """
    suffix = output.suffix.lower()
    if suffix not in (*EXTENSIONS, ""):
        raise ConfigError(
            "unknown plan extension; use .csv, .json or .traj (or --format)",
            source=str(output),
            field="--output",
        )
    kind = fmt or EXTENSIONS.get(suffix, PlanFormat.csv)
    wanted = ".json" if kind is PlanFormat.ros else f".{kind.value}"
    if suffix and suffix != wanted:
        raise ConfigError(
            f"--format {kind.value} disagrees with the extension; use -o NAME{wanted}",
            source=str(output),
            field="--format",
        )
    return kind


def check_outputs(
    output: Path,
    kind: PlanFormat,
    predictions: bool,
    inputs: list[tuple[str | Path, str]],
    replace_read_only: bool = False,
) -> None:
    """Refuse outputs of ``swmr plan`` that would replace an input or cannot be written, before
    any planning.

    Args:
        inputs: (path, what) of every file the command reads.

    Raises:
        ConfigError, OutputError: naming the option and the fix.
    """
    if is_stdout(output):
        if kind not in (PlanFormat.csv, PlanFormat.json):
            raise ConfigError(
                "-o - (standard output) takes CSV or JSON plans; use --format csv or json",
                field="--format",
            )
        if predictions:
            raise ConfigError(
                "cannot go with -o - (standard output holds one file); write to -o PLAN.csv",
                field="--predictions",
            )
        return
    outputs: list[tuple[str | Path, str]] = [(output, "--output")]
    if predictions and kind is not PlanFormat.json:
        outputs.append((predictions_path(output), "--predictions"))
    check_targets(outputs, inputs, replace_read_only)


def interop_inputs(
    kind: PlanFormat, config: Config, layout: Path, choreo_config: Path | None
) -> dict[str, Any] | None:
    """What a ``.traj`` or ROS plan needs besides the plan, checked before planning: the
    ``.traj`` config block read from ``--choreo-config``, or None."""
    if choreo_config is not None and kind is not PlanFormat.traj:
        raise ConfigError("applies to .traj plans only; drop it", field="--choreo-config")
    if kind is PlanFormat.ros and config.robot.wheel_radius is None:
        raise ConfigError(
            "--format ros needs the drive wheel radius: add wheel_radius = R (m) under [robot]",
            source=str(layout),
            field="robot.wheel_radius",
        )
    if kind is PlanFormat.traj and choreo_config is not None:
        from ..interop.choreo.robot import read_robot

        return read_robot(choreo_config).as_traj_config()
    return None


def interop_text(
    kind: PlanFormat,
    config: Config,
    model: Model,
    sim: Simulation,
    output: Path,
    choreo_config: dict[str, Any] | None,
) -> str:
    """The plan as a Choreo ``.traj`` or as ROS 2 message-shaped JSON."""
    if kind is PlanFormat.ros:
        from ..interop.ros import ros_text

        radius = config.robot.wheel_radius
        assert radius is not None  # checked by interop_inputs before planning
        return ros_text(sim.t, sim.poses, sim.angles, sim.speeds, model.wheel_names, radius)
    from ..interop.choreo.robot import modules_by_position
    from ..interop.choreo.traj_write import config_from_layout, traj_text
    from .forces import row_forces

    if choreo_config is None:
        speed = [c.options.get("max") for c in config.constraints if c.type == "wheel_speed"]
        top = min((float(v) for v in speed if isinstance(v, int | float)), default=None)
        choreo_config = config_from_layout(model.positions, top, config.robot.wheel_radius)
    # a sample's forces are those of the step to the next sample; the last has no step after
    # it (what follows the plan is not planned): zeros, as its accelerations
    steps = row_forces(model, sim.nu[0], sim.nu)
    forces = None if steps is None else np.concatenate([steps[1:], np.zeros_like(steps[:1])])
    modules = modules_by_position(model.positions)
    return traj_text(output.stem, sim.t, sim.poses, sim.nu, choreo_config, forces, modules)


def pathplanner_settings(path: Path, given: Path | None, error: type[SwmrError]) -> Path | None:
    """The robot config a PathPlanner ``.path`` input is timed with (``given``, else its
    project's ``settings.json``), or None for another file.

    Raises:
        SwmrError: of class ``error``: no settings for a ``.path``; ``ConfigError``:
            ``--pathplanner-settings`` given for another file.
    """
    if path.suffix.lower() == ".path":
        from ..interop.pathplanner.path import settings_for

        return settings_for(path, given, error)
    if given is not None:
        raise ConfigError(
            "applies to PathPlanner .path files only; drop it", field="--pathplanner-settings"
        )
    return None


def read_plan_file(
    path: Path, model: Model, initial_angles: str | None, settings: Path | None = None
) -> Any:
    """A plan file for ``swmr check``: CSV or JSON by the audit's reader, a Choreo ``.traj``
    read as the layout's robot runs it, or a PathPlanner ``.path`` as the trajectory
    PathPlannerLib generates for it with the robot config ``settings``
    (``initial_angles``: ``"a,b,..."`` [rad], .traj and .path only).

    Raises:
        PlanError, ConfigError: an unusable file, or ``--initial-angles`` with another format.
    """
    from ..audit.planfile import load_plan

    suffix = path.suffix.lower()
    if suffix not in (".traj", ".path"):
        if initial_angles is not None:
            raise ConfigError(
                "applies to .traj and .path plans only; drop it", field="--initial-angles"
            )
        return load_plan(path)
    from ..interop.choreo.traj_plan import load_traj_plan, parse_angles

    angles = None if initial_angles is None else parse_angles(initial_angles, model.N)
    if suffix == ".path":
        from ..interop.pathplanner.reference import load_path_plan

        assert settings is not None  # see pathplanner_settings
        return load_path_plan(path, model, settings, angles)
    return load_traj_plan(path, model, angles)
