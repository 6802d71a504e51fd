"""``swmr init``: a commented starter layout, or one from a Choreo or PathPlanner robot."""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from ..errors import ConfigError, SwmrError, quoted
from ..outputs import atomic_write, refuse_overwriting_inputs
from .app import app, fail, out
from .options import (
    ReplaceReadOnlyOption,
)


class LayoutKind(StrEnum):
    """Starter layouts of ``swmr init``."""

    explicit = "explicit"
    rectangle = "rectangle"
    regular_polygon = "regular_polygon"


def _layout_from_robot(
    path: Path, choreo: Path | None, pathplanner: Path | None, steer_rate: float | None
) -> str:
    """``swmr init --from-choreo`` or ``--from-pathplanner``: the layout text for a Choreo or
    PathPlanner robot config."""
    if choreo is not None and pathplanner is not None:
        raise ConfigError("give one of --from-choreo and --from-pathplanner", field="--from-choreo")
    if choreo is None and pathplanner is None:
        raise ConfigError(
            "needs --from-choreo PATH.traj|PATH.chor or --from-pathplanner settings.json",
            field="--steer-rate",
        )
    option = "--from-choreo" if choreo is not None else "--from-pathplanner"
    if steer_rate is None or not steer_rate > 0:
        raise ConfigError(
            f"required with {option} (neither Choreo nor PathPlanner knows it): a swerve module "
            "typically turns at 10-30 rad/s",
            field="--steer-rate",
        )
    if choreo is not None:
        from ..interop.choreo.robot import layout_from_robot, read_robot

        return layout_from_robot(path.stem, read_robot(choreo), steer_rate)
    from ..interop.pathplanner.robot import layout_from_settings
    from ..interop.pathplanner.settings import drive_motor, read_settings

    assert pathplanner is not None
    robot = read_settings(pathplanner)
    return layout_from_settings(path.stem, robot, drive_motor(robot), steer_rate)


@app.command()
def init(
    path: Annotated[Path, typer.Argument(help="Layout TOML file to create.")],
    layout: Annotated[LayoutKind, typer.Option(help="Wheel layout.")] = LayoutKind.rectangle,
    length: Annotated[float, typer.Option(min=0.0, help="rectangle: wheelbase \\[m].")] = 0.6,
    width: Annotated[float, typer.Option(min=0.0, help="rectangle: track \\[m].")] = 0.4,
    count: Annotated[int, typer.Option(min=2, help="regular_polygon: wheels.")] = 3,
    radius: Annotated[float, typer.Option(min=0.0, help="regular_polygon: radius \\[m].")] = 0.3,
    phase: Annotated[float, typer.Option(help="regular_polygon: first wheel \\[rad].")] = 0.0,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file.")] = False,
    from_choreo: Annotated[
        Path | None,
        typer.Option("--from-choreo", help="Take the robot from a Choreo .traj or .chor file."),
    ] = None,
    from_pathplanner: Annotated[
        Path | None,
        typer.Option("--from-pathplanner", help="Take the robot from a PathPlanner settings.json."),
    ] = None,
    steer_rate: Annotated[
        float | None,
        typer.Option(
            "--steer-rate",
            min=0.0,
            help="--from-choreo, --from-pathplanner: steering-rate limit \\[rad/s].",
        ),
    ] = None,
    replace_read_only: ReplaceReadOnlyOption = False,
) -> None:
    """Write a commented starter layout TOML."""
    from ..model.starter import starter_layout

    try:
        if path.is_dir():
            raise ConfigError("is a folder; give a file name", source=str(path))
        if path.exists() and not force:
            raise ConfigError("exists; choose another name or pass --force", source=str(path))
        if not path.parent.exists():
            raise ConfigError("folder does not exist; create it first", source=str(path.parent))
        sources = [(from_choreo, "the --from-choreo file")]
        sources.append((from_pathplanner, "the --from-pathplanner file"))
        given = [(p, what) for p, what in sources if p is not None]
        if given:
            refuse_overwriting_inputs([(path, "PATH")], given)
        if given or steer_rate is not None:
            text = _layout_from_robot(path, from_choreo, from_pathplanner, steer_rate)
            atomic_write(path, text, replace_read_only)
            ref = "PATH.traj" if from_pathplanner is None else "PATH.path"
            out.print(
                f"wrote {escape(quoted(path))}; try: swmr plan {escape(quoted(path))} --ref {ref}",
                highlight=False,
            )
            return
        try:
            text = starter_layout(
                path.stem,
                layout.value,
                length=length,
                width=width,
                count=count,
                radius=radius,
                phase=phase,
            )
        except SwmrError as e:  # an option the layout refuses: name the option
            leaf = (e.field or "").rsplit(".", 1)[-1]
            e.source, e.field = None, f"--{leaf}" if leaf else None
            raise
        atomic_write(path, text, replace_read_only)
    except SwmrError as e:
        raise fail(e) from None
    out.print(
        f"wrote {escape(quoted(path))}; try: swmr plan {escape(quoted(path))} --ref REF.csv",
        highlight=False,
    )
