"""Where commands write: standard output, refusing to overwrite inputs, atomic single- and
multi-file writes that keep a target's mode, refuse read-only targets and write hard-linked ones
in place.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import stat
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import IO, Any

from .errors import OutputError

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


def check_targets(
    outputs: Sequence[tuple[str | Path, str]],
    inputs: Sequence[tuple[str | Path, str]],
    replace_read_only: bool = False,
) -> None:
    """Refuse, before any work, outputs that would replace an input or another output, that
    cannot be written (a device, FIFO, socket, read-only file) or whose folder does not exist.

    Args:
        outputs: (path, option) of every file the command writes (``-`` is standard output).
        inputs: (path, what) of every file it reads.

    Raises:
        OutputError: naming the output and the fix.
    """
    refuse_overwriting_inputs(outputs, inputs)
    for path, option in outputs:
        if is_stdout(path):
            continue
        writable_target(path, replace_read_only)
        folder = Path(path).parent
        if not folder.exists():
            raise OutputError(
                "folder does not exist; create it or choose another path",
                source=str(folder),
                field=option,
            )
