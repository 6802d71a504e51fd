"""``swmr version``."""

from __future__ import annotations

from .app import app, out


@app.command()
def version() -> None:
    """Print the version, the solver backend the planner uses by default and whether the
    compiled kernels of the step are in use."""
    from .. import __version__, kernels
    from ..backends import backend_info

    info = backend_info()
    why = "" if info.native_built else f" (native not built: {info.native_error})"
    used = "compiled" if kernels.available() else f"Python ({kernels.BUILD_ERROR})"
    out.print(
        f"{__version__}\nbackend: {info.active}{why}\nkernels: {used}",
        highlight=False,
        soft_wrap=True,
    )
