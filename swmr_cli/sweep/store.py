"""Where a sweep's rows go as they finish, and where a rerun finds them.

Every finished row is appended at once to a journal beside the results file
(``RESULTS.csv.journal``: one JSON line per row, written with one ``write`` on a file opened
for appending, then ``fsync``), so a crash or a preempted cluster loses at most the rows being
planned; a torn last line is skipped on reading. The results file itself is written
atomically when the sweep ends (also on Ctrl-C), from every row so far. A rerun of the same
command reads the results file and the journal and plans only the rows whose key it does not
find (rows that failed or were lost are planned again); the journal is removed once the
results file holds every row.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from ..errors import OutputError, SwmrError
from ..sweepformat import read_results

#: Rows a rerun takes as they are: planned, or refused as input (the same again).
REUSED = ("ok", "invalid")


def journal_path(output: Path) -> Path:
    """The journal beside a results file."""
    return output.with_name(output.name + ".journal")


class Store:
    """The rows of one run, and those an earlier run left.

    Args:
        output: The results file.
        fresh: Ignore (and replace) what an earlier run left.

    Raises:
        OutputError: ``output`` exists and is not a sweep results file (a sweep replaces only
            its own results), or cannot be read back.
    """

    def __init__(self, output: Path, fresh: bool = False):
        self.output = output
        self.journal = journal_path(output)
        #: Rows of earlier runs by key (the last one of a key wins).
        self.previous: dict[str, dict[str, Any]] = {}
        #: This run's rows (reused and new) by (point, reference).
        self.rows: dict[tuple[int, str], dict[str, Any]] = {}
        self._fd: int | None = None
        if fresh:
            self.journal.unlink(missing_ok=True)
            return
        self._read_output()
        self._read_journal()

    def _read_output(self) -> None:
        if not self.output.exists() or self.output.stat().st_size == 0:
            return
        try:
            results = read_results(self.output)
        except SwmrError as e:
            raise OutputError(
                f"cannot resume from it ({e.one_line()}); pass --fresh to replace it",
                source=str(self.output),
            ) from None
        if results is None:
            raise OutputError(
                "exists and is not swmr sweep results; choose another -o, or pass --fresh "
                "to replace it",
                source=str(self.output),
                field="--output",
            )
        for row in results.rows:
            self._remember(row)

    def _read_journal(self) -> None:
        try:
            text = self.journal.read_text(encoding="utf-8")
        except FileNotFoundError:
            return
        except (OSError, UnicodeDecodeError) as err:
            raise OutputError(f"cannot read: {err}", source=str(self.journal)) from None
        for line in text.splitlines():
            try:
                row = json.loads(line)
            except ValueError:  # a line torn by a crash: that row is planned again
                continue
            if isinstance(row, dict):
                self._remember(row)

    def _remember(self, row: dict[str, Any]) -> None:
        key = row.get("key")
        if isinstance(key, str) and row.get("status") in REUSED:
            self.previous[key] = row

    def keep(self, row: dict[str, Any]) -> None:
        """Take a row of this run that an earlier run planned (it is in the journal or the
        results file already)."""
        self.rows[(int(row["point"]), str(row["reference"]))] = row

    def append(self, row: dict[str, Any]) -> None:
        """Take a row just planned: into this run's rows and onto the journal, on disk
        before this returns.

        Raises:
            OutputError: the journal cannot be written (a full disk).
        """
        self.keep(row)
        line = (json.dumps(row, allow_nan=False, separators=(",", ":")) + "\n").encode()
        try:
            if self._fd is None:
                self._fd = self._open()
            os.write(self._fd, line)
            os.fsync(self._fd)
        except OSError as err:
            raise OutputError(f"cannot write: {err.strerror}", source=str(self.journal)) from None

    def _open(self) -> int:
        fd = os.open(self.journal, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
        size = os.fstat(fd).st_size
        if size:  # after a torn line, start on a line of its own
            with open(self.journal, "rb") as fh:
                fh.seek(size - 1)
                if fh.read(1) != b"\n":
                    os.write(fd, b"\n")
        return fd

    def close(self, complete: bool) -> None:
        """Close the journal; remove it when the results file now holds every row."""
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if complete:
            self.journal.unlink(missing_ok=True)
