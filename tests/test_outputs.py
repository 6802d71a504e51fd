"""JSON plans, predictions, ``swmr check`` exit codes, ``swmr init`` and ``swmr ref``."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import numpy as np
import pytest

from swmr_cli.references.samples import read_reference

from .conftest import LAYOUT, REF, read_plan
from .conftest import run_cli as run


@pytest.fixture(scope="module")
def plans(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("plans")
    paths = {"csv": d / "p.csv", "json": d / "p.json"}
    for p in paths.values():
        code, text = run(
            "plan",
            str(LAYOUT),
            "--ref",
            str(REF),
            "-o",
            str(p),
            "-q",
            "--predictions",
            "--start",
            "reference",
        )
        assert code == 0, text
    return paths


def test_json_has_csv_contract_and_header(plans: dict[str, Path]) -> None:
    doc = json.loads(plans["json"].read_text())
    csv_cols = read_plan(plans["csv"])
    assert doc["swmr_plan"] == 1
    assert doc["columns"] == list(csv_cols)
    rows = np.array([r[:-1] for r in doc["rows"]], dtype=float)
    for i, name in enumerate(doc["columns"][:-1]):
        if name != "solve_ms":  # wall time differs between runs
            assert np.array_equal(rows[:, i], csv_cols[name]), name
    h = doc["header"]
    assert h["robot"]["name"] == "imoro" and len(h["robot"]["wheels"]) == 4
    assert h["limits"]["steer_rate"] == pytest.approx(5 * np.pi)
    assert h["planner"]["horizon"] == 6 and h["start"] == "reference"
    assert h["summary"]["metric_21"] > 0 and h["version"]
    assert h["summary"]["steps"] == 100 and h["summary"]["position_error"]["unit"] == "m"


def test_predictions(plans: dict[str, Path]) -> None:
    doc = json.loads(plans["json"].read_text())
    pred = np.array(doc["predictions"])
    assert pred.shape == (100, 6, 3)
    cols = read_plan(plans["csv"])
    nu = np.column_stack([cols["vx"], cols["vy"], cols["omega"]])
    assert np.allclose(pred[:, 0], nu[1:])  # the first planned velocity is the command
    side = read_plan(plans["csv"].with_name("p.predictions.csv"))
    assert side["k"].size == 600 and set(side["j"]) == set(range(1, 7))
    assert np.allclose(side["vx"].reshape(100, 6), pred[:, :, 0])


@pytest.mark.parametrize("kind", ["csv", "json"])
def test_check_passes_on_written_plans(plans: dict[str, Path], kind: str) -> None:
    code, text = run("check", str(LAYOUT), str(plans[kind]))
    assert code == 0, text
    assert text.startswith("OK: ") and "checks hold" in text.splitlines()[0]


def test_check_json_report(plans: dict[str, Path]) -> None:
    code, text = run("check", str(LAYOUT), str(plans["csv"]), "--json")
    assert code == 0
    report = json.loads(text)
    assert report["ok"] is True
    checks = {(c["check"], c["wheel"]) for c in report["checks"]}
    assert ("steering_rate", "fl") in checks and ("wheel_speed", "rr") in checks


def test_check_flags_violation_exit_1(plans: dict[str, Path], tmp_path: Path) -> None:
    lines = plans["csv"].read_text().splitlines()
    header = lines[0].split(",")
    i = header.index("fl_angle")
    row = lines[40].split(",")
    row[i] = repr(float(row[i]) + 0.5)  # a steering jump of 50 rad/s
    lines[40] = ",".join(row)
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    code, text = run("check", str(LAYOUT), str(bad), "--json")
    assert code == 1
    report = json.loads(text)
    steer = next(
        c for c in report["checks"] if c["check"] == "steering_rate" and c["wheel"] == "fl"
    )
    assert steer["first_violation"] == 39


def test_check_unusable_plan_exit_2(tmp_path: Path) -> None:
    bad = tmp_path / "x.csv"
    bad.write_text("k,t,vx\n0,0,0\n")
    code, text = run("check", str(LAYOUT), str(bad))
    assert code == 2 and str(bad) in text.replace("\n", "") and "Traceback" not in text


@pytest.mark.parametrize("layout", ["explicit", "rectangle", "regular_polygon"])
def test_init_writes_a_layout_that_plans(tmp_path: Path, layout: str) -> None:
    path = tmp_path / "bot.toml"
    code, text = run("init", str(path), "--layout", layout)
    assert code == 0, text
    body = path.read_text()
    assert body.count("#") > 5  # commented
    tomllib.loads(body)
    out = tmp_path / "p.csv"
    code, text = run("plan", str(path), "--ref", str(REF), "-o", str(out), "-q")
    assert code == 0, text
    code, text = run("check", str(path), str(out))
    assert code == 0, text


def test_init_refuses_to_overwrite(tmp_path: Path) -> None:
    path = tmp_path / "bot.toml"
    path.write_text("keep me\n")
    code, text = run("init", str(path))
    assert code == 2 and "--force" in text
    assert path.read_text() == "keep me\n"
    code, _ = run("init", str(path), "--force")
    assert code == 0 and path.read_text() != "keep me\n"


@pytest.mark.parametrize(
    "args",
    [
        ["line", "--length", "2", "--duration", "2"],
        ["circle", "--radius", "0.3", "--heading", "spinning"],
        ["lemniscate", "--size", "0.5"],
        ["polyline", "--waypoints", "0,0;1,0;1,1", "--speed", "0.5", "--heading", "fixed"],
        ["paper-bezier"],
    ],
)
def test_ref_generators_write_readable_references(tmp_path: Path, args: list[str]) -> None:
    out = tmp_path / "r.csv"
    code, text = run("ref", *args, "-o", str(out))
    assert code == 0, text
    data = read_reference(out)
    assert data[0, 0] == 0.0 and np.all(np.diff(data[:, 0]) > 0)
    assert np.all(np.abs(np.diff(data[:, 3])) < np.pi)  # heading unwrapped


def test_ref_bad_option_exit_2(tmp_path: Path) -> None:
    code, text = run("ref", "circle", "--radius", "-1", "-o", str(tmp_path / "r.csv"))
    assert code == 2 and "--radius" in text
    code, text = run("ref", "spiral", "-o", str(tmp_path / "r.csv"))
    assert code == 2 and "NAME" in text
    assert not (tmp_path / "r.csv").exists()
