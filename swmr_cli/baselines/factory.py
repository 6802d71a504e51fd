"""Planners of `swmr plan --method` and `swmr bench`: the proposed planner or a baseline."""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Callable
from typing import Any

from ..errors import ConfigError
from ..model.build import Model
from ..terms import Array

#: SQP steps of the e-LMPC variants (their ``iterations`` in the report's refinability test).
SQP_STEPS: dict[str, int] = {"elmpc": 1, "elmpc2": 2}


def planner_factory(method: str, iterations: int | None = None) -> Callable[..., Any] | None:
    """The ``make_planner`` of :func:`swmr_cli.closed_loop.simulate` for a method (None for
    ``proposed``, the default planner).

    Args:
        method: One of :data:`METHODS`.
        iterations: SQP steps for ``elmpc`` (default 1); ignored by the others (``proposed``
            and ``cvxpy`` read ``model.max_iterations``).
    """
    if method == "proposed":
        return None
    if method in ("elmpc", "elmpc2"):
        from .elmpc import ELMPC

        steps = SQP_STEPS[method] if iterations is None or method == "elmpc2" else iterations

        def make(model: Model, nu0: Array, angles: Array | None) -> Any:
            return ELMPC(model, nu0, angles, sqp_steps=steps)

        return make
    module, name = {
        "ipopt": ("ipopt", "IPOPT"),
        "slsqp": ("slsqp", "SLSQP"),
        "cvxpy": ("cvxpy_", "CVXPY"),
    }[method]
    cls: Callable[..., Any] = getattr(importlib.import_module(f".{module}", __package__), name)
    return cls


def method_planner(method: str, model: Model, iterations: int | None, layout: str) -> Any:
    """``make_planner`` for ``swmr plan --method`` (None for the proposed planner).

    Raises:
        ConfigError: a baseline that does not support this layout, naming ``layout``.
    """
    if method == "proposed":
        return None
    from . import supported

    try:
        supported(model, method)
    except ConfigError as e:
        e.source = e.source or layout
        raise
    return planner_factory(method, iterations)
