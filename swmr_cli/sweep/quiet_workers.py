"""A Dask worker plugin of the local cluster: its workers ignore Ctrl-C.

The terminal sends SIGINT to the whole process group, the local cluster's worker processes
too; the client is the one to stop them (it cancels what is running and closes the cluster),
so a worker's own traceback would only bury the one line the command prints. The workers
started with the cluster inherit an ignored SIGINT (:class:`~.run.DaskPool`); this plugin
ignores it in the workers the cluster restarts later (after one died). Imported only where
Dask is installed.
"""

from __future__ import annotations

import signal
import threading
from typing import Any

from distributed import WorkerPlugin


class IgnoreInterrupt(WorkerPlugin):
    """SIGINT ignored in each worker process (set in its main thread, where the worker's
    event loop runs)."""

    name = "swmr-ignore-sigint"

    def setup(self, worker: Any) -> None:
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
