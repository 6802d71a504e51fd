"""The methods `swmr bench` compares, and which of them a layout and this machine support."""

from __future__ import annotations

import importlib
import importlib.util
from collections.abc import Sequence
from dataclasses import dataclass

from ..baselines import supported
from ..baselines.factory import SQP_STEPS
from ..errors import ConfigError
from ..model.build import Model

#: Every method, in the order of the reports.
METHODS: tuple[str, ...] = ("proposed", "cvxpy", "elmpc", "elmpc2", "ipopt", "slsqp")


#: Methods run at each ``--iterations`` value; the others have a fixed iteration count.
ITERATED: tuple[str, ...] = ("proposed", "cvxpy")


#: Package each method needs beyond the core, and the extra that installs it.
NEEDS: dict[str, tuple[str, str]] = {
    "cvxpy": ("cvxpy", "bench"),
    "ipopt": ("casadi", "bench"),
    "elmpc": ("piqp", "core"),
    "elmpc2": ("piqp", "core"),
}


def missing_package(method: str) -> str | None:
    """A one-line note when the method's package is not installed, else None."""
    need = NEEDS.get(method)
    if need is None or importlib.util.find_spec(need[0]) is not None:
        return None
    package, extra = need
    how = 'pip install "swmr[bench]"' if extra == "bench" else f"pip install {package}"
    return f"{method}: skipped, {package} is not installed ({how})"


@dataclass(frozen=True)
class Config:
    """One row of the bench: a method at an iteration count (None when it has none)."""

    method: str
    iterations: int | None

    @property
    def label(self) -> str:
        """``proposed x1``, ``elmpc``, ..."""
        return self.method if self.iterations is None else f"{self.method} x{self.iterations}"

    def report_iterations(self) -> int | None:
        """``iterations`` in the JSON: the count for iterated methods, SQP steps for e-LMPC."""
        return self.iterations if self.method in ITERATED else SQP_STEPS.get(self.method)


def configs(methods: Sequence[str], iterations: Sequence[int]) -> list[Config]:
    """The bench's rows in report order."""
    out: list[Config] = []
    for method in methods:
        if method in ITERATED:
            out.extend(Config(method, it) for it in iterations)
        else:
            out.append(Config(method, None))
    return out


def select_methods(model: Model, methods: Sequence[str] | None) -> tuple[list[str], list[str]]:
    """The methods to run and one-line notes on those skipped.

    Methods whose package is missing are skipped with a note. A method that cannot honour the
    layout's terms is refused when asked for by name and skipped with a note otherwise.

    Raises:
        ConfigError: an unknown method, or a named method that cannot honour the layout.
    """
    explicit = methods is not None
    chosen = list(METHODS if methods is None else methods)
    if not chosen:
        raise ConfigError(f"no method given; choose from {', '.join(METHODS)}", field="--methods")
    for method in chosen:
        if method not in METHODS:
            raise ConfigError(
                f"unknown method {method!r}; choose from {', '.join(METHODS)}", field="--methods"
            )
    run: list[str] = []
    notes: list[str] = []
    for method in dict.fromkeys(chosen):
        missing = missing_package(method)
        if missing:
            notes.append(missing)
            continue
        if method != "proposed":
            try:
                supported(model, method)
            except ConfigError as e:
                if explicit:
                    raise
                notes.append(f"{method}: skipped, {e.one_line()}")
                continue
        run.append(method)
    return run, notes


def _model_for(model: Model, config: Config) -> Model:
    if config.method in ITERATED and config.iterations is not None:
        return model.with_settings(max_iterations=config.iterations)
    return model
