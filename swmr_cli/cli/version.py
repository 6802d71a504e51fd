"""``swmr version``."""

from __future__ import annotations

from .app import app, out


@app.command()
def version() -> None:
    """Print the version."""
    from .. import __version__

    out.print(__version__)
