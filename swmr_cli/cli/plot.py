"""``swmr plot``: draw a plan, a bench comparison or a sweep's results."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer
from rich.markup import escape

from ..errors import ConfigError, SwmrError, quoted
from ..outputs import refuse_overwriting_inputs, writable_target
from .app import app, fail, out
from .options import (
    ReplaceReadOnlyOption,
    load,
)


@app.command("plot")
def plot_cmd(
    plan_file: Annotated[
        Path,
        typer.Argument(
            metavar="PLAN",
            help="Plan CSV, JSON or Choreo .traj, a bench JSON, or swmr sweep results.",
        ),
    ],
    output: Annotated[
        Path, typer.Option("-o", "--output", help="Figure to write (.png, .svg or .pdf).")
    ],
    layout: Annotated[
        Path | None,
        typer.Option(help="The plan's layout TOML; required for CSV and .traj plans."),
    ] = None,
    replace_read_only: ReplaceReadOnlyOption = False,
) -> None:
    """Draw a plan (path, steering, wheel speeds, tracking error), a bench comparison, or a
    sweep's results (a heatmap of two swept parameters with the target's boundary, a line per
    reference for one).

    Needs matplotlib: pip install "swmr\\[plot]". Steps that swmr check flags are marked red.
    """
    from ..figures.plot import plot

    try:
        inputs: list[tuple[str | Path, str]] = [(plan_file, "the plan")]
        if layout is not None:
            inputs.append((layout, "the layout (--layout)"))
        refuse_overwriting_inputs([(output, "--output")], inputs)
        # a symlink's target; a device, FIFO or read-only file is refused
        target = writable_target(output, replace_read_only)
        if target.suffix.lower() != output.suffix.lower():
            raise ConfigError(
                f"links to {target}, whose extension differs; give the figure's own path",
                source=str(output),
                field="--output",
            )
        model = None if layout is None else load(layout)[1]
        what = plot(plan_file, target, model, replace_read_only)
    except SwmrError as e:
        raise fail(e) from None
    out.print(f"wrote {escape(quoted(output))} ({what})", highlight=False, soft_wrap=True)
