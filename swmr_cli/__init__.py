"""swmr: real-time, provably feasible motion planning for steerable-wheeled mobile robots."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("swmr")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0"

__all__ = ["__version__"]
