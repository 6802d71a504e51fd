"""Files and outputs under faults: symlinks, devices, FIFOs, sockets, an output that is an input,
a full disk, SIGTERM while writing, references beyond physical bounds, wrapped yaw, ``-o -``."""

from __future__ import annotations

import contextlib
import csv
import errno
import io
import json
import math
import os
import signal
import socket
import stat
import subprocess
import sys
import time
import warnings
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from swmr_cli import outputs
from swmr_cli.cli import app
from swmr_cli.errors import OutputError, ReferenceFileError
from swmr_cli.plans import writer as plan_writer
from swmr_cli.references.samples import read_reference, unwrap_psi

from .conftest import LAYOUT, ROOT
from .test_plugins import FAKE_CONSTRAINTS, fakes  # noqa: F401  (fakes: the fixture)

ENTRY = "import sys; from swmr_cli.cli import main; sys.argv[0] = 'swmr'; main()"


def cli(*args: str) -> Any:
    """``swmr ARGS`` through CliRunner with every warning an error; the Result (stdout and
    stderr apart)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return CliRunner().invoke(app, list(args))


def one_line_error(res: Any, *parts: str) -> str:
    """The exit is 2 with one ``error:`` line on stderr naming ``parts``, no traceback."""
    assert res.exit_code == 2, (res.exit_code, res.output, res.exception)
    text = res.stderr.strip()
    assert "Traceback" not in res.output
    assert text.startswith("error:") and "\n" not in text, text
    for p in parts:
        assert p in text, (p, text)
    return text


def write_ref(path: Path, rows: list[tuple[float, float, float, float]]) -> Path:
    path.write_text("t,x,y,psi\n" + "".join(",".join(repr(v) for v in r) + "\n" for r in rows))
    return path


@pytest.fixture(scope="module")
def short_ref(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A 0.3 s line: 30 planner steps."""
    path = tmp_path_factory.mktemp("ref") / "line.csv"
    res = cli("ref", "line", "-o", str(path), "--duration", "0.3", "--length", "0.1")
    assert res.exit_code == 0, res.output
    return path


def checked(plan: Path) -> None:
    res = cli("check", str(LAYOUT), str(plan))
    assert res.exit_code == 0, res.output


def leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if p.name.endswith(".tmp"))


# --------------------------------------------------------------------------------------------
# Symlinks are written through; devices, FIFOs and sockets are refused and never replaced
# --------------------------------------------------------------------------------------------


def _writers(short_ref: Path) -> dict[str, Callable[[Path], list[str]]]:
    """Each writer of the CLI, as the arguments that write to a given path."""
    return {
        "plan csv": lambda p: ["plan", str(LAYOUT), "--ref", str(short_ref), "-q", "-o", str(p)],
        "plan json": lambda p: [
            "plan", str(LAYOUT), "--ref", str(short_ref), "-q", "--format", "json", "-o", str(p)
        ],
        "plan traj": lambda p: [
            "plan", str(LAYOUT), "--ref", str(short_ref), "-q", "--format", "traj", "-o", str(p)
        ],
        "ref": lambda p: ["ref", "line", "-o", str(p)],
        "init": lambda p: ["init", str(p), "--force"],
        "bench": lambda p: [
            "bench", str(LAYOUT), "--ref", str(short_ref), "--methods", "proposed",
            "--iterations", "1", "--repeat", "1", "-q", "-o", str(p),
        ],
    }  # fmt: skip


WRITERS = ["plan csv", "plan json", "plan traj", "ref", "init", "bench"]
EXT = {"plan csv": ".csv", "plan json": ".json", "plan traj": ".traj", "ref": ".csv",
       "init": ".toml", "bench": ".json"}  # fmt: skip


@pytest.mark.parametrize("writer", WRITERS)
def test_symlink_is_written_through_to_its_target(
    writer: str, short_ref: Path, tmp_path: Path
) -> None:
    target = tmp_path / "data" / "target.txt"
    target.parent.mkdir()
    target.write_text("old\n")
    link = tmp_path / "link"
    link.symlink_to(target)
    res = cli(*_writers(short_ref)[writer](link))
    assert res.exit_code == 0, res.output
    assert link.is_symlink() and os.readlink(link) == str(target)
    assert target.read_text() != "old\n"
    assert leftovers(tmp_path) == leftovers(target.parent) == []
    if writer == "plan csv":
        checked(target)


def test_plan_through_a_symlink_with_predictions(short_ref: Path, tmp_path: Path) -> None:
    target = tmp_path / "real" / "p.csv"
    target.parent.mkdir()
    link = tmp_path / "p.csv"
    link.symlink_to(target)
    res = cli("plan", str(LAYOUT), "--ref", str(short_ref), "-q", "-o", str(link), "--predictions")
    assert res.exit_code == 0, res.output
    assert link.is_symlink()
    checked(target)
    assert (tmp_path / "p.predictions.csv").is_file()  # beside the path given, as documented


def test_dangling_symlink_creates_its_target(short_ref: Path, tmp_path: Path) -> None:
    target = tmp_path / "new.csv"
    link = tmp_path / "plan.csv"
    link.symlink_to(target)
    res = cli("plan", str(LAYOUT), "--ref", str(short_ref), "-q", "-o", str(link))
    assert res.exit_code == 0, res.output
    assert link.is_symlink()
    checked(target)


@contextlib.contextmanager
def special(kind: str, path: Path) -> Iterator[Path]:
    """A FIFO, a socket or a character device (a clone of /dev/full) at ``path``."""
    if kind == "fifo":
        os.mkfifo(path)
        yield path
    elif kind == "socket":
        s = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
        try:
            s.bind(str(path))
            yield path
        finally:
            s.close()
    else:
        try:
            os.mknod(path, stat.S_IFCHR | 0o666, os.makedev(1, 7))
        except PermissionError:
            pytest.skip("creating a device node needs root (CAP_MKNOD)")
        yield path


KINDS = {"fifo": stat.S_ISFIFO, "socket": stat.S_ISSOCK, "device": stat.S_ISCHR}
WORDS = {"fifo": "FIFO", "socket": "socket", "device": "character device"}


@pytest.mark.parametrize("kind", list(KINDS))
@pytest.mark.parametrize("via_link", [False, True])
@pytest.mark.parametrize("writer", WRITERS)
def test_non_regular_target_refused_and_kept(
    writer: str, kind: str, via_link: bool, short_ref: Path, tmp_path: Path
) -> None:
    path = tmp_path / f"{kind}{EXT[writer]}"
    with special(kind, path):
        given = path
        if via_link:
            given = tmp_path / f"link{EXT[writer]}"
            given.symlink_to(path)
        res = cli(*_writers(short_ref)[writer](given))
        one_line_error(res, str(given), WORDS[kind], "not a regular file")
        assert KINDS[kind](os.stat(path).st_mode), f"{kind} was replaced"
        assert not via_link or given.is_symlink()
        assert leftovers(tmp_path) == []


def test_plan_predictions_onto_a_fifo_refused(short_ref: Path, tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "p.predictions.csv")
    out = tmp_path / "p.csv"
    res = cli("plan", str(LAYOUT), "--ref", str(short_ref), "-q", "-o", str(out), "--predictions")
    one_line_error(res, "p.predictions.csv", "FIFO")
    assert not out.exists()
    assert stat.S_ISFIFO(os.stat(tmp_path / "p.predictions.csv").st_mode)


def test_plot_onto_a_fifo_refused(short_ref: Path, tmp_path: Path) -> None:
    pytest.importorskip("matplotlib", reason="swmr plot needs the plot extra")
    plan = tmp_path / "p.csv"
    assert cli("plan", str(LAYOUT), "--ref", str(short_ref), "-q", "-o", str(plan)).exit_code == 0
    fig = tmp_path / "fig.png"
    os.mkfifo(fig)
    res = cli("plot", str(plan), "--layout", str(LAYOUT), "-o", str(fig))
    one_line_error(res, "fig.png", "FIFO")
    assert stat.S_ISFIFO(os.stat(fig).st_mode)
    real = tmp_path / "real.png"
    link = tmp_path / "link.png"
    link.symlink_to(real)
    res = cli("plot", str(plan), "--layout", str(LAYOUT), "-o", str(link))
    assert res.exit_code == 0, res.output
    assert link.is_symlink() and real.read_bytes().startswith(b"\x89PNG")


# --------------------------------------------------------------------------------------------
# An output that is an input
# --------------------------------------------------------------------------------------------


def test_plan_output_equal_to_the_reference_refused(short_ref: Path, tmp_path: Path) -> None:
    ref = tmp_path / "r.csv"
    ref.write_bytes(short_ref.read_bytes())
    before = ref.read_bytes()
    res = cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(ref))
    one_line_error(res, str(ref), "--output", "reference")
    assert ref.read_bytes() == before
    link = tmp_path / "link.csv"  # the same file under another name
    link.symlink_to(ref)
    one_line_error(cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(link)), "--output")
    hard = tmp_path / "hard.csv"
    os.link(ref, hard)
    one_line_error(cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(hard)), "--output")
    assert ref.read_bytes() == before


def test_plan_predictions_equal_to_an_input_refused(short_ref: Path, tmp_path: Path) -> None:
    ref = tmp_path / "p.predictions.csv"
    ref.write_bytes(short_ref.read_bytes())
    before = ref.read_bytes()
    out = tmp_path / "p.csv"
    res = cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(out), "--predictions")
    one_line_error(res, "--predictions", "reference")
    assert ref.read_bytes() == before and not out.exists()
    layout = tmp_path / "q.predictions.csv"  # a layout under a CSV name
    layout.write_bytes(LAYOUT.read_bytes())
    out = tmp_path / "q.csv"
    res = cli("plan", str(layout), "--ref", str(short_ref), "-q", "-o", str(out), "--predictions")
    one_line_error(res, "--predictions", "layout")
    assert layout.read_bytes() == LAYOUT.read_bytes()


def test_bench_and_plot_outputs_equal_to_inputs_refused(short_ref: Path, tmp_path: Path) -> None:
    ref = tmp_path / "r.csv"
    ref.write_bytes(short_ref.read_bytes())
    before = ref.read_bytes()
    res = cli("bench", str(LAYOUT), "--ref", str(ref), "--methods", "proposed", "--markdown",
              str(ref), "-q")  # fmt: skip
    one_line_error(res, "--markdown", "reference")
    assert ref.read_bytes() == before
    link = tmp_path / "plan.png"
    link.symlink_to(ref)
    res = cli("plot", str(ref), "--layout", str(LAYOUT), "-o", str(link))
    one_line_error(res, "--output", "the plan")
    assert ref.read_bytes() == before


def test_choreo_inputs_equal_to_outputs_refused(short_ref: Path, tmp_path: Path) -> None:
    traj = tmp_path / "robot.traj"
    traj.write_text("{}")
    res = cli("plan", str(LAYOUT), "--ref", str(short_ref), "-q", "-o", str(traj),
              "--choreo-config", str(traj))  # fmt: skip
    one_line_error(res, "--output", "--choreo-config")
    toml = tmp_path / "robot.toml"
    toml.write_text("{}")
    res = cli("init", str(toml), "--from-choreo", str(toml), "--steer-rate", "10", "--force")
    one_line_error(res, "PATH", "--from-choreo")
    assert traj.read_text() == toml.read_text() == "{}"


# --------------------------------------------------------------------------------------------
# A full disk
# --------------------------------------------------------------------------------------------


@pytest.fixture
def full_disk(monkeypatch: pytest.MonkeyPatch) -> None:
    """Every file planio opens for writing fails with ENOSPC on its first write."""
    real = os.fdopen

    def fdopen(fd: int, *args: Any, **kwargs: Any) -> Any:
        fh = real(fd, *args, **kwargs)

        def write(_text: str) -> int:
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

        fh.write = write
        return fh

    monkeypatch.setattr(outputs.os, "fdopen", fdopen)


@pytest.mark.parametrize("writer", WRITERS)
def test_full_disk_one_line_old_file_intact_no_temp(
    writer: str, short_ref: Path, tmp_path: Path, full_disk: None
) -> None:
    out = tmp_path / f"out{EXT[writer]}"
    out.write_text("old\n")
    res = cli(*_writers(short_ref)[writer](out))
    one_line_error(res, str(out), "No space left on device")
    assert out.read_text() == "old\n"
    assert leftovers(tmp_path) == []


def test_full_disk_while_committing_a_json_plan(
    short_ref: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def finish(self: Any, header: Any) -> None:
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(plan_writer._PlanStream, "finish", finish)
    out = tmp_path / "p.json"
    res = cli("plan", str(LAYOUT), "--ref", str(short_ref), "-q", "-o", str(out))
    one_line_error(res, "p.json", "No space left on device")
    assert sorted(p.name for p in tmp_path.iterdir()) == []


def test_json_plan_never_holds_a_non_finite_number(tmp_path: Path) -> None:
    from swmr_cli.closed_loop import Rows

    rows = Rows(
        k0=0, previous_nu=np.zeros(3), t=np.zeros(1), poses=np.zeros((1, 3)),
        nu=np.zeros((1, 3)), angles=np.zeros((1, 1)), speeds=np.zeros((1, 1)),
        rates=np.zeros((1, 1)), reference=np.zeros((1, 3)), iterations=np.zeros(1, int),
        solve_ms=np.zeros(1), solver_ms=np.zeros(1), solver_iterations=np.zeros(1, int),
        cost=np.array([math.inf]), status=["start"], over_budget=np.zeros(1, bool),
        predictions=np.full((1, 2, 3), np.nan),
    )  # fmt: skip
    out = tmp_path / "p.json"
    writer = plan_writer.PlanWriter(out, ["w"], True)
    with pytest.raises(OutputError, match="not JSON compliant") as exc, writer as w:
        w.write(rows)
        w.commit({})
    assert exc.value.source == str(out)
    assert list(tmp_path.iterdir()) == []


# --------------------------------------------------------------------------------------------
# SIGTERM while writing
# --------------------------------------------------------------------------------------------


def test_sigterm_while_writing_removes_the_temporary_file(tmp_path: Path) -> None:
    ref = tmp_path / "long.csv"
    res = cli("ref", "line", "-o", str(ref), "--duration", "120", "--length", "30")
    assert res.exit_code == 0, res.output
    out = tmp_path / "plan.csv"
    proc = subprocess.Popen(
        [sys.executable, "-c", ENTRY, "plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        cwd=ROOT,
    )
    try:
        deadline = time.monotonic() + 60
        while not leftovers(tmp_path) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert leftovers(tmp_path), "the plan's temporary file never appeared"
        time.sleep(0.3)  # mid-write: rows are being streamed into it
        proc.send_signal(signal.SIGTERM)
        _, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 128 + signal.SIGTERM, stderr
    assert b"Traceback" not in stderr
    assert leftovers(tmp_path) == [] and not out.exists()


# --------------------------------------------------------------------------------------------
# References beyond physical bounds; no raw numpy warning; wrapped yaw
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["csv", "json"])
def test_huge_reference_refused_naming_line_and_column(fmt: str, tmp_path: Path) -> None:
    ref = write_ref(tmp_path / "r.csv", [(0, 0, 0, 0), (0.5, 1e300, 0, 0), (1, 0, 0, 0)])
    out = tmp_path / f"p.{fmt}"
    res = cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(out))
    one_line_error(res, str(ref), "line 3, column x", "physical bound")
    assert not out.exists()
    ref = write_ref(tmp_path / "r.csv", [(0, 0, 0, 0), (0.5, 0, 0, 0), (1, 0, -2e6, 0)])
    one_line_error(cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(out)), "line 4")


def test_reference_faster_than_the_speed_bound_refused(tmp_path: Path) -> None:
    # 10 m in 1 ms between lines 3 and 4 (1e4 m/s): beyond 1e3 m/s
    rows = [(0.0, 0, 0, 0), (0.5, 0, 0, 0), (0.501, 0, 10.0, 0), (1, 0, 10.0, 0)]
    ref = write_ref(tmp_path / "r.csv", rows)
    res = cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(tmp_path / "p.csv"))
    one_line_error(res, str(ref), "line 4, column y", "1000 m/s")
    with pytest.raises(ReferenceFileError) as exc:
        read_reference(ref)
    assert exc.value.field == "line 4, column y"
    # just under the bound: accepted
    rows[2] = (0.501, 0, 0.999, 0)
    rows[3] = (1, 0, 0.999, 0)
    assert read_reference(write_ref(tmp_path / "ok.csv", rows)).shape == (4, 4)


def test_far_but_bounded_reference_plans_without_warnings(tmp_path: Path) -> None:
    # 9e5 m from the origin, inside the bound: plans (every warning an error) and checks
    t = np.linspace(0, 0.3, 31)
    rows = [(float(v), 9e5 + 0.2 * float(v), -9e5, 0.0) for v in t]
    ref = write_ref(tmp_path / "far.csv", rows)
    out = tmp_path / "p.json"
    res = cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(out))
    assert res.exit_code == 0, res.output
    json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in the JSON"))
    checked(out)


WRAPPED = [(0.1 * i, 0.0, 0.0, p) for i, p in enumerate([2.8, 2.9, 3.0, -3.0, -2.9, -2.8])]


def test_read_reference_unwraps_a_wrapped_yaw(tmp_path: Path) -> None:
    ref = write_ref(tmp_path / "w.csv", WRAPPED)
    psi = read_reference(ref)[:, 3]
    two_pi = 2 * math.pi
    assert psi == pytest.approx([2.8, 2.9, 3.0, two_pi - 3.0, two_pi - 2.9, two_pi - 2.8])
    assert read_reference(ref, unwrap=False)[:, 3].tolist() == [r[3] for r in WRAPPED]
    _, wraps = unwrap_psi(np.array(WRAPPED))
    assert wraps == [3]
    # a jump of exactly less than pi is a turn, not a wrap
    turn = np.array([(0, 0, 0, 0.0), (1, 0, 0, 3.1)])
    assert unwrap_psi(turn)[1] == [] and unwrap_psi(turn)[0][1, 3] == 3.1


def _omega_max(plan: Path) -> float:
    with open(plan, newline="") as fh:
        return max(abs(float(r["omega"])) for r in csv.DictReader(fh))


def test_plan_unwraps_with_a_note_and_no_unwrap_keeps_it(tmp_path: Path) -> None:
    t = np.arange(0, 1.01, 0.01)
    psi = np.angle(np.exp(1j * (2.9 + 0.3 * t)))  # wraps once, at t ~ 0.8 s
    rows = [(float(a), 0.0, 0.0, float(b)) for a, b in zip(t, psi, strict=True)]
    ref = write_ref(tmp_path / "w.csv", rows)
    out = tmp_path / "p.csv"
    res = cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(out), "--start", "reference")
    assert res.exit_code == 0, res.output
    notes = [ln for ln in res.stderr.splitlines() if ln.startswith("note:")]
    assert len(notes) == 1 and "unwrapped" in notes[0] and "--no-unwrap" in notes[0], res.stderr
    assert _omega_max(out) < 0.5  # it turns 0.3 rad/s, never the long way round
    checked(out)
    res = cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(out), "--start",
              "reference", "--no-unwrap")  # fmt: skip
    assert "note:" not in res.stderr
    assert _omega_max(out) > 2.0  # the written jump of -2*pi + 0.003 rad, followed
    checked(out)


def test_unwrap_note_never_joins_an_error(tmp_path: Path) -> None:
    """Found by the fuzzing: a wrapped reference whose start is then refused printed the note
    and the error (two lines for unusable input)."""
    ref = write_ref(tmp_path / "w.csv", [(0.0, 0.0, 0.0, 0.0), (0.01, 0.0, 0.0, 5.0)])
    res = cli("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(tmp_path / "p.csv"),
              "--start", "reference")  # fmt: skip
    one_line_error(res, "--start", "wheel_speed")


def test_bench_and_serve_unwrap(tmp_path: Path) -> None:
    ref = write_ref(tmp_path / "w.csv", WRAPPED)
    res = cli("bench", str(LAYOUT), "--ref", str(ref), "--methods", "proposed", "--iterations",
              "1", "--repeat", "1", "-q", "-o", str(tmp_path / "b.json"))  # fmt: skip
    assert res.exit_code == 0, res.output
    assert "unwrapped" in res.stderr
    doc = json.loads((tmp_path / "b.json").read_text())
    assert doc["scenario"]["steps"] == 50
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        res = CliRunner().invoke(app, ["serve", str(LAYOUT), "--ref", str(ref)], input="")
    assert res.exit_code == 0 and "unwrapped" in res.stderr


# --------------------------------------------------------------------------------------------
# -o - is standard output
# --------------------------------------------------------------------------------------------


def test_plan_to_stdout_csv(
    short_ref: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    res = cli("plan", str(LAYOUT), "--ref", str(short_ref), "-o", "-")
    assert res.exit_code == 0, res.output
    assert not (tmp_path / "-").exists() and list(tmp_path.iterdir()) == []
    assert res.stdout.startswith("k,t,x,y,psi,")
    assert len(res.stdout.splitlines()) == 32  # header and rows 0..30
    assert "max" in res.stderr  # the summary table went to stderr
    plan = tmp_path / "p.csv"
    plan.write_text(res.stdout)
    checked(plan)
    direct = tmp_path / "q.csv"
    assert cli("plan", str(LAYOUT), "--ref", str(short_ref), "-q", "-o", str(direct)).exit_code == 0

    def untimed(text: str) -> list[dict[str, str]]:
        return [{**r, "solve_ms": ""} for r in csv.DictReader(io.StringIO(text))]

    assert untimed(direct.read_text()) == untimed(res.stdout)


def test_plan_to_stdout_json_and_ref(short_ref: Path) -> None:
    res = cli("plan", str(LAYOUT), "--ref", str(short_ref), "-q", "--format", "json", "-o", "-")
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)
    assert len(doc["rows"]) == 31 and doc["header"]["summary"]
    res = cli("ref", "line", "-o", "-", "--duration", "0.3", "--length", "0.1")
    assert res.exit_code == 0, res.output
    assert res.stdout == short_ref.read_text()


def test_bench_to_stdout(short_ref: Path) -> None:
    res = cli("bench", str(LAYOUT), "--ref", str(short_ref), "--methods", "proposed",
              "--iterations", "1", "--repeat", "1", "-o", "-")  # fmt: skip
    assert res.exit_code == 0, res.output
    doc = json.loads(res.stdout)  # the table went to stderr
    assert doc["scenario"]["steps"] == 30 and "proposed" in res.stderr
    res = cli("bench", str(LAYOUT), "--ref", str(short_ref), "--methods", "proposed", "-o", "-",
              "--markdown", "-")  # fmt: skip
    one_line_error(res, "--markdown", "--output")


def test_plan_to_stdout_refuses_predictions_and_traj(short_ref: Path) -> None:
    res = cli("plan", str(LAYOUT), "--ref", str(short_ref), "-q", "-o", "-", "--predictions")
    one_line_error(res, "--predictions", "standard output")
    assert res.stdout == ""
    res = cli("plan", str(LAYOUT), "--ref", str(short_ref), "-q", "-o", "-", "--format", "traj")
    one_line_error(res, "--format")


def test_plan_writer_to_stdout_streams(monkeypatch: pytest.MonkeyPatch) -> None:
    buf = io.StringIO()
    monkeypatch.setattr(sys, "stdout", buf)
    with pytest.raises(OutputError, match="standard output"):
        plan_writer.PlanWriter("-", ["w"], False, True).__enter__()
    assert buf.getvalue() == ""


# --------------------------------------------------------------------------------------------
# SWMR_PLUGINS: only the named third-party distributions load (the fakes of test_plugins)
# --------------------------------------------------------------------------------------------


@pytest.mark.usefixtures("fakes")
def test_swmr_plugins_loads_only_named_distributions(monkeypatch: pytest.MonkeyPatch) -> None:
    from swmr_cli.model.registry import find, skipped

    monkeypatch.setenv("SWMR_PLUGINS", "swmr-fakespeed, Zzz_Swmr_First")  # canonical names
    names = {f.name: f.distribution for f in find("swmr.constraints")}
    assert names["fake_speed"] == "swmr-fakespeed" and names["aaa_first"] == "zzz-swmr-first"
    assert names["wheel_speed"] == "swmr"  # built-ins always load
    # swmr-keepout, the real example plugin, may be installed in a developer's environment
    left = {f.name for f in skipped("swmr.constraints") if f.distribution != "swmr-keepout"}
    assert left == set(FAKE_CONSTRAINTS) - {"fake_speed", "aaa_first"} | {"twin"}
    assert not left & set(names)
    assert "fake_triangle" in {f.name for f in find("swmr.layouts")}
    monkeypatch.setenv("SWMR_PLUGINS", "")  # set and empty: built-ins only
    assert {f.distribution for g in ("swmr.constraints", "swmr.layouts") for f in find(g)} == {
        "swmr"
    }
    monkeypatch.delenv("SWMR_PLUGINS")
    assert set(FAKE_CONSTRAINTS) <= {f.name for f in find("swmr.constraints")}


@pytest.mark.usefixtures("fakes")
def test_swmr_plugins_skipped_are_not_imported_and_shown(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("SWMR_PLUGINS", "swmr-fakespeed")
    res = CliRunner().invoke(app, ["plugins", "--plain"])
    assert res.exit_code == 0, res.output
    lines = {ln.split("\t")[1]: ln for ln in res.stdout.splitlines() if not ln.startswith("\t")}
    assert "broken:" not in lines["broken_import"]  # never imported, so never broken
    assert (
        "skipped: SWMR_PLUGINS='swmr-fakespeed' does not name swmr-broken" in lines["broken_import"]
    )
    assert "skipped" not in lines["fake_speed"] and "skipped" not in lines["wheel_speed"]
    assert "fake_broken_mod" not in sys.modules
    doc = json.loads(CliRunner().invoke(app, ["plugins", "--json"]).stdout)
    by_name = {d["name"]: d for d in doc}
    assert by_name["liar"]["skipped"] and by_name["liar"]["error"] is None
    assert by_name["fake_speed"]["skipped"] is None
    # a layout naming a skipped plugin: exit 2, one line saying why
    layout = tmp_path / "l.toml"
    layout.write_text(LAYOUT.read_text() + '\n[[constraints]]\ntype = "liar"\n')
    res = cli("plan", str(layout), "--ref", str(ROOT / "examples" / "paper_bezier.csv"), "-q",
              "-o", str(tmp_path / "p.csv"))  # fmt: skip
    one_line_error(res, "constraints[", "liar", "swmr-contract", "SWMR_PLUGINS")
