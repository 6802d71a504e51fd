"""Options shared by several commands, and the CLI's small helpers: loading a layout with its
warnings, a progress bar."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from enum import StrEnum
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from ..errors import ConfigError
from .app import err, warn

if TYPE_CHECKING:
    from ..model.build import Model
    from ..model.config import Config

#: ``--plant`` of ``plan`` and ``bench`` (see motion.py).
PlantOption = Annotated[
    str,
    typer.Option(
        "--plant",
        help="How the simulated robot moves over a period: exact (the SE(2) exponential, an "
        "arc) or euler (forward Euler, the paper's setting).",
    ),
]
#: ``--prediction`` of ``plan`` and ``bench``.
PredictionOption = Annotated[
    str | None,
    typer.Option(
        "--prediction",
        help="Override planner.prediction: exact (the plant's arcs along the plan's "
        "headings) or first_order (eq. 19, the paper's).",
    ),
]
#: The option of every command that writes files: replace a file whose mode has no write bit.
ReplaceReadOnlyOption = Annotated[
    bool,
    typer.Option(
        "--replace-read-only",
        help="Replace an output file even when its mode has no write bit (it keeps its mode).",
    ),
]
#: ``--no-unwrap`` of the commands that read a reference.
NO_UNWRAP_HELP = "Keep the reference's psi as written (a jump above pi is then a fast turn)."
NoUnwrapOption = Annotated[bool, typer.Option("--no-unwrap", help=NO_UNWRAP_HELP)]


class StartMode(StrEnum):
    """Where a closed loop starts: at rest (the layout's ``[initial]``) or on the reference."""

    rest = "rest"
    reference = "reference"


def load(layout: Path) -> tuple[Config, Model]:
    """Read and build a layout, printing its warnings (one line each) before anything else."""
    from ..model.build import build_model
    from ..model.config import load_config

    config = load_config(layout)
    model = build_model(config, str(layout))
    for warning in model.warnings:
        warn(warning)
    return config, model


def with_motion(model: Model, plant: str, prediction: str | None) -> Model:
    """The model with the --plant and --prediction values, checked (a bad one is a one-line
    error naming the option, exit 2)."""
    from ..motion import PLANTS, PREDICTIONS

    for option, value, allowed in (
        ("--plant", plant, PLANTS),
        ("--prediction", prediction, PREDICTIONS),
    ):
        if value is not None and value not in allowed:
            what = option.lstrip("-")
            raise ConfigError(
                f"{value!r} is not a {what}; use {' or '.join(allowed)}", field=option
            )
    model = model.with_settings(plant=plant)
    return model if prediction is None else model.with_settings(prediction=prediction)


@contextmanager
def progress(
    quiet: bool, total: int, label: str = "planning"
) -> Iterator[Callable[[int, int], None] | None]:
    """A progress bar on stderr (none with --quiet), as a (done, total) callback."""
    if quiet:
        yield None
        return
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(
        TextColumn(label),
        BarColumn(),
        MofNCompleteColumn(),
        TimeElapsedColumn(),
        console=err,
        transient=True,
    ) as bar:
        task = bar.add_task("plan", total=total)
        yield lambda done, _t: bar.update(task, completed=done)


def int_list(text: str, field: str) -> list[int]:
    """``"1,3"`` as sorted distinct counts >= 1, or a ConfigError naming ``field``."""
    try:
        values = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise ConfigError(f"{text!r} is not a list like 1,3 of counts >= 1", field=field)
    return sorted(set(values))
