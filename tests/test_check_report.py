"""swmr check for people and pipes: summary line, failing rows, full numbers, JSON, layout match;
swmr plugins: unwrapped names, --json; help texts without markup, flags without a value."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np
import pytest

from swmr_cli.audit.planfile import load_plan
from swmr_cli.model.registry import describe_all

from .conftest import LAYOUT, ROOT, read_plan, run_cli

TRI = ROOT / "layouts" / "tri.toml"


def _write(path: Path, cols: dict[str, np.ndarray], names: list[str]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(names)
        for i in range(cols[names[0]].size):
            w.writerow(
                [
                    repr(float(cols[n][i])) if cols[n].dtype.kind == "f" else cols[n][i]
                    for n in names
                ]
            )
    return path


@pytest.fixture(scope="module")
def bumped(plans: dict[str, Path]) -> Path:
    """The plan with wheel fl's angle bumped at k = 40 by 1.5 * omega_max * tau: the steering
    rate breaks its limit at k = 40 and the wheel no longer points along its velocity."""
    cols = read_plan(plans["csv"])
    names = list(cols)
    cols["fl_angle"] = cols["fl_angle"].copy()
    cols["fl_angle"][40] += 1.5 * 5 * np.pi * 0.01
    return _write(plans["csv"].with_name("bumped.csv"), cols, names)


def test_ok_line_first_then_nothing_but_notes(plans: dict[str, Path]) -> None:
    code, text = run_cli("check", str(LAYOUT), str(plans["csv"]))
    assert code == 0, text
    lines = text.splitlines()
    m = re.fullmatch(r"OK: (\d+) checks hold \(worst use: (\w+) (\d+\.\d{4}) %\)", lines[0])
    assert m, lines[0]
    _, report = _json(plans["csv"])
    assert int(m.group(1)) == len(report["checks"])
    limits = [c for c in report["checks"] if c["kind"] == "limit"]
    top = max(limits, key=lambda c: c["worst_percent"])
    assert m.group(2) == top["check"]
    assert float(m.group(3)) <= top["worst_percent"] < float(m.group(3)) + 1e-4
    # no failing row to list; only the note naming the integrator the poses follow
    assert [line.split(":")[0] for line in lines[1:]] == ["note"]
    assert "poses follow the SE(2) exponential (plant exact)" in lines[1]


def _json(plan: Path, *extra: str, layout: Path = LAYOUT) -> tuple[int, dict[str, object]]:
    code, text = run_cli("check", str(layout), str(plan), "--json", *extra)
    return code, json.loads(text)


def test_fail_line_names_worst_row_of_each_failing_check(bumped: Path) -> None:
    code, text = run_cli("check", str(LAYOUT), str(bumped))
    assert code == 1
    first = text.splitlines()[0]
    _, report = _json(bumped)
    checks = report["checks"]
    assert isinstance(checks, list)
    failed = [c for c in checks if not c["ok"]]
    assert first.startswith(f"FAIL: {len(failed)} of {len(checks)} checks: ")
    steer = next(c for c in failed if c["check"] == "steering_rate")
    assert steer["wheel"] == "fl" and steer["violating_k"][0] == 40
    assert (
        f"steering_rate worst {steer['worst']:.6g} rad/s (limit 15.708) at wheel fl, k = " in first
    )
    assert "alignment error" in first and "(tolerance" in first


def test_only_failing_rows_unless_all(bumped: Path) -> None:
    _, report = _json(bumped)
    checks = report["checks"]
    assert isinstance(checks, list)
    n_failed = sum(1 for c in checks if not c["ok"])
    code, text = run_cli("check", str(LAYOUT), str(bumped))
    assert code == 1
    body = [ln for ln in text.splitlines()[2:] if ln and not ln.startswith("note:")]
    assert body[0].split()[0] == "check" and len(body) == 1 + n_failed
    _, text = run_cli("check", str(LAYOUT), str(bumped), "--all")
    body = [ln for ln in text.splitlines()[2:] if ln and not ln.startswith("note:")]
    assert len(body) == 1 + len(checks)


def test_plain_table_has_full_numbers_and_units(bumped: Path) -> None:
    _, report = _json(bumped)
    checks = report["checks"]
    assert isinstance(checks, list)
    _, text = run_cli("check", str(LAYOUT), str(bumped), "--all", "--plain")
    rows = {tuple(ln.split()[:2]): ln for ln in text.splitlines()[3:] if ln.strip()}
    for c in checks:
        line = rows[(c["check"], c["wheel"] or "-")]
        if c["kind"] == "consistency":  # an absolute error with its unit, no % of anything
            assert "error " in line and "tolerance " in line and "%" not in line
            assert f"error {c['worst']!r} {c['unit']}" in line
        else:
            assert f"{c['worst']!r} {c['unit']}" in line  # full float64, round-trip exact
            assert f"{c['worst_percent']!r} %" in line
    assert "…" not in text


def test_half_plane_reports_margin(tmp_path: Path) -> None:
    layout = tmp_path / "dir.toml"
    layout.write_text(
        LAYOUT.read_text()
        + '\n[[constraints]]\ntype = "velocity_direction"\nwheel = "fl"\nbeta = [1.0, 0.0]\n'
    )
    plan = tmp_path / "back.csv"  # rolling backward at 0.5 m/s: beta' z = -0.5 for every wheel
    rows = [[k, 0.01 * k, -0.5, 0.0, 0.0] for k in range(5)]
    plan.write_text("k,t,vx,vy,omega\n" + "\n".join(",".join(map(str, r)) for r in rows) + "\n")
    code, text = run_cli("check", str(layout), str(plan), "--plain")
    assert code == 1
    assert "velocity_direction margin -0.5 at wheel fl, k = 0" in text.splitlines()[0]
    line = next(ln for ln in text.splitlines() if ln.startswith("velocity_direction "))
    assert "margin -0.5" in line and "%" not in line


def test_json_for_unusable_input(tmp_path: Path, plans: dict[str, Path]) -> None:
    missing = tmp_path / "nope.csv"
    code, doc = _json(missing)
    assert code == 2 and doc["ok"] is False and str(missing) in str(doc["error"])
    broken = tmp_path / "bad.toml"
    broken.write_text("[robot\n")
    code, doc = _json(plans["csv"], layout=broken)
    assert code == 2 and doc["ok"] is False and str(broken) in str(doc["error"])
    code, doc = _json(plans["csv"], "--tolerance", "2")
    assert code == 2 and "--tolerance" in str(doc["error"])
    code, doc = _json(plans["json"], layout=TRI)
    assert code == 2 and "plan is for imoro" in str(doc["error"])


def test_layout_must_match_the_plan(plans: dict[str, Path], tmp_path: Path) -> None:
    code, text = run_cli("check", str(TRI), str(plans["json"]))
    line = " ".join(text.split())
    assert code == 2
    assert (
        "plan is for imoro (4 wheels: fl, rl, fr, rr), layout is tri (3 wheels: w0, w1, w2)" in line
    )
    assert "--force" in line
    code, text = run_cli("check", str(TRI), str(plans["csv"]))
    assert code == 2 and "fl, rl, fr, rr" in " ".join(text.split())
    code, text = run_cli("check", str(TRI), str(plans["csv"]), "--force")
    assert code in (0, 1) and text.startswith(("OK: ", "FAIL: "))
    # a plan of velocities only names no wheels: audited on any layout
    cols = read_plan(plans["csv"])
    bare = _write(tmp_path / "bare.csv", cols, ["k", "t", "vx", "vy", "omega"])
    code, text = run_cli("check", str(TRI), str(bare))
    assert code in (0, 1) and text.startswith(("OK: ", "FAIL: "))
    # same wheel names elsewhere on the chassis: refused too
    moved = tmp_path / "moved.toml"
    moved.write_text(LAYOUT.read_text().replace("[0.3275, 0.1675]", "[0.4, 0.1675]"))
    code, text = run_cli("check", str(moved), str(plans["json"]))
    assert code == 2 and "wheel fl at (0.3275, 0.1675)" in " ".join(text.split())


def test_plugins_lines_never_wrap() -> None:
    code, text = run_cli("plugins")
    assert code == 0
    tops = [ln.split("\t") for ln in text.splitlines() if not ln.startswith("\t")]
    listed = {(f[0], f[1]) for f in tops}
    for info in describe_all():
        assert (info.found.group.removeprefix("swmr."), info.found.name) in listed
    assert any(ln.split("\t")[1] == "velocity_direction" for ln in text.splitlines() if "\t" in ln)


def test_plugins_json() -> None:
    code, text = run_cli("plugins", "--json")
    assert code == 0
    doc = json.loads(text)
    by_name = {(p["group"], p["name"]): p for p in doc}
    assert len(by_name) == len(describe_all())
    speed = by_name[("swmr.constraints", "wheel_speed")]
    assert speed["distribution"] == "swmr" and speed["version"] and speed["error"] is None
    (opt,) = speed["options"]
    assert opt == {
        "name": "max",
        "type": "float",
        "required": True,
        "default": None,
        "unit": "m/s",
        "description": "Largest ground speed of any wheel [m/s].",
    }
    tracking = {o["name"]: o for o in by_name[("swmr.costs", "tracking")]["options"]}
    assert tracking["q"]["default"] == [30.0, 30.0, 1.0] and tracking["q"]["required"] is False
    phase = {o["name"]: o for o in by_name[("swmr.layouts", "regular_polygon")]["options"]}
    assert phase["phase"]["unit"] == "rad" and phase["count"]["unit"] is None
    assert "``" not in text


@pytest.mark.parametrize(
    "command", ["", "plan", "check", "plot", "plugins", "ref", "init", "bench", "serve", "version"]
)
def test_help_without_markup_and_flags_without_value(command: str) -> None:
    code, text = run_cli(*([command] if command else []), "--help")
    assert code == 0
    assert "``" not in text and ":func:" not in text
    for line in text.splitlines():
        m = re.search(r"(--[a-z-]+)\s+(<bool>|BOOLEAN)", line)
        assert m is None, line


def test_report_dict_matches_plain_listing(plans: dict[str, Path]) -> None:
    from swmr_cli.audit.checks import audit
    from swmr_cli.model.build import build_model
    from swmr_cli.model.config import load_config

    model = build_model(load_config(LAYOUT))
    report = audit(model, load_plan(plans["csv"]))
    assert report.summary().startswith("OK: ")
    assert report.flagged_k() == []
    assert report.plain().splitlines() == [report.summary(), *(f"note: {n}" for n in report.notes)]
    assert report.to_dict()["integrator"] == report.integrator == "exact"
