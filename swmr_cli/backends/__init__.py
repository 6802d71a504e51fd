"""Solver backends: a backend-neutral conic program and the protocol a solver implements."""

from __future__ import annotations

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


def default_backend() -> Backend:
    """The backend the planner uses unless told otherwise (Clarabel)."""
    from .clarabel_ import ClarabelBackend

    return ClarabelBackend()


__all__ = [
    "Backend",
    "ConeKind",
    "ConeSpec",
    "ConicProgram",
    "SolveResult",
    "SolveStatus",
    "SolverOptions",
    "SolverSession",
    "default_backend",
    "primal_violation",
    "solve_once",
]
