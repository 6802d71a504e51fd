"""Solver backends: a backend-neutral conic program and the protocol a solver implements.

Two backends ship: ``clarabel`` (:class:`~swmr_cli.backends.clarabel_.ClarabelBackend`) and
``native``, the compiled interior-point solver of :mod:`swmr_cli.backends.native`, built
from C at install time when a compiler is present. :func:`default_backend` is the native one
when it was built, Clarabel otherwise; :func:`backend_info` says which and why.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import SolverError
from .base import (
    Backend,
    ConeKind,
    ConeSpec,
    ConicProgram,
    SolveResult,
    SolverOptions,
    SolverSession,
    SolveStatus,
    primal_violation,
    solve_once,
)

#: Names :func:`backend_by_name` knows, the default's preference first.
BACKEND_NAMES = ("native", "clarabel")


def native_available() -> bool:
    """The compiled backend's extension was built and imports."""
    from . import native

    return native.available()


def backend_by_name(name: str) -> Backend:
    """A new backend object by name: ``native`` (compiled) or ``clarabel``.

    Raises:
        SolverError: an unknown name, or ``native`` when its extension was not built.
    """
    key = name.strip().lower()
    if key == "clarabel":
        from .clarabel_ import ClarabelBackend

        return ClarabelBackend()
    if key == "native":
        from . import native

        if not native.available():
            raise SolverError(
                f"the native backend is not built ({native.BUILD_ERROR}); reinstall with a C "
                "compiler, or use the clarabel backend"
            )
        return native.NativeBackend()
    raise SolverError(f"unknown solver backend {name!r}; use one of {', '.join(BACKEND_NAMES)}")


def default_backend() -> Backend:
    """The backend the planner uses unless told otherwise: the compiled one (``native``)
    when it was built, else Clarabel."""
    return backend_by_name("native" if native_available() else "clarabel")


def active_backend_name() -> str:
    """The name of the backend :func:`default_backend` returns (``native`` or ``clarabel``)."""
    return "native" if native_available() else "clarabel"


@dataclass(frozen=True)
class BackendInfo:
    """What the CLI can report about the solver backends.

    Attributes:
        active: The default backend's name.
        native_built: The compiled backend's extension imports.
        native_error: Why it does not (the import error), or None.
    """

    active: str
    native_built: bool
    native_error: str | None


def backend_info() -> BackendInfo:
    """Which backend is active and whether the compiled one is built (for ``swmr`` to show)."""
    from . import native

    return BackendInfo(active_backend_name(), native.available(), native.BUILD_ERROR)


__all__ = [
    "BACKEND_NAMES",
    "Backend",
    "BackendInfo",
    "ConeKind",
    "ConeSpec",
    "ConicProgram",
    "SolveResult",
    "SolveStatus",
    "SolverOptions",
    "SolverSession",
    "active_backend_name",
    "backend_by_name",
    "backend_info",
    "default_backend",
    "native_available",
    "primal_violation",
    "solve_once",
]
