"""``swmr serve``: the planner as a process, JSON lines in and out."""

from __future__ import annotations

import io
import os
import sys
from pathlib import Path
from typing import Annotated

import typer

from ..errors import OutputError, SwmrError
from .app import app, err, fail, notes, warn
from .options import (
    NO_UNWRAP_HELP,
    load,
)


@app.command("serve")
def serve_cmd(
    layout: Annotated[Path, typer.Argument(help="Robot layout TOML file.")],
    ref: Annotated[
        Path | None,
        typer.Option("--ref", help="Reference CSV (t,x,y,psi); a request's t picks its window."),
    ] = None,
    no_unwrap: Annotated[bool, typer.Option("--no-unwrap", help=NO_UNWRAP_HELP)] = False,
    budget_ms: Annotated[
        float | None,
        typer.Option(
            "--budget-ms",
            min=0.0,
            help="Time budget per request \\[ms] (default: the layout's time_budget_ms, else "
            "half of tau); 0 plans without one (and without the plugin watchdog).",
        ),
    ] = None,
) -> None:
    """Run the planner as a process: JSON requests on stdin, one JSON answer per line on stdout.

    Each request line gets one answer line, flushed at once; a malformed request gets
    {"error": ...} and the process keeps serving; end of input ends it with exit code 0.
    """
    from ..serve import serve

    unwrapped: list[str] = []
    try:
        _, model = load(layout)
        if budget_ms is not None:  # 0: no budget at all
            model = model.with_settings(time_budget_ms=budget_ms or None)
        samples = None
        if ref is not None:
            from ..references.samples import load_samples

            samples = load_samples(ref, model.tau, not no_unwrap, unwrapped)
    except SwmrError as e:
        raise fail(e) from None
    notes(unwrapped)
    if sys.stdout is None or sys.stdin is None:  # started with >&- or <&-
        which = "output" if sys.stdout is None else "input"
        raise fail(
            OutputError(
                f"standard {which} is closed; start swmr serve with both connected",
                source="-",
            )
        )
    # a byte that is not UTF-8 is a malformed request (answered), not the end of the server
    if isinstance(sys.stdin, io.TextIOWrapper):
        sys.stdin.reconfigure(errors="replace")
    try:
        serve(
            model, samples, sys.stdin, sys.stdout, budget=budget_ms != 0, ready=_ready, notice=warn
        )
    except BrokenPipeError:  # the client closed our stdout: it is gone, as at end of input
        _stdout_gone()
    except OSError as e:  # a full device, a lost terminal: say so once, on stderr
        _stdout_gone()
        raise fail(
            OutputError(f"cannot write to standard output: {e.strerror or e}", source="-")
        ) from None
    except KeyboardInterrupt:
        raise typer.Exit(code=130) from None


def _stdout_gone() -> None:
    """Point standard output at /dev/null, so that Python's flush at exit raises no second
    error about the same lost output."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def _ready(line: str) -> None:
    """The ready line, on stderr (stdout carries only answers)."""
    err.print(f"swmr serve: {line}", highlight=False, soft_wrap=True, markup=False)
