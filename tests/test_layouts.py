"""Every shipped layout loads, plans and passes ``swmr check``; layout plugins place wheels."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from swmr_cli.cli import app
from swmr_cli.errors import ConfigError
from swmr_cli.model.build import build_model
from swmr_cli.model.config import load_config, parse_config

from .conftest import ROOT, read_plan

runner = CliRunner()
LAYOUTS = sorted((ROOT / "layouts").glob("*.toml"))


def test_the_issue_asks_for_these_layouts() -> None:
    names = {p.stem for p in LAYOUTS}
    assert {"imoro", "tri", "rover6", "asym4", "octo8"} <= names
    counts = {p.stem: build_model(load_config(p)).N for p in LAYOUTS}
    assert counts["tri"] == 3 and counts["rover6"] == 6 and counts["octo8"] == 8
    assert counts["imoro"] == counts["asym4"] == 4


@pytest.fixture(scope="module")
def slow_circle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("ref") / "circle.csv"
    res = runner.invoke(
        app, ["ref", "circle", "--radius", "0.5", "--duration", "8", "-o", str(path)]
    )
    assert res.exit_code == 0, res.output
    return path


@pytest.mark.parametrize("layout", LAYOUTS, ids=[p.stem for p in LAYOUTS])
def test_shipped_layout_plans_and_checks(layout: Path, slow_circle: Path, tmp_path: Path) -> None:
    out = tmp_path / "plan.csv"
    res = runner.invoke(app, ["plan", str(layout), "--ref", str(slow_circle), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    res = runner.invoke(app, ["check", str(layout), str(out)])
    assert res.exit_code == 0, res.output
    cols = read_plan(out)
    err = np.hypot(cols["x"] - cols["ref_x"], cols["y"] - cols["ref_y"])
    assert np.mean(err) < 0.1  # it follows the circle, not only stays feasible


def test_rectangle_layout_matches_explicit_corners() -> None:
    cfg = parse_config(
        {
            "robot": {"layout": {"type": "rectangle", "length": 0.655, "width": 0.335}},
            "limits": {"steer_rate": 10.0},
        },
        "t",
    )
    m = build_model(cfg)
    imoro = build_model(load_config(ROOT / "layouts" / "imoro.toml"))
    assert m.wheel_names == imoro.wheel_names
    assert np.allclose(m.positions, imoro.positions)


def test_regular_polygon_layout() -> None:
    cfg = parse_config(
        {
            "robot": {
                "layout": {"type": "regular_polygon", "count": 5, "radius": 0.4, "phase": 0.1}
            },
            "limits": {"steer_rate": 10.0},
        },
        "t",
    )
    m = build_model(cfg)
    assert m.N == 5
    assert np.allclose(np.hypot(*m.positions.T), 0.4)
    ang = np.unwrap(np.arctan2(m.positions[:, 1], m.positions[:, 0]))
    assert np.allclose(np.diff(ang), 2 * np.pi / 5) and np.isclose(ang[0], 0.1)


@pytest.mark.parametrize(
    ("robot", "field"),
    [
        ({"layout": {"type": "rectangle", "length": 0.5}}, "robot.layout.width"),
        ({"layout": {"type": "hexagon"}}, "robot.layout.type"),
        ({"layout": {"type": "regular_polygon", "count": 1, "radius": 1.0}}, "robot.layout.count"),
        ({}, "robot"),
    ],
)
def test_bad_layout_names_field(robot: dict[str, object], field: str) -> None:
    with pytest.raises(Exception) as info:
        build_model(
            parse_config({"robot": robot, "limits": {"steer_rate": 10.0}}, "t.toml"), "t.toml"
        )
    err = info.value
    assert getattr(err, "field", None) is not None
    assert str(err.field).startswith(field), err  # type: ignore[attr-defined]
    assert isinstance(err, ConfigError) or type(err).__name__ == "PluginError"
