"""``swmr init``: a commented starter layout, or one from a Choreo robot."""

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


def _layout_from_choreo(path: Path, source: Path | None, steer_rate: float | None) -> str:
    """``swmr init --from-choreo``: the layout text for a Choreo robot config."""
    from ..interop.choreo.robot import layout_from_robot, read_robot

    if source is None:
        raise ConfigError("needs --from-choreo PATH.traj|PATH.chor", field="--steer-rate")
    if steer_rate is None or not steer_rate > 0:
        raise ConfigError(
            "required with --from-choreo (Choreo does not know it): a swerve module typically "
            "turns at 10-30 rad/s",
            field="--steer-rate",
        )
    return layout_from_robot(path.stem, read_robot(source), steer_rate)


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
    steer_rate: Annotated[
        float | None,
        typer.Option("--steer-rate", min=0.0, help="--from-choreo: steering-rate limit \\[rad/s]."),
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
        if from_choreo is not None:
            refuse_overwriting_inputs([(path, "PATH")], [(from_choreo, "the --from-choreo file")])
        if from_choreo is not None or steer_rate is not None:
            text = _layout_from_choreo(path, from_choreo, steer_rate)
            atomic_write(path, text, replace_read_only)
            out.print(
                f"wrote {escape(quoted(path))}; try: swmr plan {escape(quoted(path))} "
                "--ref PATH.traj",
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
