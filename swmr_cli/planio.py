"""Plan files: the CSV and JSON contract, streamed to a temporary file renamed at the end."""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
import shutil
import stat
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Any, TextIO, cast

import numpy as np

from .errors import OutputError
from .simulate import Rows, Simulation

#: The output path that means standard output (``-o -``).
STDOUT = "-"


def is_stdout(path: str | Path) -> bool:
    """Whether an output path means standard output (``-``)."""
    return str(path) == STDOUT


_NOT_REGULAR = (
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO (named pipe)"),
    (stat.S_ISSOCK, "a socket"),
)


#: The option that lets a command replace a file whose mode has no write bit.
REPLACE_READ_ONLY = "--replace-read-only"


def writable_target(path: str | Path, replace_read_only: bool = False) -> Path:
    """The file a write to ``path`` replaces: ``path`` itself, or the file a symlink points to.

    A symlink is followed (a write goes to its target, atomically, and the link stays); a
    device, FIFO or socket is never replaced; a file whose mode has no write bit (0444) is
    replaced only with ``replace_read_only`` (the mode bits are read, not ``os.access``,
    which says yes to root whatever the mode).

    Raises:
        OutputError: naming the path when it is a folder, not a regular file, read-only, or
            unreadable.
    """
    p = Path(path)
    try:
        st = os.stat(p)  # follows symlinks
    except FileNotFoundError:
        st = None  # a new file (or a dangling link: its target is created)
    except OSError as err:
        raise OutputError(f"cannot write there: {err.strerror}", source=str(p)) from None
    if st is not None and stat.S_ISDIR(st.st_mode):
        raise OutputError("is a folder; give a file name", source=str(p))
    if st is not None and not stat.S_ISREG(st.st_mode):
        kind = next((what for test, what in _NOT_REGULAR if test(st.st_mode)), "not a file")
        raise OutputError(
            f"is {kind}, not a regular file; swmr writes only regular files, give a file name",
            source=str(p),
        )
    if st is not None and not st.st_mode & 0o222 and not replace_read_only:
        raise OutputError(
            f"is read-only (mode {stat.S_IMODE(st.st_mode):04o}); choose another file, or "
            f"pass {REPLACE_READ_ONLY} to replace it",
            source=str(p),
        )
    return Path(os.path.realpath(p)) if p.is_symlink() else p


def same_file(a: str | Path, b: str | Path) -> bool:
    """Whether two paths name one file (after resolving symlinks; hard links included)."""
    if is_stdout(a) or is_stdout(b):
        return is_stdout(a) and is_stdout(b)
    if os.path.realpath(a) == os.path.realpath(b):
        return True
    try:
        return os.path.samefile(a, b)
    except OSError:  # one of them does not exist (yet)
        return False


def refuse_overwriting_inputs(
    outputs: Sequence[tuple[str | Path, str]], inputs: Sequence[tuple[str | Path, str]]
) -> None:
    """Refuse an output that is one of the inputs (or another output).

    Args:
        outputs: (path, option) of every file a command writes, e.g. ``(plan, "--output")``.
        inputs: (path, what) of every file it reads, e.g. ``(ref, "the reference (--ref)")``.

    Raises:
        OutputError: naming the output, its option and the input it would replace.
    """
    for i, (out, option) in enumerate(outputs):
        for src, what in inputs:
            if same_file(out, src):
                raise OutputError(
                    f"is {what}; writing it would replace it: choose another {option}",
                    source=str(out),
                    field=option,
                )
        for other, other_option in outputs[:i]:
            if same_file(out, other):
                raise OutputError(
                    f"is also {other_option}; give each output its own file",
                    source=str(out),
                    field=option,
                )


def _write_error(err: OSError, path: str | Path) -> OutputError:
    """An OSError while writing (a full disk, a lost drive) as one line; nothing is replaced
    (standard output has no old file to keep: what was written of it is gone)."""
    why = err.strerror or str(err) or type(err).__name__
    if is_stdout(path):
        return OutputError(f"cannot write to standard output: {why}", source=STDOUT)
    return OutputError(
        f"cannot write: {why}; the old file (if any) is left as it was", source=str(path)
    )


def plan_columns(wheel_names: Sequence[str]) -> list[str]:
    """Header of the plan CSV contract."""
    cols = ["k", "t", "x", "y", "psi", "vx", "vy", "omega"]
    for name in wheel_names:
        cols += [f"{name}_angle", f"{name}_speed", f"{name}_rate"]
    return [*cols, "ref_x", "ref_y", "ref_psi", "iterations", "solve_ms", "cost", "status"]


def _numbers(rows: Rows) -> list[list[float]]:
    """The float columns t .. ref_psi of every row, as Python floats."""
    wheels = np.stack([rows.angles, rows.speeds, rows.rates], axis=2).reshape(rows.n, -1)
    out: list[list[float]] = np.column_stack(
        [rows.t, rows.poses, rows.nu, wheels, rows.reference]
    ).tolist()
    return out


def plan_rows(rows: Rows | Simulation) -> list[list[object]]:
    """Rows of the plan CSV (floats kept at full precision, so an audit sees what was planned)."""
    b = rows.rows() if isinstance(rows, Simulation) else rows
    out: list[list[object]] = []
    for i, numbers in enumerate(_numbers(b)):
        row: list[object] = [b.k0 + i, *map(repr, numbers)]
        row += [int(b.iterations[i]), repr(float(b.solve_ms[i])), repr(float(b.cost[i]))]
        row.append(b.status[i])
        out.append(row)
    return out


def _json_rows(b: Rows) -> list[list[object]]:
    """Rows of the JSON plan (numbers as JSON numbers)."""
    return [
        [
            b.k0 + i,
            *numbers,
            int(b.iterations[i]),
            float(b.solve_ms[i]),
            float(b.cost[i]),
            b.status[i],
        ]
        for i, numbers in enumerate(_numbers(b))
    ]


class _PlanStream:
    """The plan document written to text handles as blocks of rows arrive.

    CSV: the plan to ``main``, the predictions (``k,j,t,vx,vy,omega``) to ``side``. JSON:
    ``{"swmr_plan": 1, "columns": [...], "rows": [...], "predictions": [...], "header": {...}}``
    with the rows to ``main`` and the predictions to ``side`` (a spool copied after the rows),
    so that the header, whose summary is known only at the end, comes last.
    """

    def __init__(
        self, main: TextIO, side: TextIO | None, json_format: bool, wheel_names: Sequence[str]
    ):
        self.main = main
        self.side = side
        self.json = json_format
        self.rows_written = 0
        self.steps_written = 0
        self._t_prev = np.nan  # t of the previous row (predictions are planned at t_(k-1))
        self._dt = np.nan  # t_1 - t_0: the predictions' spacing
        cols = plan_columns(wheel_names)
        if self.json:
            main.write('{"swmr_plan": 1,\n "columns": ' + json.dumps(cols) + ',\n "rows": [\n')
        else:
            self._csv = csv.writer(main, lineterminator="\n")
            self._csv.writerow(cols)
            if side is not None:
                self._side_csv = csv.writer(side, lineterminator="\n")
                self._side_csv.writerow(["k", "j", "t", "vx", "vy", "omega"])

    def write(self, b: Rows) -> None:
        """Append a block of rows (and, with a side handle, their predictions)."""
        if b.n == 0:
            return
        if self.json:
            lines = [json.dumps(r, allow_nan=False) for r in _json_rows(b)]
            lead = ",\n" if self.rows_written else ""
            self.main.write(lead + ",\n".join(lines))
        else:
            self._csv.writerows(plan_rows(b))
        self.rows_written += b.n
        if self.side is not None:
            self._predictions(b)

    def _predictions(self, b: Rows) -> None:
        assert self.side is not None
        t = np.concatenate([[self._t_prev], b.t])  # t[i] is the t of row b.k0 + i - 1
        for i in range(b.n):
            if b.k0 + i == 0:
                continue
            if b.k0 + i == 1:
                self._dt = float(b.t[i] - t[i])
            step = b.k0 + i - 1  # the step at t_(k-1) planned this row's nu^k ... nu^(k+K-1)
            pred = b.predictions[i]
            if self.json:
                lead = ",\n" if self.steps_written else ""
                self.side.write(lead + json.dumps(pred.tolist(), allow_nan=False))
            else:
                for j in range(pred.shape[0]):
                    at = t[i] + (j + 1) * self._dt
                    self._side_csv.writerow(
                        [step, j + 1, repr(float(at)), *(repr(float(v)) for v in pred[j])]
                    )
            self.steps_written += 1
        self._t_prev = float(b.t[-1])

    def finish(self, header: dict[str, Any] | None) -> None:
        """Close the JSON document: predictions (if any) and the header."""
        if not self.json:
            return
        self.main.write("\n ]")
        if self.side is not None:
            self.main.write(',\n "predictions": [\n')
            self.side.seek(0)
            shutil.copyfileobj(self.side, self.main)
            self.main.write("\n ]")
        text = json.dumps({} if header is None else header, indent=1, allow_nan=False)
        self.main.write(',\n "header": ' + text.replace("\n", "\n ") + "\n}\n")


class PlanWriter:
    """Streams a plan to a temporary file next to its target, renamed into place on
    :meth:`commit`; on an error (or without a commit) no target is touched.

    Use as a context manager::

        with PlanWriter(path, names, json_format=False, predictions=True) as w:
            for block in blocks(closed_loop(...), 512, K):
                w.write(block)
            w.commit()

    Args:
        path: The plan file.
        wheel_names: Wheel names in column order.
        json_format: Write the JSON plan format instead of CSV.
        predictions: Also write every step's planned horizon (JSON: in the document; CSV:
            to :func:`predictions_path`).
        replace_read_only: Replace a target whose mode has no write bit (else refused).
    """

    def __init__(
        self,
        path: str | Path,
        wheel_names: Sequence[str],
        json_format: bool = False,
        predictions: bool = False,
        replace_read_only: bool = False,
    ):
        self.path = Path(path)
        self.wheel_names = list(wheel_names)
        self.json_format = json_format
        self.predictions = predictions
        self.replace_read_only = replace_read_only
        self._temps: list[_Temp] = []
        self._handles: list[TextIO] = []
        self._stream: _PlanStream | None = None

    def __enter__(self) -> PlanWriter:
        if is_stdout(self.path) and self.predictions and not self.json_format:
            raise OutputError(
                "standard output holds one file; a CSV plan's predictions need -o PLAN.csv",
                source=STDOUT,
                field="--predictions",
            )
        try:
            main = self._open(self.path)
            side: TextIO | None = None
            if self.predictions and self.json_format:
                side = self._spool()
            elif self.predictions:
                side = self._open(predictions_path(self.path))
            self._stream = _PlanStream(main, side, self.json_format, self.wheel_names)
        except OSError as err:  # writing the header (a full disk); __exit__ would not run
            self.__exit__(None, None, None)
            raise _write_error(err, self.path) from None
        except BaseException:  # __exit__ does not run when __enter__ fails
            self.__exit__(None, None, None)
            raise
        return self

    def _open(self, path: Path) -> TextIO:
        if is_stdout(path):  # streamed as it comes: no temporary file, nothing to rename
            return sys.stdout
        tmp = _Temp(path, replace_read_only=self.replace_read_only)
        self._temps.append(tmp)
        handle = cast(TextIO, tmp.handle)  # opened in text mode (binary=False)
        self._handles.append(handle)
        return handle

    def _spool(self) -> TextIO:
        try:  # closed by __exit__ or commit, like the temporary files
            fh = tempfile.TemporaryFile(  # noqa: SIM115
                "w+", encoding="utf-8", newline="", dir=self.path.parent or "."
            )
        except OSError as err:
            where = str(self.path)
            raise OutputError(f"cannot write there: {err.strerror}", source=where) from None
        self._handles.append(fh)
        return fh

    def write(self, rows: Rows) -> None:
        """Append a block of rows."""
        assert self._stream is not None, "use PlanWriter as a context manager"
        try:
            self._stream.write(rows)
        except OSError as err:
            raise _write_error(err, self.path) from None
        except ValueError as err:  # json's allow_nan=False: a plan never holds NaN or inf
            raise OutputError(f"cannot write: {err}", source=str(self.path)) from None

    @property
    def rows_written(self) -> int:
        """Rows written so far."""
        return 0 if self._stream is None else self._stream.rows_written

    def commit(self, header: dict[str, Any] | None = None) -> None:
        """Finish the document (JSON: with ``header`` last) and rename every file into place."""
        assert self._stream is not None, "use PlanWriter as a context manager"
        try:
            self._stream.finish(header)
            for fh in self._handles:
                fh.close()
            if is_stdout(self.path):
                sys.stdout.flush()
        except OSError as err:
            raise _write_error(err, self.path) from None
        except ValueError as err:  # json's allow_nan=False: a plan never holds NaN or inf
            raise OutputError(f"cannot write: {err}", source=str(self.path)) from None
        _rename_all(self._temps)
        self._temps = []

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        for fh in self._handles:
            with contextlib.suppress(OSError):  # a full disk while flushing: discarded below
                fh.close()
        for tmp in self._temps:  # not committed: leave every target as it was
            tmp.discard()
        self._temps = []


class _Temp:
    """A temporary file beside the file a path names (a symlink's target), open for writing,
    and how it takes that file's place.

    The new file gets the old one's mode (a new file: a plain file's mode under the umask).
    A target with several hard links is written in place once the temporary file is
    complete, so that every name sees the new content (a rename would leave the others on the
    old file); that write is not atomic. Any other target is replaced by a rename.

    Raises:
        OutputError: naming the path when it is a folder, not a regular file, read-only
            (:func:`writable_target`), or its folder cannot be written.
    """

    def __init__(self, path: Path, binary: bool = False, replace_read_only: bool = False):
        self.target = writable_target(path, replace_read_only)
        try:
            st: os.stat_result | None = os.stat(self.target)
        except OSError:
            st = None
        umask = os.umask(0)
        os.umask(umask)
        self.mode = stat.S_IMODE(st.st_mode) if st is not None else 0o666 & ~umask
        self.in_place = st is not None and st.st_nlink > 1
        try:
            fd, self.path = tempfile.mkstemp(
                prefix=f".{self.target.name}.", suffix=".tmp", dir=self.target.parent or "."
            )
        except OSError as err:
            raise OutputError(f"cannot write there: {err.strerror}", source=str(path)) from None
        os.chmod(self.path, self.mode)  # mkstemp makes 0600
        self.handle: IO[Any] = (
            os.fdopen(fd, "wb") if binary else os.fdopen(fd, "w", encoding="utf-8", newline="")
        )

    def commit(self) -> None:
        """Put the (closed, complete) temporary file in the target's place."""
        if self.in_place:
            shutil.copyfile(self.path, self.target)  # same inode: every link sees it
            Path(self.path).unlink(missing_ok=True)
        else:
            os.replace(self.path, self.target)

    def discard(self) -> None:
        """Remove the temporary file (the target stays as it was)."""
        with contextlib.suppress(OSError):
            self.handle.close()
        Path(self.path).unlink(missing_ok=True)


def _rename_all(temps: Sequence[_Temp]) -> None:
    """Put every temporary file in its target's place (the temporary files are gone after)."""
    try:
        for tmp in temps:
            try:
                tmp.commit()
            except OSError as err:
                raise _write_error(err, tmp.target) from None
    finally:
        for tmp in temps:
            Path(tmp.path).unlink(missing_ok=True)


@contextlib.contextmanager
def replacing(path: Path, replace_read_only: bool = False) -> Iterator[IO[bytes]]:
    """A binary handle whose content replaces ``path`` when the block ends without an error
    (as :func:`atomic_write`; for writers that want a file object, e.g. matplotlib)."""
    tmp = _Temp(path, binary=True, replace_read_only=replace_read_only)
    try:
        with tmp.handle:
            yield tmp.handle
        _rename_all([tmp])
    except OSError as err:
        raise _write_error(err, path) from None
    finally:
        tmp.discard()


def atomic_write(path: str | Path, text: str, replace_read_only: bool = False) -> None:
    """Write ``text`` to ``path`` so that readers see the old file or the whole new one
    (a hard-linked file is written in place once the new content is complete: see
    :class:`_Temp`); the file keeps its mode.

    ``-`` writes to standard output; a symlink is written through to its target; a file whose
    mode has no write bit is replaced only with ``replace_read_only``.
    """
    atomic_write_all([(Path(path), text)], replace_read_only)


def atomic_write_all(files: Sequence[tuple[Path, str]], replace_read_only: bool = False) -> None:
    """Write several files all-or-nothing: every temporary file first, then the renames
    (a path ``-`` is standard output, written after the files).

    Raises:
        OutputError: naming the path that cannot be written (a folder, a device, a
            read-only file, a full disk); no target is touched then and no temporary file
            is left.
    """
    temps: list[_Temp] = []
    to_stdout = [text for path, text in files if is_stdout(path)]
    try:
        for path, text in files:
            if is_stdout(path):
                continue
            tmp = _Temp(path, replace_read_only=replace_read_only)
            temps.append(tmp)
            try:
                with tmp.handle:
                    tmp.handle.write(text)
            except OSError as err:
                raise _write_error(err, path) from None
    except BaseException:
        for tmp in temps:
            tmp.discard()
        raise
    _rename_all(temps)
    for text in to_stdout:
        try:
            sys.stdout.write(text)
            sys.stdout.flush()
        except OSError as err:
            raise _write_error(err, STDOUT) from None


def plan_csv(sim: Simulation, wheel_names: Sequence[str]) -> str:
    """A simulation as plan CSV text (the contract of ``swmr plan``)."""
    buf = io.StringIO()
    _PlanStream(buf, None, False, wheel_names).write(sim.rows())
    return buf.getvalue()


def write_plan_csv(path: str | Path, sim: Simulation, wheel_names: Sequence[str]) -> None:
    """Write a simulation as a plan CSV, atomically."""
    atomic_write(path, plan_csv(sim, wheel_names))


def plan_json(
    sim: Simulation,
    wheel_names: Sequence[str],
    header: dict[str, object],
    predictions: bool = False,
) -> str:
    """The plan as JSON: the CSV contract's columns and rows, with a header object.

    Format: ``{"swmr_plan": 1, "columns": [...], "rows": [[...], ...], "header": {...}}`` and,
    with ``predictions``, ``"predictions"``: per step the planned nu^1..nu^K, shape (T, K, 3),
    before the header (keys may come in any order; readers look them up by name).
    """
    buf = io.StringIO()
    side = io.StringIO() if predictions else None
    stream = _PlanStream(buf, side, True, wheel_names)
    stream.write(sim.rows())
    stream.finish(header)
    return buf.getvalue()


def predictions_csv(sim: Simulation) -> str:
    """Every step's predicted horizon: ``k,j,t,vx,vy,omega`` (planned at t_k for t_k + j*tau)."""
    main, side = io.StringIO(), io.StringIO()
    _PlanStream(main, side, False, []).write(sim.rows())
    return side.getvalue()


def predictions_path(plan_path: str | Path) -> Path:
    """Where ``--predictions`` writes next to a CSV plan: ``NAME.predictions.csv``."""
    p = Path(plan_path)
    return p.with_name(p.stem + ".predictions.csv")
