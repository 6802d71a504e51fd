"""Baselines of the paper's Table II behind the planner's ``step`` interface, for ``swmr bench``."""

from __future__ import annotations

from .common import SUPPORTED_CONSTRAINTS, SUPPORTED_COSTS, BaselineResult, supported

__all__ = ["SUPPORTED_CONSTRAINTS", "SUPPORTED_COSTS", "BaselineResult", "supported"]
