"""Hostile and awkward input: exit code 2, one line, no traceback, nothing half-written."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import numpy as np
import pytest

from .conftest import LAYOUT, REF
from .conftest import run_cli as run


def one_line_error(text: str) -> None:
    assert "Traceback" not in text
    assert text.strip().startswith("error:") and "\n" not in text.strip(), text


def test_output_is_a_folder(tmp_path: Path) -> None:
    code, text = run("plan", str(LAYOUT), "--ref", str(REF), "-o", str(tmp_path), "-q")
    assert code == 2
    one_line_error(text)
    code, text = run("ref", "line", "-o", str(tmp_path))
    assert code == 2
    one_line_error(text)


def test_predictions_all_or_nothing(tmp_path: Path) -> None:
    (tmp_path / "p.predictions.csv").mkdir()
    out = tmp_path / "p.csv"
    code, text = run("plan", str(LAYOUT), "--ref", str(REF), "-o", str(out), "-q", "--predictions")
    assert code == 2
    one_line_error(text)
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["p.predictions.csv"]


def test_written_files_follow_the_umask(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        out = tmp_path / "p.csv"
        assert run("plan", str(LAYOUT), "--ref", str(REF), "-o", str(out), "-q")[0] == 0
    finally:
        os.umask(old)
    assert stat.S_IMODE(out.stat().st_mode) == 0o644
    assert run("check", str(LAYOUT), str(out))[0] == 0


def test_format_must_match_extension(tmp_path: Path) -> None:
    code, text = run(
        "plan",
        str(LAYOUT),
        "--ref",
        str(REF),
        "-o",
        str(tmp_path / "x.json"),
        "--format",
        "csv",
        "-q",
    )
    assert code == 2 and "--format" in text
    assert not (tmp_path / "x.json").exists()


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--length", "0"], "--length"),
        (["--layout", "regular_polygon", "--count", "100"], "--count"),
    ],
)
def test_init_refuses_what_would_not_load(tmp_path: Path, args: list[str], option: str) -> None:
    path = tmp_path / "bot.toml"
    code, text = run("init", str(path), *args)
    assert code == 2 and option in text
    assert not path.exists()


def test_reference_with_byte_order_mark_plans(tmp_path: Path) -> None:
    ref = tmp_path / "bom.csv"
    ref.write_bytes(b"\xef\xbb\xbf" + REF.read_bytes())
    out = tmp_path / "p.csv"
    assert run("plan", str(LAYOUT), "--ref", str(ref), "-o", str(out), "-q")[0] == 0
    assert run("check", str(LAYOUT), str(out))[0] == 0


def test_reference_duplicate_column(tmp_path: Path) -> None:
    ref = tmp_path / "dup.csv"
    ref.write_text("t,x,y,psi,t\n0,0,0,0,0\n1,1,0,0,1\n")
    code, text = run("plan", str(LAYOUT), "--ref", str(ref), "-o", str(tmp_path / "p.csv"))
    assert code == 2 and "twice" in text


def test_reference_too_long(tmp_path: Path) -> None:
    ref = tmp_path / "long.csv"
    ref.write_text("t,x,y,psi\n0,0,0,0\n1e300,1,0,0\n")
    code, text = run("plan", str(LAYOUT), "--ref", str(ref), "-o", str(tmp_path / "p.csv"))
    assert code == 2 and str(ref) in text.replace("\n", "") and "steps" in text


def test_absurd_initial_velocity(tmp_path: Path) -> None:
    bad = tmp_path / "v.toml"
    bad.write_text(LAYOUT.read_text() + "\n[initial]\nvelocity = [1e300, 0.0, 0.0]\n")
    code, text = run("plan", str(bad), "--ref", str(REF), "-o", str(tmp_path / "p.csv"))
    assert code == 2 and "initial.velocity[0]" in text


def test_epoch_times_plan_passes_check(tmp_path: Path) -> None:
    data = np.loadtxt(REF, delimiter=",", skiprows=1)
    data[:, 0] += 1.7e9  # seconds since 1970
    ref = tmp_path / "epoch.csv"
    np.savetxt(ref, data, delimiter=",", header="t,x,y,psi", comments="", fmt="%.17g")
    out = tmp_path / "p.csv"
    assert run("plan", str(LAYOUT), "--ref", str(ref), "-o", str(out), "-q")[0] == 0
    code, text = run("check", str(LAYOUT), str(out))
    assert code == 0, text


def test_check_ignores_two_pi_wraps_of_angle_columns(tmp_path: Path) -> None:
    out = tmp_path / "p.csv"
    assert run("plan", str(LAYOUT), "--ref", str(REF), "-o", str(out), "-q")[0] == 0
    lines = out.read_text().splitlines()
    header = lines[0].split(",")
    keep = [header.index(c) for c in ("k", "t", "vx", "vy", "omega", "fl_angle")]
    rows = [[r.split(",")[i] for i in keep] for r in lines[1:]]
    for r in rows:  # another tool's convention: angles wrapped into [-pi, pi)
        r[-1] = repr(float((float(r[-1]) + np.pi) % (2 * np.pi) - np.pi))
    wrapped = tmp_path / "w.csv"
    wrapped.write_text("k,t,vx,vy,omega,fl_angle\n" + "\n".join(",".join(r) for r in rows) + "\n")
    code, text = run("check", str(LAYOUT), str(wrapped))
    assert code == 0, text


def test_hostile_json_plan(tmp_path: Path) -> None:
    deep = tmp_path / "deep.json"
    deep.write_text("[" * 100_000 + "]" * 100_000)
    code, text = run("check", str(LAYOUT), str(deep))
    assert code == 2 and "Traceback" not in text
