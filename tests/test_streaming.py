"""Streamed plans: blocks of rows written as they come, summaries accumulated block by block."""

from __future__ import annotations

import json
import random
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swmr_cli.audit.checks import audit
from swmr_cli.audit.planfile import load_plan
from swmr_cli.closed_loop import Rows, Simulation, blocks, closed_loop, collect, simulate
from swmr_cli.figures.binding import binding_at
from swmr_cli.figures.summary import PlanFigures, plan_summary
from swmr_cli.model.build import Model, build_model
from swmr_cli.model.config import load_config
from swmr_cli.plans.writer import PlanWriter, plan_csv, plan_json, predictions_csv, predictions_path
from swmr_cli.references.samples import read_reference, resample

from .conftest import LAYOUT, REF, ROOT
from .conftest import run_cli as run


@pytest.fixture(scope="module")
def paper(imoro: Model) -> Simulation:
    return simulate(imoro, resample(read_reference(REF), imoro.tau), "reference")


@pytest.fixture(scope="module")
def rover() -> tuple[Model, Simulation]:
    """rover6 from rest on the paper's reference: its worst position error is mid-plan."""
    model = build_model(load_config(ROOT / "layouts" / "rover6.toml"))
    return model, simulate(model, resample(read_reference(REF), model.tau), "rest")


def split(rows: Rows, sizes: list[int]) -> list[Rows]:
    """Cut one block into consecutive blocks of the given sizes."""
    out, k = [], 0
    for n in sizes:
        if k >= rows.n:
            break
        part = slice(k, min(k + n, rows.n))
        fields: dict[str, Any] = {
            name: getattr(rows, name)[part]
            for name in (
                "t",
                "poses",
                "nu",
                "angles",
                "speeds",
                "rates",
                "reference",
                "iterations",
                "solve_ms",
                "solver_ms",
                "solver_iterations",
                "cost",
                "status",
                "over_budget",
                "predictions",
            )
        }
        prev = rows.nu[k - 1] if k else rows.nu[0]
        out.append(Rows(k0=k, previous_nu=prev, **fields))
        k += n
    return out


def random_sizes(seed: int) -> list[int]:
    rng = random.Random(seed)
    return [rng.choice([1, 2, 5, 6, 7, 13, 64]) for _ in range(200)]


def test_stream_is_the_in_memory_loop(imoro: Model, paper: Simulation) -> None:
    samples = resample(read_reference(REF), imoro.tau)
    again = collect(closed_loop(imoro, samples, "reference"), imoro.K)
    for name in ("t", "poses", "nu", "angles", "speeds", "rates", "reference", "predictions"):
        assert np.array_equal(getattr(again, name), getattr(paper, name)), name
    assert again.status == paper.status
    got = list(blocks(closed_loop(imoro, samples, "reference"), 7, imoro.K))
    assert [b.k0 for b in got] == list(range(0, 101, 7))
    assert sum(b.n for b in got) == 101
    assert np.array_equal(np.concatenate([b.nu for b in got]), paper.nu)
    assert np.array_equal(got[3].previous_nu, paper.nu[20])


@pytest.mark.parametrize("seed", [1, 2, 3])
@pytest.mark.parametrize("json_format", [False, True], ids=["csv", "json"])
def test_streamed_files_are_the_whole_plans_bytes(
    imoro: Model, paper: Simulation, tmp_path: Path, seed: int, json_format: bool
) -> None:
    header = {"robot": {"name": "imoro"}, "summary": {"steps": 100}}
    path = tmp_path / ("p.json" if json_format else "p.csv")
    with PlanWriter(path, imoro.wheel_names, json_format, predictions=True) as w:
        for block in split(paper.rows(), random_sizes(seed)):
            w.write(block)
        assert not path.exists()  # nothing at the target before the commit
        w.commit(header if json_format else None)
    assert w.rows_written == 101
    if json_format:
        text = path.read_text()
        assert text == plan_json(paper, imoro.wheel_names, header, predictions=True)
        doc = json.loads(text)
        assert list(doc) == ["swmr_plan", "columns", "rows", "predictions", "header"]
        assert len(doc["rows"]) == 101 and np.array(doc["predictions"]).shape == (100, 6, 3)
        assert doc["header"] == header
    else:
        assert path.read_text() == plan_csv(paper, imoro.wheel_names)
        assert predictions_path(path).read_text() == predictions_csv(paper)
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(
        [path.name] + ([] if json_format else [predictions_path(path).name])
    )
    report = audit(imoro, load_plan(path))  # as swmr check reads it
    assert report.ok, [c.row() for c in report.failed]


@pytest.mark.parametrize("json_format", [False, True], ids=["csv", "json"])
def test_an_error_mid_stream_leaves_the_old_file(
    imoro: Model, paper: Simulation, tmp_path: Path, json_format: bool
) -> None:
    path = tmp_path / ("p.json" if json_format else "p.csv")
    path.write_text("old\n")
    with (
        pytest.raises(RuntimeError, match="planner died"),
        PlanWriter(path, imoro.wheel_names, json_format, predictions=True) as w,
    ):
        for i, block in enumerate(split(paper.rows(), [10] * 11)):
            w.write(block)
            if i == 5:
                raise RuntimeError("planner died")
    assert path.read_text() == "old\n"
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left


def _close(a: Any, b: Any, where: str = "") -> None:
    if isinstance(a, dict):
        assert a.keys() == b.keys(), where
        for key in a:
            _close(a[key], b[key], f"{where}/{key}")
    elif isinstance(a, float):
        assert b == pytest.approx(a, rel=1e-12, abs=1e-12), where
    else:
        assert a == b, where


@pytest.mark.parametrize("seed", [4, 5, 6, 7])
def test_figures_over_blocks_are_the_whole_plans(
    rover: tuple[Model, Simulation], seed: int
) -> None:
    model, sim = rover
    whole = plan_summary(model, sim)
    k = whole["position_error"]["max_k"]
    assert 0 < k < 100  # the binding window reaches back over block boundaries
    figures = PlanFigures(model)
    for block in split(sim.rows(), random_sizes(seed)):
        figures.add(block)
    _close(whole, figures.result())
    assert figures.binding() == binding_at(model, sim, k)


def test_figures_of_the_paper_plan(imoro: Model, paper: Simulation) -> None:
    s = plan_summary(imoro, paper)
    q, r = np.array([30.0, 30.0, 1.0]), np.array([0.3, 0.3, 0.3])
    assert s["metric_21"] == pytest.approx(paper.metric(q, r), rel=1e-12)
    assert s["steps"] == 100
    assert s["iterations_mean"] == pytest.approx(paper.iterations[1:].mean())
    assert s["solve_ms"]["median"] == pytest.approx(float(np.median(paper.solve_ms[1:])))
    steer = s["limits"]["steering_rate"]
    assert steer["worst"] == pytest.approx(np.abs(paper.rates).max())


@pytest.mark.parametrize("suffix", ["csv", "json"])
def test_streamed_plans_pass_check(tmp_path: Path, suffix: str) -> None:
    ref = tmp_path / "line.csv"
    code, text = run("ref", "line", "-o", str(ref), "--duration", "6", "--length", "3")
    assert code == 0, text
    plan = tmp_path / f"plan.{suffix}"
    code, text = run("plan", str(LAYOUT), "--ref", str(ref), "-o", str(plan), "-q",
                     "--predictions")  # fmt: skip
    assert code == 0, text
    code, text = run("check", str(LAYOUT), str(plan))
    assert code == 0, text
    if suffix == "json":
        doc = json.loads(plan.read_text())
        assert len(doc["rows"]) == 601 and doc["header"]["summary"]["steps"] == 600
        assert len(doc["predictions"]) == 600


def test_a_target_that_cannot_be_written_leaves_nothing(imoro: Model, tmp_path: Path) -> None:
    from swmr_cli.errors import OutputError

    path = tmp_path / "p.csv"
    predictions_path(path).mkdir()  # the second file of the pair cannot be written
    with (
        pytest.raises(OutputError, match="folder"),
        PlanWriter(path, imoro.wheel_names, predictions=True),
    ):
        pass
    assert [p.name for p in tmp_path.iterdir()] == [predictions_path(path).name]
