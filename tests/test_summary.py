"""swmr plan's summary: tracking error in metres, limit use, timing, status counts, --max-error."""

from __future__ import annotations

import json
import math
import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from swmr_cli.closed_loop import Simulation, simulate
from swmr_cli.figures.binding import binding_at
from swmr_cli.figures.summary import plan_summary
from swmr_cli.model.build import Model, build_model
from swmr_cli.model.config import load_config
from swmr_cli.references.generators import generate, to_csv_text
from swmr_cli.references.samples import resample

from .conftest import LAYOUT, REF, ROOT, check_simulation, read_plan, run_cli

LAYOUTS = ROOT / "layouts"


@pytest.fixture(scope="module")
def paper(imoro: Model) -> Simulation:
    from swmr_cli.references.samples import read_reference

    return simulate(imoro, resample(read_reference(REF), imoro.tau), "rest")


def test_errors_are_the_distances_to_the_reference(imoro: Model, paper: Simulation) -> None:
    s = plan_summary(imoro, paper)
    d = paper.poses - paper.reference
    dist = np.sqrt(d[:, 0] ** 2 + d[:, 1] ** 2)
    pos = s["position_error"]
    assert pos["max"] == pytest.approx(dist.max(), rel=1e-12)
    assert pos["rms"] == pytest.approx(math.sqrt(np.mean(dist**2)), rel=1e-12)
    assert pos["final"] == pytest.approx(dist[-1], rel=1e-12)
    assert pos["max_k"] == int(np.argmax(dist)) and pos["max_t"] == pytest.approx(
        paper.t[pos["max_k"]]
    )
    heading = np.array([math.remainder(v, 2 * math.pi) for v in d[:, 2]])
    assert s["heading_error"]["max"] == pytest.approx(np.abs(heading).max(), rel=1e-12)
    assert s["steps"] == paper.t.size - 1
    q, r = np.array([30.0, 30.0, 1.0]), np.array([0.3, 0.3, 0.3])
    assert s["metric_21"] == pytest.approx(paper.metric(q, r), rel=1e-12)
    ms = paper.solve_ms[1:]
    assert s["solve_ms"]["median"] == pytest.approx(np.median(ms))
    assert s["solve_ms"]["max"] == pytest.approx(ms.max())


def test_shifting_the_path_shows_as_position_error(imoro: Model, paper: Simulation) -> None:
    moved = paper.poses.copy()
    moved[:, 1] += 0.3  # the whole executed path 0.3 m to the left of where it was
    base = plan_summary(imoro, paper)["position_error"]
    s = plan_summary(imoro, replace(paper, poses=moved, reference=paper.poses.copy()))
    assert s["position_error"]["max"] == pytest.approx(0.3, abs=1e-12)
    assert s["position_error"]["rms"] == pytest.approx(0.3, abs=1e-12)
    assert s["heading_error"]["max"] == 0.0
    assert base["max"] < 0.3


def test_limit_use_is_worst_over_wheels(imoro: Model, paper: Simulation) -> None:
    limits = plan_summary(imoro, paper)["limits"]
    speeds = np.abs(paper.speeds).max()
    assert limits["wheel_speed"]["worst"] == pytest.approx(speeds, rel=1e-12)
    assert limits["wheel_speed"]["use"] == pytest.approx(speeds / 5.0, rel=1e-12)
    assert limits["wheel_speed"]["unit"] == "m/s"
    rate = np.abs(paper.rates).max()
    assert limits["steering_rate"]["worst"] == pytest.approx(rate, rel=1e-12)
    assert limits["steering_rate"]["limit"] == pytest.approx(5 * math.pi)
    assert 0.99 < limits["steering_rate"]["use"] <= 1.0  # the planner uses the limit


def test_status_counts_by_first_part_and_outcome(imoro: Model, paper: Simulation) -> None:
    statuses = ["warm:converged", "warm:max_iterations", "hold:converged", "infeasible"]
    statuses += ["warm:kept:cost rose", "rest:stop", "turn"]
    n = paper.t.size - 1
    status = ["start"] + [statuses[i % len(statuses)] for i in range(n)]
    counts = plan_summary(imoro, replace(paper, status=status))["status"]
    first: dict[str, int] = {}
    outcome: dict[str, int] = {}
    for s in status[1:]:
        parts = s.split(":")
        first[parts[0]] = first.get(parts[0], 0) + 1
        key = parts[1] if len(parts) > 1 else parts[0]
        outcome[key] = outcome.get(key, 0) + 1
    assert counts["first"] == first and counts["outcome"] == outcome
    assert sum(counts["first"].values()) == n
    assert "kept" in counts["outcome"] and "cost rose" not in counts["outcome"]


def test_binding_limit_before_an_error(imoro: Model, paper: Simulation) -> None:
    k = int(np.argmax(np.abs(paper.rates).max(axis=1)))
    bind = binding_at(imoro, paper, k, window=0)
    assert bind.name == "steering_rate" and bind.k == k
    assert bind.use == pytest.approx(np.abs(paper.rates[k]).max() / (5 * math.pi))


def _old_circle(tmp_path: Path) -> Path:
    ref = tmp_path / "circle.csv"
    ref.write_text(to_csv_text(generate("circle", radius=0.5, duration=2.0)))
    return ref


def test_plan_warns_when_the_robot_is_far_off(tmp_path: Path) -> None:
    # the old default circle: 1.57 m/s while turning at pi rad/s, beyond octo8's 2 m/s wheels
    ref = _old_circle(tmp_path)
    out = tmp_path / "p.json"
    code, text = run_cli("plan", str(LAYOUTS / "octo8.toml"), "--ref", str(ref), "-o", str(out))
    assert code == 0, text
    summary = json.loads(out.read_text())["header"]["summary"]
    worst = summary["position_error"]["max"]
    assert worst > 0.5
    flat = " ".join(text.split())
    m = re.search(r"warning: the robot was up to (\d+\.\d+) m off the reference", flat)
    assert m and float(m.group(1)) == pytest.approx(worst, abs=5e-4), flat
    assert f"k = {summary['position_error']['max_k']}" in flat and "binding there" in flat
    code, text = run_cli(
        "plan", str(LAYOUTS / "octo8.toml"), "--ref", str(ref), "-o", str(out), "--strict", "-q"
    )
    assert code == 1 and "warning:" in text
    code, text = run_cli(
        "plan",
        str(LAYOUTS / "octo8.toml"),
        "--ref",
        str(ref),
        "-o",
        str(out),
        "--strict",
        "--max-error",
        f"{worst + 0.01}",
        "-q",
    )
    assert code == 0 and "warning" not in text


def test_summary_table_in_units(tmp_path: Path) -> None:
    out = tmp_path / "p.csv"
    code, text = run_cli("plan", str(LAYOUT), "--ref", str(REF), "-o", str(out))
    assert code == 0, text
    cols = read_plan(out)
    dist = np.hypot(cols["x"] - cols["ref_x"], cols["y"] - cols["ref_y"])
    m = re.search(r"position error max / RMS / final\s*│\s*([\d.]+) / ([\d.]+) / ([\d.]+) m", text)
    assert m, text
    assert float(m.group(1)) == pytest.approx(dist.max(), abs=5e-5)
    assert float(m.group(3)) == pytest.approx(dist[-1], abs=5e-5)
    assert "warning" not in text  # the paper robot on the paper reference stays within 0.25 m


@pytest.mark.parametrize("layout", ["octo8", "rover6"])
def test_default_circle_is_followed_by_the_slowest_layouts(layout: str, tmp_path: Path) -> None:
    model = build_model(load_config(LAYOUTS / f"{layout}.toml"))
    sim = simulate(model, resample(generate("circle"), model.tau), "rest")
    check_simulation(model, sim, tmp_path / "p.csv")
    assert plan_summary(model, sim)["position_error"]["max"] < 0.25


def test_ref_help_shows_every_default() -> None:
    import inspect

    from swmr_cli.references.generators import GENERATORS

    code, text = run_cli("ref", "--help")
    assert code == 0
    flat = " ".join(text.replace("│", " ").split())
    for name in ("line", "circle", "lemniscate"):
        duration = inspect.signature(GENERATORS[name]).parameters["duration"].default
        assert f"{name} {duration:g}" in flat, (name, flat)
    assert "Default: 0.5." in flat  # radius (circle only) and speed (polyline only)
    assert "pi/2" in flat and "``" not in text
