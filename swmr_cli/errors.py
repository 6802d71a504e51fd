"""The project's own exceptions; only ``cli.py`` turns them into messages and exit codes."""


class SwmrError(Exception):
    """Base of every error the project raises on purpose.

    Args:
        message: One line naming what is wrong and how to fix it.
        source: The file (or other input) the error is about, if any.
        field: Dotted path of the offending field inside that input, if any.
    """

    def __init__(self, message: str, *, source: str | None = None, field: str | None = None):
        super().__init__(message)
        self.message = message
        self.source = source
        self.field = field

    def one_line(self) -> str:
        """Render as ``source: field: message`` with the parts that are known."""
        parts = [p for p in (self.source, self.field) if p]
        return ": ".join([*parts, self.message])


class ConfigError(SwmrError):
    """A layout/config TOML file is missing, malformed or inconsistent."""


class ReferenceFileError(SwmrError):
    """A reference trajectory file is missing, malformed or unusable."""


class PluginError(SwmrError):
    """A plugin could not be found, imported, or broke the plugin contract."""


class PlanError(SwmrError):
    """A plan file handed to ``swmr check`` is unusable."""


class OutputError(SwmrError):
    """An output file cannot be written where it was asked for."""


class StateError(SwmrError):
    """A state handed to the planner (pose, velocity, reference window) is unusable."""


class SolverError(SwmrError):
    """A solver backend failed (raised, panicked or could not set up); its error is wrapped."""


class Terminated(SystemExit):
    """The process was told to stop (SIGTERM); it unwinds so writers remove their temporary
    files, and no plugin is blamed for it."""


#: What plugin code is never blamed for: the user or the system stopping the process. Every
#: wrapper that turns a plugin's failure into a PluginError lets these through.
STOPPING: tuple[type[BaseException], ...] = (KeyboardInterrupt, Terminated)
