"""The project's own exceptions; only ``cli.py`` turns them into messages and exit codes.

Also the one guard around plugin code (:func:`plugin_call`): what a plugin raises or breaks
becomes a :class:`PluginError` naming it, and its inputs are read-only copies checked after
the call.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any, TypeVar

from . import kernels

if TYPE_CHECKING:  # numpy is not imported by the errors (swmr --help stays light)
    from numpy.typing import NDArray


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
        """Render as ``source: field: message`` with the parts that are known, on one line:
        a source or field with a newline or another unprintable character is quoted as JSON
        (:func:`quoted`), and any such character left in the message is escaped."""
        parts = [quoted(p) for p in (self.source, self.field) if p]
        return one_line(": ".join([*parts, self.message]))


def quoted(text: object) -> str:
    """A user's string (a path, a robot or field name) as a one-line message shows it: as it
    is when every character is printable, else quoted as JSON (``"nope\\nsecond.csv"``)."""
    s = str(text)
    return s if s.isprintable() else json.dumps(s)


def one_line(text: str) -> str:
    """``text`` with every unprintable character (newline, tab, other controls) escaped as
    JSON escapes it, so that a message stays one line whatever it quotes."""
    if text.isprintable():
        return text
    return "".join(c if c.isprintable() else json.dumps(c)[1:-1] for c in text)


class ConfigError(SwmrError):
    """A layout/config TOML file is missing, malformed or inconsistent."""


class ReferenceFileError(SwmrError):
    """A reference trajectory file is missing, malformed or unusable."""


class PluginError(SwmrError):
    """A plugin could not be found, imported, or broke the plugin contract.

    Attributes:
        plugin: The plugin's name (the ``type`` a layout gives it), when known.
    """

    plugin: str | None = None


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


class PluginTimeout(BaseException):
    """Plugin code ran past the period's watchdog (raised into it by the watchdog's signal
    handler; a BaseException so that a plugin's own ``except Exception`` cannot swallow it).

    Attributes:
        method: The plugin method that was running, e.g. ``satisfied()``.
        plugin: Who ran it, as :func:`plugin_call`'s blame names it (set on the way out).
    """

    def __init__(self, method: str = "") -> None:
        super().__init__(method)
        self.method = method
        self.plugin: PluginError | None = None


class Watchdog:
    """A deadline on plugin code, kept with SIGALRM (so main thread only, and the timer runs
    only while plugin code runs: never inside a solver call, where a Python handler would land
    inside the solver's own callback).

    A budgeted step :meth:`arm` s it for its length, which installs the SIGALRM handler until
    :meth:`disarm`; every :func:`plugin_call` then sets a timer for the longest of: the time
    left to the step's deadline, one budget, and :data:`MIN_CALL` (so that a step already
    late, or a machine that pauses the process for a moment, never blames a plugin whose own
    call was short), and clears it after the call. When the timer fires the handler raises
    :class:`PluginTimeout` in the plugin's code, and again every millisecond until the call
    returns (a plugin that catches it once still stops; one that swallows every BaseException
    in a loop cannot be stopped in-process); a signal that lands outside a plugin call (the
    timer firing as the call returns) raises nothing. Cost: two ``setitimer`` calls per plugin
    call while armed, and the handler swapped once per step (``signal.signal`` costs ten
    times a ``setitimer``: per call it was most of the guard's cost).
    """

    #: Re-fire interval after the first [s].
    REPEAT = 1e-3
    #: The least time one plugin call is given [s].
    MIN_CALL = 0.01

    def __init__(self) -> None:
        self.deadline: float | None = None  # perf_counter() value, or None: no watchdog
        self.budget = 0.0  # [s]
        self._running: str | None = None  # the plugin method running under the timer
        self._previous: Any = None  # the SIGALRM handler before arm()

    def arm(self, length: float, budget: float) -> None:
        """Watch the plugin calls of the next ``length`` seconds (from now, on this module's
        clock), each given at least ``budget`` seconds (the caller checked :meth:`usable`)."""
        if self.deadline is None:
            self._previous = signal.signal(signal.SIGALRM, self._fire)
        self.deadline = time.perf_counter() + length
        self.budget = budget

    def disarm(self) -> None:
        """No deadline: plugin calls run unwatched; the timer is off and the previous SIGALRM
        handler back."""
        if self.deadline is None:
            return
        self.deadline = None
        self._running = None
        signal.setitimer(signal.ITIMER_REAL, 0.0)
        signal.signal(signal.SIGALRM, self._previous)

    def usable(self) -> bool:
        """SIGALRM exists here and this is the main thread (where Python runs handlers)."""
        return hasattr(signal, "setitimer") and (
            threading.current_thread() is threading.main_thread()
        )

    def _fire(self, signum: int, frame: object) -> None:
        method = self._running
        if method is not None:  # never once the call is over: its clean-up must run whole
            raise PluginTimeout(method)

    def run(self, call: Callable[[], T], method: str) -> T:
        """``call()`` under the deadline (armed)."""
        assert self.deadline is not None
        left = max(self.deadline - time.perf_counter(), self.budget, self.MIN_CALL)
        outer = self._running
        try:
            self._running = method
            signal.setitimer(signal.ITIMER_REAL, left, self.REPEAT)
            try:
                return call()
            finally:
                # the handler may still raise before this store (the call ran late: a timeout)
                self._running = None
        finally:
            # reached whatever happened above, and nothing raises in here any more (the
            # handler raises only while a call runs): the timer is cleared
            signal.setitimer(signal.ITIMER_REAL, 0.0)
            self._running = outer


#: The planner's watchdog on plugin code (see :class:`Watchdog`).
WATCHDOG = Watchdog()


T = TypeVar("T")


class Inputs:
    """The arrays handed to one call of plugin code: read-only copies of the planner's own,
    each compared byte for byte with its original after the call (a read-only array that owns
    its memory can be made writable again with ``setflags``, so the flag alone proves
    nothing). Shared read-only matrices a handle gives out (the cached selectors of
    ``expressions``) are compared with their pristine copies the same way.
    """

    __slots__ = ("_given", "_shared")

    def __init__(self) -> None:
        self._given: list[tuple[str, NDArray[Any], NDArray[Any]]] = []
        self._shared: list[tuple[str, NDArray[Any], NDArray[Any]]] = []

    def give(self, name: str, ours: NDArray[Any]) -> NDArray[Any]:
        """A read-only copy of ``ours`` for the plugin, remembered under ``name`` (e.g.
        ``traj.nu``) for :meth:`changed`."""
        theirs = ours.copy()
        theirs.setflags(write=False)
        self._given.append((name, ours, theirs))
        return theirs

    def share(self, name: str, shared: NDArray[Any], pristine: NDArray[Any]) -> None:
        """Record that the plugin may reach ``shared`` (read-only, used by every caller), whose
        true content is ``pristine``."""
        self._shared.append((name, shared, pristine))

    def changed(self) -> str | None:
        """The name of the first input the plugin changed in place, or None; every shared
        matrix it changed is put back (the other callers use it too)."""
        first = None
        at = _first_changed(self._given)
        if at >= 0:
            first = self._given[at][0]
        i = 0
        while (at := _first_changed(self._shared[i:])) >= 0:
            name, shared, pristine = self._shared[i + at]
            shared.flags.writeable = True
            shared[...] = pristine
            shared.flags.writeable = False
            first = first or name
            i += at + 1
        return first


def _first_changed(entries: list[tuple[str, NDArray[Any], NDArray[Any]]]) -> int:
    """The index of the first (name, x, y) whose x and y differ in shape or in their bytes, or
    -1 (compiled when :mod:`swmr_cli.kernels` is built: one call for the whole list)."""
    C = kernels.compiled
    at = -2 if C is None or not entries else C.first_changed(entries)
    if at == -2:  # no kernel, or an array it cannot read as one block: compared here
        for i, (_, x, y) in enumerate(entries):
            if x.shape != y.shape or x.tobytes() != y.tobytes():
                return i
        return -1
    return int(at)


def plugin_call(
    call: Callable[[], T],
    blame: Callable[[str], PluginError],
    method: str,
    inputs: Inputs | None = None,
) -> T:
    """Run plugin code, the one guard around every call into a plugin.

    Whatever the plugin raises (``sys.exit()`` included) becomes ``blame("failed in METHOD:
    TYPE: MESSAGE")``; a plugin that changed an input in place becomes ``blame("changed its
    input NAME in METHOD ...")``. The user or the system stopping the process
    (:data:`STOPPING`) and the watchdog (:class:`PluginTimeout`) pass through.

    Args:
        call: The plugin code, with its arguments bound (e.g. ``lambda: term.evaluate(t)``).
        blame: Turns a problem into the error naming the plugin and its table.
        method: What was called, e.g. ``evaluate()``.
        inputs: The guarded inputs handed to the call, checked after it.
    """
    try:
        result = call() if WATCHDOG.deadline is None else WATCHDOG.run(call, method)
    except PluginTimeout as late:
        if inputs is not None:  # shared data it changed before it hung is put back
            inputs.changed()
        late.plugin = late.plugin or blame(f"ran past the watchdog's deadline in {method}")
        raise
    except BaseException as err:  # a plugin may fail in any way, sys.exit() included
        if inputs is not None:  # ... also when it then raised: no later caller sees it
            inputs.changed()
        if isinstance(err, STOPPING):
            raise
        raise blame(f"failed in {method}: {type(err).__name__}: {err}") from None
    if inputs is not None:
        name = inputs.changed()
        if name is not None:
            raise blame(
                f"changed its input {name} in place in {method}; work on a copy "
                f"(e.g. np.array({name}))"
            )
    return result
