"""swmr plot: plan and bench figures as valid images of the expected size and number of axes."""

from __future__ import annotations

import json
import re
import struct
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from swmr_cli.audit.checks import audit
from swmr_cli.audit.planfile import load_plan

from .conftest import LAYOUT, REF, ROOT, read_plan, run_cli

pytest.importorskip("matplotlib", reason="swmr plot needs the plot extra: pip install swmr[plot]")

from swmr_cli.figures import bench_figure as bench_module
from swmr_cli.figures import plan_figure as plan_module

PLAN_PX = (1500, 900)
BENCH_PX = (1200, 500)


def png_size(path: Path) -> tuple[int, int]:
    """Width and height of a PNG from its signature and IHDR chunk."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR", path
    w, h = struct.unpack(">II", data[16:24])
    return int(w), int(h)


def svg_size(path: Path) -> tuple[float, float]:
    root = ET.parse(path).getroot()
    assert root.tag.endswith("svg")
    return float(root.attrib["width"].removesuffix("pt")), float(
        root.attrib["height"].removesuffix("pt")
    )


def pdf_size(path: Path) -> tuple[float, float]:
    data = path.read_bytes()
    assert data.startswith(b"%PDF-") and data.rstrip().endswith(b"%%EOF")
    m = re.search(rb"/MediaBox\s*\[\s*0 0 ([\d.]+) ([\d.]+)\s*\]", data)
    assert m
    return float(m.group(1)), float(m.group(2))


@pytest.fixture(scope="module")
def bumped(plans: dict[str, Path]) -> Path:
    """The CSV plan with wheel fl turned too fast at k = 40 (so swmr check flags it)."""
    cols = read_plan(plans["csv"])
    lines = plans["csv"].read_text().splitlines()
    head = lines[0].split(",")
    j = head.index("fl_angle")
    cells = lines[41].split(",")
    cells[j] = repr(float(cols["fl_angle"][40]) + 1.5 * 5 * np.pi * 0.01)
    lines[41] = ",".join(cells)
    path = plans["csv"].with_name("bumped.csv")
    path.write_text("\n".join(lines) + "\n")
    return path


BENCH = {
    "swmr_bench": 1,
    "machine": {"cpu": "test"},
    "versions": {"swmr": "0.1.0"},
    "scenario": {"layout": "layouts/imoro.toml"},
    "results": [
        {
            "method": "proposed",
            "iterations": 1,
            "median_ms": 0.8,
            "p90_ms": 1.0,
            "max_ms": 2.5,
            "metric": 9.79,
            "step_ms": [0.7, 0.8, 0.8, 0.9, 1.0, 2.5],
        },
        {
            "method": "proposed",
            "iterations": 3,
            "median_ms": 1.9,
            "p90_ms": 2.2,
            "max_ms": 3.0,
            "metric": 9.39,
            "step_ms": [1.8, 1.9, 2.0, 2.2, 3.0],
        },
        {
            "method": "ipopt",
            "iterations": None,
            "median_ms": 4.4,
            "p90_ms": 5.0,
            "max_ms": 9.0,
            "metric": 9.30,
        },
        {
            "method": "elmpc",
            "iterations": 1,
            "median_ms": 0.27,
            "p90_ms": 0.3,
            "max_ms": 0.6,
            "metric": 9.29,
        },
        {
            "method": "elmpc2",
            "iterations": 2,
            "median_ms": 0.5,
            "p90_ms": 0.55,
            "max_ms": 1.1,
            "metric": 9.30,
        },
    ],
}


@pytest.fixture()
def bench_file(tmp_path: Path) -> Path:
    path = tmp_path / "bench.json"
    path.write_text(json.dumps(BENCH))
    return path


@pytest.mark.parametrize("ext", ["png", "svg", "pdf"])
def test_plan_figure_files(plans: dict[str, Path], tmp_path: Path, ext: str) -> None:
    fig = tmp_path / f"plan.{ext}"
    code, text = run_cli("plot", str(plans["csv"]), "--layout", str(LAYOUT), "-o", str(fig))
    assert code == 0, text
    assert "6 panels" in text and "0 flagged steps" in text
    if ext == "png":
        assert png_size(fig) == PLAN_PX
    elif ext == "svg":
        assert svg_size(fig) == (PLAN_PX[0] * 0.72, PLAN_PX[1] * 0.72)
    else:
        assert pdf_size(fig) == (PLAN_PX[0] * 0.72, PLAN_PX[1] * 0.72)
    assert [p.name for p in tmp_path.iterdir()] == [fig.name]  # no temporary file left


def test_json_plan_needs_no_layout(plans: dict[str, Path], tmp_path: Path) -> None:
    fig = tmp_path / "p.png"
    code, text = run_cli("plot", str(plans["json"]), "-o", str(fig))
    assert code == 0, text
    assert png_size(fig) == PLAN_PX


def test_csv_plan_needs_a_layout(plans: dict[str, Path], tmp_path: Path) -> None:
    fig = tmp_path / "p.png"
    code, text = run_cli("plot", str(plans["csv"]), "-o", str(fig))
    assert code == 2 and "--layout" in text and not fig.exists()


def test_wrong_layout_or_extension_exit_2(plans: dict[str, Path], tmp_path: Path) -> None:
    fig = tmp_path / "p.png"
    tri = ROOT / "layouts" / "tri.toml"
    code, text = run_cli("plot", str(plans["json"]), "--layout", str(tri), "-o", str(fig))
    assert code == 2 and "plan is for imoro" in " ".join(text.split()) and not fig.exists()
    code, text = run_cli("plot", str(plans["json"]), "-o", str(tmp_path / "p.jpg"))
    assert code == 2 and ".png, .svg or .pdf" in text
    assert list(tmp_path.iterdir()) == []


def test_plan_figure_axes_and_flagged_steps(bumped: Path) -> None:
    from swmr_cli.model.build import build_model
    from swmr_cli.model.config import load_config

    model = build_model(load_config(LAYOUT))
    plan = load_plan(bumped)
    report = audit(model, plan)
    assert 40 in report.flagged_k()
    fig = plan_module.plan_figure(model, plan, report, "test")
    try:
        assert len(fig.axes) == 6
        t40 = float(plan.columns["t"][40])
        rate_ax = fig.axes[2]
        red = [
            ln for ln in rate_ax.get_lines() if ln.get_color() == "red" and ln.get_marker() == "o"
        ]
        assert red and any(np.isclose(np.asarray(ln.get_xdata()), t40).any() for ln in red)
        # the limit lines sit at +-omega_max
        levels = {
            round(float(ln.get_ydata()[0]), 9)
            for ln in rate_ax.get_lines()
            if ln.get_linestyle() == "--"
        }
        assert levels == {round(5 * np.pi, 9), round(-5 * np.pi, 9)}
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_bench_figure(bench_file: Path, tmp_path: Path) -> None:
    fig_path = tmp_path / "bench.png"
    code, text = run_cli("plot", str(bench_file), "-o", str(fig_path))
    assert code == 0, text
    assert png_size(fig_path) == BENCH_PX
    doc = bench_module.read_bench(bench_file)
    assert doc is not None
    fig = bench_module.bench_figure(doc, "test")
    try:
        assert len(fig.axes) == 2
        ax_t, ax_m = fig.axes
        # proposed's metric against iterations, then the flat lines of the other methods
        lines = {ln.get_label(): ln for ln in ax_m.get_lines()}
        assert list(lines["proposed"].get_xdata()) == [1.0, 3.0]
        assert list(lines["proposed"].get_ydata()) == [9.79, 9.39]
        assert float(lines["ipopt"].get_ydata()[0]) == 9.30
        # e-LMPC's SQP steps as one series (Fig. 7): elmpc at 1, elmpc2 at 2
        assert list(lines["elmpc"].get_xdata()) == [1.0, 2.0]
        assert list(lines["elmpc"].get_ydata()) == [9.29, 9.30]
        # whisker caps: min/max of step_ms, or the median and max where there is none
        tops = sorted({round(float(y), 9) for ln in ax_t.get_lines() for y in ln.get_ydata()})
        for res in BENCH["results"]:
            assert res["max_ms"] in tops
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_bench_without_step_times_uses_median_p90_max(tmp_path: Path) -> None:
    doc = json.loads(json.dumps(BENCH))
    for res in doc["results"]:
        res.pop("step_ms", None)
    path = tmp_path / "b.json"
    path.write_text(json.dumps(doc))
    fig = bench_module.bench_figure(bench_module.read_bench(path) or {}, "t")
    try:
        ys = {round(float(y), 9) for ln in fig.axes[0].get_lines() for y in ln.get_ydata()}
        for res in doc["results"]:
            assert {res["median_ms"], res["p90_ms"], res["max_ms"]} <= ys
    finally:
        import matplotlib.pyplot as plt

        plt.close(fig)


def test_bad_bench_file_names_the_field(tmp_path: Path) -> None:
    doc = json.loads(json.dumps(BENCH))
    doc["results"][2]["median_ms"] = "fast"
    path = tmp_path / "b.json"
    path.write_text(json.dumps(doc))
    code, text = run_cli("plot", str(path), "-o", str(tmp_path / "b.png"))
    assert code == 2 and "results[2].median_ms" in text and not (tmp_path / "b.png").exists()


def test_without_matplotlib_exit_2_with_install_command(
    plans: dict[str, Path], tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setitem(sys.modules, "matplotlib", None)  # import matplotlib raises ImportError
    fig = tmp_path / "p.png"
    code, text = run_cli("plot", str(plans["json"]), "-o", str(fig))
    assert code == 2
    assert 'pip install "swmr[plot]"' in " ".join(text.split())
    assert not fig.exists()


def test_choreo_traj_plan_with_its_layout(tmp_path: Path) -> None:
    traj = tmp_path / "p.traj"
    code, text = run_cli("plan", str(LAYOUT), "--ref", str(REF), "-o", str(traj), "-q")
    assert code == 0, text
    fig = tmp_path / "p.png"
    code, text = run_cli("plot", str(traj), "-o", str(fig))
    assert code == 2 and "--layout" in text and not fig.exists()
    code, text = run_cli("plot", str(traj), "--layout", str(LAYOUT), "-o", str(fig))
    assert code == 0, text
    assert png_size(fig) == PLAN_PX and "0 flagged steps" in text
