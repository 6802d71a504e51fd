"""The typer app, its consoles, and the one place where an error becomes a message and an exit
code (2 for unusable input; 1 is a command's own verdict; 130 and 143 for the signals)."""

from __future__ import annotations

import signal
import sys
from typing import Any

import typer
from rich.console import Console
from rich.markup import escape

from ..errors import SwmrError, Terminated, one_line

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Feasible real-time motion planning for steerable-wheeled mobile robots.",
)
#: Standard output and standard error, as rich consoles.
out = Console()
err = Console(stderr=True)


@app.callback()
def _numbers_stay_quiet() -> None:
    """Every command: numpy's floating-point warnings (an overflow in a plan with 1e308 in
    it, a request's huge velocity) are not the user's business; the code checks finiteness
    where it matters, and what reaches the user is a message of its own."""
    import numpy as np

    np.seterr(all="ignore")


def _flags_take_no_value() -> None:
    """Show flags (--json, --quiet, --help, ...) in --help without a value type: recent typer
    labels them ``<bool>`` as if they took one."""
    from typer.core import TyperOption

    shown = getattr(TyperOption, "display_type_rich", None)
    if shown is None:  # an older typer, which shows no type for flags
        return

    def display_type_rich(self: TyperOption, ctx: Any) -> str | None:
        if self.is_flag and self.metavar is None:
            return None
        return shown(self, ctx)  # type: ignore[no-any-return]

    TyperOption.display_type_rich = display_type_rich  # type: ignore[method-assign]


_flags_take_no_value()


def fail(error: SwmrError) -> typer.Exit:
    """Print ``error`` as one line on stderr; the exit (code 2) to raise."""
    err.print(f"[bold red]error:[/] {escape(error.one_line())}", highlight=False, soft_wrap=True)
    return typer.Exit(code=2)


def warn(text: str, severe: bool = False) -> None:
    """A ``warning:`` line on stderr (red when ``severe``), one line whatever ``text`` holds."""
    style = "bold red" if severe else "bold yellow"
    err.print(f"[{style}]warning:[/] {escape(one_line(text))}", highlight=False, soft_wrap=True)


def notes(lines: list[str], console: Console | None = None) -> None:
    """``note:`` lines (stderr unless a console is given)."""
    for line in lines:
        (console or err).print(
            f"note: {one_line(line)}", highlight=False, soft_wrap=True, markup=False
        )


def _terminated(signum: int, _frame: object) -> None:
    """SIGTERM as an exit that unwinds: writers remove their temporary files on the way (and
    plugin wrappers let it through, see ``errors.STOPPING``)."""
    raise Terminated(128 + signum)


def main() -> None:
    """Console-script entry point."""
    signal.signal(signal.SIGTERM, _terminated)
    sys.exit(app())
