"""``swmr sweep``: the sweep file and its errors, points as layouts, rows against ``swmr plan``,
--target and --refine, resume after Ctrl-C, the plot; then Dask: a local cluster and a real
one on this machine give the rows planned serially, a worker killed mid-sweep loses no point,
and without Dask the command names the extra."""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from typer.testing import CliRunner

from swmr_cli.cli import app
from swmr_cli.sweepformat import read_results

from .conftest import ROOT

LAYOUT = ROOT / "layouts" / "imoro.toml"
#: Short references (20 to 40 periods of 10 ms): a point takes well under a second.
LINE = '{ generator = "line", length = 0.2, duration = 0.2, name = "line" }'
QUARTER = (
    '{ generator = "circle", radius = 0.3, duration = 0.4, turns = 0.25, heading = "fixed", '
    'name = "quarter" }'
)
#: The columns that are wall-clock times (the only ones two runs of a point may differ in).
TIMED = ("step_ms_median", "step_ms_p99")


def write_sweep(
    folder: Path, vary: str, refs: str = LINE, extra: str = "", layout: Path = LAYOUT
) -> Path:
    """A sweep file of the shipped imoro layout (or ``layout``) with a [vary] table."""
    path = folder / "sweep.toml"
    path.write_text(
        f"layout = {json.dumps(str(layout))}\nreferences = [{refs}]\n{extra}\n[vary]\n{vary}\n"
    )
    return path


def sweep(*args: str) -> tuple[int, str, str]:
    """``swmr sweep ARGS`` in this process: (exit code, stdout, stderr)."""
    res = CliRunner().invoke(app, ["sweep", *args])
    return res.exit_code, res.stdout, res.stderr


def rows_of(path: Path) -> list[dict[str, Any]]:
    results = read_results(path)
    assert results is not None, path
    return results.rows


def untimed(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    return [{k: v for k, v in r.items() if k not in TIMED} for r in rows]


def env() -> dict[str, str]:
    """This checkout first on the path of a subprocess (and of the workers it starts)."""
    path = os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])
    return {**os.environ, "PYTHONPATH": path}


def swmr_process(*args: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "swmr_cli.cli", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env(),
        start_new_session=True,  # its own process group, as a terminal's foreground job
    )


# -- the sweep file -----------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("vary", "extra", "field", "hint"),
    [
        ('"limits.steer_rat" = [5.0]', "", 'vary."limits.steer_rat"', "steer_rate"),
        ('"planner.taux" = [0.01]', "", 'vary."planner.taux"', "tau"),
        ('"robot.name" = [1.0]', "", 'vary."robot.name"', "not a number"),
        ('"constraints[3].max" = [1.0]', "", 'vary."constraints[3].max"', "1 entries"),
        ('"constraints.keepout.max" = [1.0]', "", 'vary."constraints.keepout.max"', "wheel_speed"),
        ('"limits.steer_rate" = { from = 5.0, to = 1.0, num = 3 }', "", "from", "swap"),
        ('"limits.steer_rate" = { from = 1.0, to = 5.0 }', "", "num", "required"),
        ('"limits.steer_rate" = [5.0, 5.0]', "", 'vary."limits.steer_rate"', "once"),
        ('"planner.horizon" = { from = 4, to = 5, num = 5 }', "", "horizon", "repeat"),
        ('"limits.steer_rate" = [5.0]\nscale = [1.0, 2.0]', 'mode = "paired"', "scale", "paired"),
        ('"limits.steer_rate" = [5.0]', 'strat = "rest"', "strat", "unknown key"),
        ('"limits.steer_rate" = [5.0]', 'plant = "rk4"', "plant", "exact"),
    ],
)
def test_a_bad_sweep_file_is_one_line_naming_the_field(
    tmp_path: Path, vary: str, extra: str, field: str, hint: str
) -> None:
    path = write_sweep(tmp_path, vary, extra=extra)
    out = tmp_path / "r.csv"
    code, stdout, stderr = sweep(str(path), "-o", str(out), "--workers", "0")
    assert code == 2, stdout + stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error:"), stderr
    assert str(path) in lines[0] and field in lines[0] and hint in lines[0], lines[0]
    assert not out.exists() and not (tmp_path / "r.csv.journal").exists()


@pytest.mark.parametrize(
    ("refs", "field"),
    [
        ('{ generator = "spiral" }', "references[0].generator"),
        ('{ generator = "line", lenght = 1.0 }', "references[0].lenght"),
        ('{ generator = "line", length = -1.0 }', "references[0].length"),
        ('"missing.csv"', "missing.csv"),
        (f"{LINE}, {LINE}", "references[1]"),
    ],
)
def test_a_bad_reference_is_one_line(tmp_path: Path, refs: str, field: str) -> None:
    path = write_sweep(tmp_path, '"limits.steer_rate" = [5.0]', refs=refs)
    code, _, stderr = sweep(str(path), "-o", str(tmp_path / "r.csv"), "--workers", "0")
    assert code == 2 and len(stderr.strip().splitlines()) == 1 and field in stderr, stderr


def test_scale_needs_wheel_tables(tmp_path: Path) -> None:
    layout = tmp_path / "rect.toml"
    layout.write_text(
        '[robot]\nname = "r"\nreversible = false\n[robot.layout]\ntype = "rectangle"\n'
        "length = 0.6\nwidth = 0.4\n[limits]\nsteer_rate = 10.0\n"
    )
    path = write_sweep(tmp_path, "scale = [1.0, 2.0]", layout=layout)
    code, _, stderr = sweep(str(path), "-o", str(tmp_path / "r.csv"), "--workers", "0")
    assert code == 2 and "robot.layout.length" in stderr and "scale" in stderr, stderr


def test_paths_resolve_aliases_defaults_and_integer_fields(tmp_path: Path) -> None:
    """A by-type alias sets the same field as its index; a field the layout leaves at its
    default (planner.rho) can be varied; an integer field's range is rounded; each point's
    layout is the base layout with exactly its values changed."""
    from swmr_cli.sweep.points import point_layout, points
    from swmr_cli.sweep.spec import load_sweep

    vary = (
        '"constraints.wheel_speed.max" = [3.0, 4.0]\n"planner.rho" = [0.02]\n'
        '"planner.horizon" = { from = 4, to = 8, num = 3 }\n"cost.q[1]" = [20.0]\n'
        "scale = [1.5]"
    )
    s = load_sweep(write_sweep(tmp_path, vary))
    assert [p.path for p in s.parameters[:2]] == [("constraints", 0, "max"), ("planner", "rho")]
    assert s.parameters[2].values == (4, 6, 8) and s.parameters[2].integer
    all_points = list(points(s))
    assert len(all_points) == 2 * 1 * 3 * 1 * 1
    last = point_layout(s, all_points[-1])
    assert last["constraints"][0]["max"] == 4.0 and last["planner"]["horizon"] == 8
    assert last["planner"]["rho"] == 0.02 and last["cost"]["q"] == [30.0, 20.0, 1.0]
    assert last["robot"]["wheels"][0]["position"] == [1.5 * 0.3275, 1.5 * 0.1675]
    base = s.layout
    assert base["constraints"][0]["max"] == 5.0 and base["cost"]["q"] == [30.0, 30.0, 1.0]
    untouched = {k: v for k, v in last.items() if k not in ("constraints", "planner", "cost")}
    assert untouched["limits"] == base["limits"]


# -- rows ---------------------------------------------------------------------------------------


def test_a_row_is_what_swmr_plan_reports_for_that_layout(tmp_path: Path) -> None:
    """The row of a point equals ``swmr plan``'s summary of the point's layout written as a
    file along the same reference file (a CSV beside the sweep file, named relative to it),
    and the plan passes ``swmr check``; the JSON results embed the sweep file and layout."""
    from swmr_cli.sweep.points import point_layout, points
    from swmr_cli.sweep.spec import load_sweep

    ref = tmp_path / "quarter.csv"
    made = CliRunner().invoke(
        app,
        [
            "ref",
            "circle",
            "--radius",
            "0.3",
            "--duration",
            "0.4",
            "--turns",
            "0.25",
            "--heading",
            "fixed",
            "-o",
            str(ref),
        ],
    )
    assert made.exit_code == 0, made.output
    path = write_sweep(
        tmp_path,
        '"limits.steer_rate" = [4.0, 9.0]',
        refs='"quarter.csv"',
        extra='start = "reference"',
    )
    out = tmp_path / "r.json"
    code, stdout, stderr = sweep(str(path), "-o", str(out), "--workers", "0")
    assert code == 0, stdout + stderr
    rows = rows_of(out)
    s = load_sweep(path)
    layout = tmp_path / "point1.toml"
    layout.write_text(tomli_w.dumps(point_layout(s, list(points(s))[1])))
    plan = tmp_path / "p.json"
    res = CliRunner().invoke(
        app, ["plan", str(layout), "--ref", str(ref), "-o", str(plan), "--start", "reference", "-q"]
    )
    assert res.exit_code == 0, res.output
    summary = json.loads(plan.read_text())["header"]["summary"]
    row = rows[1]
    assert (row["limits.steer_rate"], row["reference"], row["status"]) == (9.0, "quarter.csv", "ok")
    assert row["max_position_error"] == summary["position_error"]["max"]
    assert row["rms_position_error"] == summary["position_error"]["rms"]
    assert row["metric_21"] == summary["metric_21"] and row["steps"] == summary["steps"]
    assert all(r["violating_steps"] == 0 for r in rows)
    assert CliRunner().invoke(app, ["check", str(layout), str(plan)]).exit_code == 0
    doc = json.loads(out.read_text())
    assert doc["sweep"]["vary"] == {"limits.steer_rate": [4.0, 9.0]}
    assert doc["layout"]["limits"]["steer_rate"] == pytest.approx(5 * math.pi)


def test_an_invalid_point_is_recorded_with_the_reason_a_file_gets(tmp_path: Path) -> None:
    """A steering rate that breaks steer_rate * tau < pi/2, and a wheel speed below the
    reference's first velocity: recorded as invalid with the one line ``swmr plan`` prints for
    the same layout; the other points are planned and the sweep exits 0."""
    vary = '"limits.steer_rate" = [5.0, 400.0]\n"constraints[0].max" = [0.01, 5.0]'
    path = write_sweep(tmp_path, vary, extra='start = "reference"')
    out = tmp_path / "r.csv"
    code, stdout, stderr = sweep(str(path), "-o", str(out), "--workers", "0")
    assert code == 0, stdout + stderr
    by = {(r["limits.steer_rate"], r["constraints[0].max"]): r for r in rows_of(out)}
    assert by[(5.0, 5.0)]["status"] == "ok"
    slow = by[(5.0, 0.01)]
    assert slow["status"] == "invalid" and "start: " in slow["error"]
    assert "wheel_speed" in slow["error"]
    fast = by[(400.0, 5.0)]
    assert fast["status"] == "invalid" and "limits.steer_rate: " in fast["error"]
    from swmr_cli.sweep.points import point_layout, points
    from swmr_cli.sweep.spec import load_sweep

    s = load_sweep(path)
    layout = tmp_path / "p.toml"
    layout.write_text(tomli_w.dumps(point_layout(s, list(points(s))[3])))
    res = CliRunner().invoke(
        app,
        [
            "plan",
            str(layout),
            "--ref",
            str(ROOT / "examples" / "paper_bezier.csv"),
            "-o",
            str(tmp_path / "p.csv"),
        ],
    )
    said = res.stderr.strip().removeprefix("error: ").split(": ", 1)[1]
    assert res.exit_code == 2 and fast["error"].endswith(said), (res.stderr, fast["error"])


def test_target_and_refine_give_the_grid_answer_with_fewer_plans(tmp_path: Path) -> None:
    """--refine bisects along the steering rate and finds the least rate the grid finds
    (a threshold between two planned errors), planning fewer rows."""
    vary = '"limits.steer_rate" = { from = 1.0, to = 15.0, num = 8 }'
    path = write_sweep(tmp_path, vary, refs=QUARTER, extra='start = "reference"')
    grid = tmp_path / "grid.csv"
    assert sweep(str(path), "-o", str(grid), "--workers", "0")[0] == 0
    errors = [r["max_position_error"] for r in rows_of(grid)]
    threshold = math.sqrt(errors[1] * max(errors[2:]))
    assert min(errors[:2]) > threshold  # the scenario: met from the third value on
    target = f"max_position_error <= {threshold:.9g}"
    code, stdout, _ = sweep(str(path), "-o", str(grid), "--workers", "0", "--target", target)
    assert code == 0 and "from an earlier run" in stdout
    refined = tmp_path / "refined.json"
    code, stdout, stderr = sweep(
        str(path),
        "-o",
        str(refined),
        "--workers",
        "0",
        "--target",
        target,
        "--refine",
        "steer_rate",
    )
    assert code == 0, stdout + stderr
    doc = json.loads(refined.read_text())
    values = sorted({r["limits.steer_rate"] for r in rows_of(grid)})
    assert doc["answer"][0]["least"] == values[2]
    assert len(doc["rows"]) == 1 + math.ceil(math.log2(8)) < 8
    grid_rows = {r["key"]: r for r in rows_of(grid)}
    assert all(r["meets_target"] == (r["max_position_error"] <= threshold) for r in doc["rows"])
    assert untimed([grid_rows[r["key"]] for r in doc["rows"]]) == untimed(doc["rows"])


def test_target_names_a_column_and_refine_a_parameter(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, '"limits.steer_rate" = [5.0]\n"constraints[0].max" = [5.0]')
    out = str(tmp_path / "r.csv")
    for args, field in (
        (["--target", "max_error <= 1"], "max_position_error"),
        (["--target", "max_position_error = 1"], "METRIC OP NUMBER"),
        (["--target", "steps >= 1", "--refine", "rho"], "not a swept parameter"),
        (["--target", "steps >= 1", "--along", "max"], "least"),
        (["--refine", "steer_rate"], "needs --target"),
        (["--scheduler", "tcp://127.0.0.1:9", "--workers", "2"], "--workers"),
    ):
        workers = [] if "--workers" in args else ["--workers", "0"]
        code, stdout, stderr = sweep(str(path), "-o", out, *workers, *args)
        if field == "least":  # a parameter by the last field of its path
            assert code == 0 and "least constraints[0].max" in stdout, stdout + stderr
            continue
        assert code == 2 and field in stderr and len(stderr.strip().splitlines()) == 1, stderr


def test_ctrl_c_writes_the_rows_so_far_and_a_rerun_plans_only_the_rest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Ctrl-C after 2 of 6 rows (in this process): exit 130, the results file holds the 2
    rows; the same command then plans only the 4 missing, and the file equals an
    uninterrupted run's, row for row (a real SIGINT to a local cluster: the slow
    test_ctrl_c_of_a_local_cluster_stops_it_in_one_line).
    """
    import swmr_cli.sweep.run as run

    vary = '"limits.steer_rate" = [4.0, 8.0]\n"constraints[0].max" = [2.0, 3.0, 5.0]'
    path = write_sweep(tmp_path, vary)
    out = tmp_path / "r.csv"
    planned: list[int] = []
    real = run.plan_task

    def interrupted(task: Any) -> dict[str, Any]:
        if len(planned) == 2:
            raise KeyboardInterrupt
        planned.append(task.point)
        return real(task)

    monkeypatch.setattr(run, "plan_task", interrupted)
    code, _, stderr = sweep(str(path), "-o", str(out), "--workers", "0")
    assert code == 130 and "interrupted" in stderr and len(stderr.strip().splitlines()) == 1
    assert [r["point"] for r in rows_of(out)] == [0, 1]
    assert (tmp_path / "r.csv.journal").exists()

    planned.clear()

    def counted(task: Any) -> dict[str, Any]:
        planned.append(task.point)
        return real(task)

    monkeypatch.setattr(run, "plan_task", counted)
    code, stdout, _ = sweep(str(path), "-o", str(out), "--workers", "0")
    assert code == 0 and sorted(planned) == [2, 3, 4, 5]
    assert "2 from an earlier run" in stdout
    assert not (tmp_path / "r.csv.journal").exists()
    fresh = tmp_path / "fresh.csv"
    monkeypatch.setattr(run, "plan_task", real)
    assert sweep(str(path), "-o", str(fresh), "--workers", "0")[0] == 0
    assert untimed(rows_of(out)) == untimed(rows_of(fresh))


def test_a_torn_journal_line_is_planned_again(tmp_path: Path) -> None:
    from swmr_cli.sweep.store import Store

    out = tmp_path / "r.csv"
    (tmp_path / "r.csv.journal").write_text(
        json.dumps({"key": "a", "status": "ok", "point": 0, "reference": "x"})
        + "\n"
        + json.dumps({"key": "f", "status": "failed", "point": 1, "reference": "x"})
        + '\n{"key": "b", "sta'
    )
    store = Store(out)
    assert set(store.previous) == {"a"}  # failed rows and torn lines are planned again
    store.append({"key": "c", "status": "ok", "point": 2, "reference": "x"})
    store.close(False)
    assert set(Store(out).previous) == {"a", "c"}


def test_the_output_must_be_sweep_results(tmp_path: Path) -> None:
    path = write_sweep(tmp_path, '"limits.steer_rate" = [5.0]')
    plan = tmp_path / "plan.csv"
    plan.write_text("k,t,x\n0,0,0\n")
    code, _, stderr = sweep(str(path), "-o", str(plan), "--workers", "0")
    assert code == 2 and "--fresh" in stderr and plan.read_text() == "k,t,x\n0,0,0\n"
    assert sweep(str(path), "-o", str(plan), "--workers", "0", "--fresh")[0] == 0
    assert rows_of(plan)[0]["status"] == "ok"
    code, _, stderr = sweep(str(path), "-o", str(tmp_path / "r.txt"), "--workers", "0")
    assert code == 2 and ".csv or .json" in stderr


def test_plot_draws_one_and_two_parameters_and_refuses_three(tmp_path: Path) -> None:
    pytest.importorskip("matplotlib", reason="swmr plot needs the plot extra")
    one = write_sweep(tmp_path, '"limits.steer_rate" = [4.0, 8.0]', refs=f"{LINE}, {QUARTER}")
    out = tmp_path / "one.csv"
    assert (
        sweep(str(one), "-o", str(out), "--workers", "0", "--target", "max_position_error <= 0.05")[
            0
        ]
        == 0
    )
    res = CliRunner().invoke(app, ["plot", str(out), "-o", str(tmp_path / "one.png")])
    assert res.exit_code == 0 and "a line per reference" in res.stdout, res.output
    assert (tmp_path / "one.png").read_bytes()[:4] == b"\x89PNG"
    two = write_sweep(
        tmp_path, '"limits.steer_rate" = [4.0, 8.0]\n"constraints[0].max" = [3.0, 5.0]'
    )
    out2 = tmp_path / "two.json"
    assert sweep(str(two), "-o", str(out2), "--workers", "0")[0] == 0
    res = CliRunner().invoke(app, ["plot", str(out2), "-o", str(tmp_path / "two.svg")])
    assert res.exit_code == 0 and "a heatmap" in res.stdout, res.output
    three = write_sweep(
        tmp_path,
        '"limits.steer_rate" = [8.0]\n"constraints[0].max" = [5.0]\n"planner.rho" = [0.01]',
    )
    out3 = tmp_path / "three.csv"
    assert sweep(str(three), "-o", str(out3), "--workers", "0")[0] == 0
    res = CliRunner().invoke(app, ["plot", str(out3), "-o", str(tmp_path / "three.png")])
    assert (
        res.exit_code == 2 and "one or two" in res.stderr and not (tmp_path / "three.png").exists()
    )


def test_without_dask_the_command_names_the_extra(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed fails
    path = write_sweep(tmp_path, '"limits.steer_rate" = [5.0]')
    code, _, stderr = sweep(str(path), "-o", str(tmp_path / "r.csv"))
    assert code == 2 and "pip install 'swmr[sweep]'" in stderr
    assert len(stderr.strip().splitlines()) == 1


# -- Dask ---------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def grid(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[dict[str, Any]]]:
    """A 2 x 3 grid and its rows planned serially (in this process)."""
    folder = tmp_path_factory.mktemp("grid")
    vary = '"limits.steer_rate" = [4.0, 8.0]\n"constraints[0].max" = [2.0, 3.0, 5.0]'
    path = write_sweep(folder, vary, refs=QUARTER)
    out = folder / "serial.csv"
    assert sweep(str(path), "-o", str(out), "--workers", "0")[0] == 0
    return path, rows_of(out)


def test_a_local_cluster_of_two_workers_gives_the_serial_rows(
    tmp_path: Path, grid: tuple[Path, list[dict[str, Any]]]
) -> None:
    pytest.importorskip("distributed", reason="the sweep extra: pip install 'swmr[sweep]'")
    path, serial = grid
    out = tmp_path / "local.csv"
    proc = swmr_process("sweep", str(path), "-o", str(out), "--workers", "2")
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stdout + stderr
    assert stderr.strip() == ""  # no worker's log or traceback
    assert untimed(rows_of(out)) == untimed(serial)


@pytest.fixture
def dask_cluster(tmp_path: Path) -> Iterator[str]:
    """``dask scheduler`` and two single-threaded ``dask worker`` processes on 127.0.0.1 (free
    ports: the scheduler picks one and writes it to a file); killed after the test."""
    distributed = pytest.importorskip("distributed", reason="the sweep extra")
    info = tmp_path / "scheduler.json"
    common = ["--no-dashboard", "--host", "127.0.0.1"]
    quiet: dict[str, Any] = {
        "env": env(),
        "stdout": subprocess.DEVNULL,
        "stderr": subprocess.DEVNULL,
    }
    scheduler = ["scheduler", "--port", "0", "--scheduler-file", str(info)]
    procs = [subprocess.Popen([sys.executable, "-m", "dask", *scheduler, *common], **quiet)]
    try:
        deadline = time.monotonic() + 60
        while not info.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        worker = ["worker", "--scheduler-file", str(info), "--nthreads", "1", "--no-nanny"]
        for name in ("w1", "w2"):
            procs.append(
                subprocess.Popen(
                    [sys.executable, "-m", "dask", *worker, "--name", name, *common], **quiet
                )
            )
        address = json.loads(info.read_text())["address"]
        with distributed.Client(address, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
        yield address
    finally:
        for p in procs:  # nothing of theirs is needed after the test
            p.kill()
            p.wait()


def test_a_real_cluster_gives_the_serial_rows(
    tmp_path: Path, grid: tuple[Path, list[dict[str, Any]]], dask_cluster: str
) -> None:
    path, serial = grid
    out = tmp_path / "cluster.json"
    proc = swmr_process("sweep", str(path), "-o", str(out), "--scheduler", dask_cluster)
    stdout, stderr = proc.communicate(timeout=300)
    assert proc.returncode == 0, stdout + stderr
    assert untimed(rows_of(out)) == untimed(serial)


def test_a_worker_killed_mid_sweep_loses_no_point(
    tmp_path: Path, grid: tuple[Path, list[dict[str, Any]]]
) -> None:
    """SIGKILL one of the local cluster's two workers once the first row is in: its point is
    planned again on another, and every point is in the results exactly once, as planned
    serially."""
    psutil = pytest.importorskip("psutil", reason="comes with the sweep extra")
    pytest.importorskip("distributed", reason="the sweep extra: pip install 'swmr[sweep]'")
    path, serial = grid
    out = tmp_path / "r.csv"
    journal = tmp_path / "r.csv.journal"
    proc = swmr_process("sweep", str(path), "-o", str(out), "--workers", "2")
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if journal.exists() and journal.read_text().count("\n") >= 1:
                break
            time.sleep(0.02)
        done_at_kill = journal.read_text().count("\n")
        workers = [
            c
            for c in psutil.Process(proc.pid).children(recursive=True)
            if "spawn_main" in " ".join(c.cmdline())
        ]
        assert len(workers) == 2 and done_at_kill < len(serial)
        workers[0].send_signal(signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 0, stdout + stderr
    rows = rows_of(out)
    assert sorted(r["point"] for r in rows) == [r["point"] for r in serial]
    assert untimed(rows) == untimed(serial)


@pytest.mark.slow
def test_ctrl_c_of_a_local_cluster_stops_it_in_one_line(tmp_path: Path) -> None:
    """SIGINT to the process group (what Ctrl-C in a terminal sends, the workers included)
    once rows are coming in: one line on stderr, exit 130, the rows so far in the results
    file, no worker left running; the same command then plans only the rest."""
    psutil = pytest.importorskip("psutil", reason="comes with the sweep extra")
    pytest.importorskip("distributed", reason="the sweep extra: pip install 'swmr[sweep]'")
    vary = '"limits.steer_rate" = [3.0, 5.0, 8.0, 12.0]\n"constraints[0].max" = [2.0, 3.0, 5.0]'
    path = write_sweep(tmp_path, vary, refs=QUARTER)
    out, journal = tmp_path / "r.csv", tmp_path / "r.csv.journal"
    proc = swmr_process("sweep", str(path), "-o", str(out), "--workers", "2")
    me = psutil.Process(proc.pid)
    try:
        deadline = time.monotonic() + 120
        while not (journal.exists() and journal.read_text().count("\n") >= 2):
            assert time.monotonic() < deadline and proc.poll() is None
            time.sleep(0.02)
        workers = [c for c in me.children(recursive=True) if "spawn_main" in " ".join(c.cmdline())]
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert proc.returncode == 130, stdout + stderr
    lines = stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("warning: interrupted"), stderr
    kept = len(rows_of(out))
    assert 2 <= kept < 12
    assert not [w for w in workers if w.is_running() and w.status() != psutil.STATUS_ZOMBIE]
    again = swmr_process("sweep", str(path), "-o", str(out), "--workers", "0")
    stdout, stderr = again.communicate(timeout=300)
    assert again.returncode == 0 and f"{kept} from an earlier run" in stdout, stdout + stderr
    assert sorted(r["point"] for r in rows_of(out)) == list(range(12))
