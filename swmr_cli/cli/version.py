"""``swmr version``."""

from __future__ import annotations

from .app import app, out


@app.command()
def version() -> None:
    """Print the version and the solver backend the planner uses by default."""
    from .. import __version__
    from ..backends import backend_info

    info = backend_info()
    why = "" if info.native_built else f" (native not built: {info.native_error})"
    out.print(f"{__version__}\nbackend: {info.active}{why}", highlight=False, soft_wrap=True)
