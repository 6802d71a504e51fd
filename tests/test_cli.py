"""``swmr plan`` end to end with typer's CliRunner: outputs, contract, bad input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from swmr_cli.cli import app

from .conftest import ROOT, audit_plan, read_plan, run_cli

runner = CliRunner()
LAYOUT = ROOT / "layouts" / "imoro.toml"
REF = ROOT / "examples" / "paper_bezier.csv"
NAMES = ["fl", "rl", "fr", "rr"]
POS = np.array([[0.3275, 0.1675], [-0.3275, 0.1675], [0.3275, -0.1675], [-0.3275, -0.1675]])


def plan(*args: str) -> tuple[int, str]:
    res = runner.invoke(app, ["plan", *args])
    return res.exit_code, res.output


@pytest.mark.parametrize("start", ["rest", "reference"])
def test_plan_writes_contract(tmp_path: Path, start: str) -> None:
    out = tmp_path / "plan.csv"
    code, text = plan(str(LAYOUT), "--ref", str(REF), "-o", str(out), "--start", start)
    assert code == 0, text
    assert "metric (21)" in text
    header = out.read_text().splitlines()[0].split(",")
    wheel_cols = [f"{n}_{c}" for n in NAMES for c in ("angle", "speed", "rate")]
    assert header == [
        "k",
        "t",
        "x",
        "y",
        "psi",
        "vx",
        "vy",
        "omega",
        *wheel_cols,
        "ref_x",
        "ref_y",
        "ref_psi",
        "iterations",
        "solve_ms",
        "over_budget",
        "cost",
        "status",
    ]
    cols = read_plan(out)
    assert cols["k"].tolist() == list(range(101))
    assert audit_plan(cols, POS, NAMES, 5 * np.pi, 5.0, 0.01) == []
    assert runner.invoke(app, ["check", str(LAYOUT), str(out)]).exit_code == 0
    assert cols["x"][-1] == pytest.approx(1.0, abs=0.05)


def test_overrides(tmp_path: Path) -> None:
    out = tmp_path / "p.csv"
    code, text = plan(
        str(LAYOUT), "--ref", str(REF), "-o", str(out), "--iterations", "2", "--horizon", "4", "-q"
    )
    assert code == 0, text
    cols = read_plan(out)
    assert set(cols["iterations"][1:]) <= {1.0, 2.0}
    assert cols["iterations"][1:].max() == 2
    assert audit_plan(cols, POS, NAMES, 5 * np.pi, 5.0, 0.01) == []
    assert runner.invoke(app, ["check", str(LAYOUT), str(out)]).exit_code == 0


def _bad_layout(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


GOOD = LAYOUT.read_text()


@pytest.mark.parametrize(
    ("edit", "needle"),
    [
        (lambda s: s.replace("steer_rate", "steer_rat"), "limits.steer_rat"),
        (lambda s: s.replace("horizon = 6", 'horizon = "six"'), "planner.horizon"),
        (lambda s: s.replace("[planner]", "[planner\n"), "malformed TOML"),
        (lambda s: s.replace("tau = 0.01", "tau = 0.2"), "limits.steer_rate"),
        (lambda s: s.replace("max = 5.0", "max = -5.0"), "constraints[0].max"),
        (lambda s: s.replace("max = 5.0", "maxx = 5.0"), "constraints[0].maxx"),
        (lambda s: s.replace('type = "wheel_speed"', 'type = "wheel_sped"'), "constraints[0].type"),
        (lambda s: s.replace('type = "tracking"', 'type = "trackin"'), "cost.type"),
        (lambda s: s.replace("q = [30.0, 30.0, 1.0]", "q = [30.0, 30.0]"), "cost.q"),
        (lambda s: s + "\n[initial]\nangles = [0.0, 0.0]\n", "initial.angles"),
        (
            lambda s: s.replace("position = [0.3275, 0.1675]", "position = [nan, 0.1]"),
            "robot.wheels[0].position",
        ),
    ],
)
def test_bad_layout_exit_2(tmp_path: Path, edit: object, needle: str) -> None:
    bad = _bad_layout(tmp_path, edit(GOOD))  # type: ignore[operator]
    out = tmp_path / "plan.csv"
    code, text = plan(str(bad), "--ref", str(REF), "-o", str(out))
    assert code == 2
    line = text.strip()
    assert "\n" not in line, line
    assert "Traceback" not in text
    assert str(bad) in line.replace("\n", "")
    assert needle in line
    assert not out.exists()


@pytest.mark.parametrize(
    ("content", "needle"),
    [
        ("t,x,y\n0,0,0\n1,1,1\n", "psi"),
        ("t,x,y,psi\n0,0,0,0\n0.5,nan,0,0\n1,1,0,0\n", "line 3, column x"),
        ("t,x,y,psi\n0,0,0,0\n0,1,0,0\n", "line 3, column t"),
        ("t,x,y,psi\n0,0,0,0\n0.1,a,0,0\n", "not a number"),
        ("", "empty"),
    ],
)
def test_bad_reference_exit_2(tmp_path: Path, content: str, needle: str) -> None:
    ref = tmp_path / "ref.csv"
    ref.write_text(content)
    out = tmp_path / "plan.csv"
    code, text = plan(str(LAYOUT), "--ref", str(ref), "-o", str(out))
    assert code == 2
    assert needle in text and str(ref) in text.replace("\n", "")
    assert "Traceback" not in text
    assert not out.exists()


def test_missing_files_exit_2(tmp_path: Path) -> None:
    code, text = plan(str(tmp_path / "none.toml"), "--ref", str(REF))
    assert code == 2 and "file not found" in text
    code, text = plan(str(LAYOUT), "--ref", str(tmp_path / "none.csv"))
    assert code == 2 and "file not found" in text


def test_existing_plan_untouched_on_error(tmp_path: Path) -> None:
    out = tmp_path / "plan.csv"
    out.write_text("old\n")
    ref = tmp_path / "ref.csv"
    ref.write_text("t,x,y,psi\n0,0,0,0\n0.5,inf,0,0\n")
    code, _ = plan(str(LAYOUT), "--ref", str(ref), "-o", str(out))
    assert code == 2
    assert out.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.csv", "ref.csv"]


def test_ref_generator_matches_example(tmp_path: Path) -> None:
    out = tmp_path / "ref.csv"
    res = runner.invoke(app, ["ref", "paper-bezier", "-o", str(out)])
    assert res.exit_code == 0
    assert out.read_text() == REF.read_text()


def test_help_keeps_units() -> None:
    """Units are written in brackets ("[m/s]"); rich markup must not swallow them."""
    code, out = run_cli("ref", "--help")
    assert code == 0
    flat = " ".join(out.split())
    for unit in ("[s]", "[m]", "[m/s]", "[rad]", "[rad/s]"):
        assert unit in flat, unit


def test_a_heading_in_degrees_gets_a_warning(tmp_path: Path) -> None:
    """The paper's reference with psi written in degrees: a spin no robot has all along the
    path, which the warning reads as degrees; the radians reference gets no such warning."""
    import csv
    import math

    rows = list(csv.reader((ROOT / "examples" / "paper_bezier.csv").open()))
    deg = tmp_path / "deg.csv"
    with deg.open("w", newline="") as fh:
        csv.writer(fh).writerows(
            [rows[0], *([r[0], r[1], r[2], repr(float(r[3]) * 180 / math.pi)] for r in rows[1:])]
        )
    out = tmp_path / "p.csv"
    code, text = run_cli(
        "plan", str(ROOT / "layouts" / "imoro.toml"), "--ref", str(deg), "-o", str(out), "-q"
    )
    assert "is psi in degrees?" in " ".join(text.split())
    code, text = run_cli(
        "plan",
        str(ROOT / "layouts" / "imoro.toml"),
        "--ref",
        str(ROOT / "examples" / "paper_bezier.csv"),
        "-o",
        str(out),
        "-q",
    )
    assert code == 0 and "degrees" not in text


def test_ctrl_c_during_a_plan_says_where_and_writes_nothing(tmp_path: Path) -> None:
    """SIGINT mid-plan: one line naming the period reached and that nothing was written;
    exit 130 and no output file."""
    import signal
    import subprocess
    import sys
    import time

    ref = tmp_path / "long.csv"
    assert run_cli("ref", "circle", "--duration", "120", "-o", str(ref))[0] == 0
    out = tmp_path / "plan.csv"
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "swmr_cli.cli",
            "plan",
            str(ROOT / "layouts" / "imoro.toml"),
            "--ref",
            str(ref),
            "-o",
            str(out),
            "-q",
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    time.sleep(3.0)  # well into the loop (the import and the first periods)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted at k = " in err and "nothing was written" in err and "Traceback" not in err
    assert not out.exists()


def test_ref_says_what_it_wrote(tmp_path: Path) -> None:
    out = tmp_path / "c.csv"
    code, text = run_cli("ref", "circle", "-o", str(out))
    assert code == 0 and "wrote" in text and "801 samples" in text
    code, text = run_cli("ref", "circle", "-o", "-")
    assert code == 0 and "wrote" not in text and text.startswith("t,x,y,psi")
