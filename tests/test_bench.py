"""``swmr bench``: the report's schema, the measures it is made of, the command line."""

from __future__ import annotations

import dataclasses
import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from swmr_cli.baselines.elmpc import ELMPC
from swmr_cli.bench import measures, methods, report, run, scaling
from swmr_cli.closed_loop import simulate
from swmr_cli.errors import ConfigError
from swmr_cli.references.samples import read_reference, resample

from .conftest import REF, ROOT, imoro_variant, run_cli

LAYOUT = str(ROOT / "layouts" / "imoro.toml")


@pytest.fixture(scope="module")
def short_ref(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The paper's reference cut to its first 0.2 s."""
    path = tmp_path_factory.mktemp("ref") / "short.csv"
    lines = REF.read_text().splitlines()
    path.write_text("\n".join(lines[:22]) + "\n")
    return path


@pytest.fixture(scope="module")
def paper(imoro) -> np.ndarray:  # type: ignore[no-untyped-def]
    return resample(read_reference(REF), imoro.tau)


def test_bench_command_writes_a_valid_report(short_ref: Path, tmp_path: Path) -> None:
    out, md = tmp_path / "b.json", tmp_path / "b.md"
    code, text = run_cli(
        "bench",
        LAYOUT,
        "--ref",
        str(short_ref),
        "--repeat",
        "1",
        "-o",
        str(out),
        "--markdown",
        str(md),
    )
    assert code == 0, text
    doc = json.loads(out.read_text())
    assert report.validate(doc) == []
    have = [methods.missing_package(m) is None for m in methods.METHODS]
    expected = sum(
        (2 if m in methods.ITERATED else 1)
        for m, ok in zip(methods.METHODS, have, strict=True)
        if ok
    )
    assert len(doc["results"]) == expected
    steps = doc["scenario"]["steps"]
    assert steps == 20
    for entry in doc["results"]:
        assert len(entry["step_ms"]) == steps - 1  # one round, the first period left out
        assert entry["median_ms"] == pytest.approx(float(np.median(entry["step_ms"])))
        assert entry["max_ms"] == max(entry["step_ms"])
        assert entry["feasible"] is True
    proposed = [e for e in doc["results"] if e["method"] == "proposed"]
    assert [e["iterations"] for e in proposed] == [1, 3]
    for e in proposed:
        assert e["violating_steps"] == 0 and e["worst_violation"] == 0.0
        assert e["predicted_violation"] == 0.0
        assert isinstance(e["refines"], bool)
    assert all(e["refines"] is None for e in doc["results"] if e["method"] in ("ipopt", "slsqp"))
    text_md = md.read_text()
    assert "| method | solved | median ms" in text_md and "proposed x3" in text_md


def test_validate_catches_schema_breaks() -> None:
    entry = {
        "method": "proposed",
        "iterations": 1,
        "median_ms": 1.0,
        "p90_ms": 1.0,
        "max_ms": 2.0,
        "metric": 9.8,
        "max_position_error": 0.09,
        "violating_steps": 0,
        "worst_violation": 0,
        "predicted_violation": 0.0,
        "feasible": True,
        "refines": None,
        "step_ms": [1.0, 2.0],
    }
    doc = {"swmr_bench": 1, "machine": {}, "versions": {}, "scenario": {}, "results": [entry]}
    assert report.validate(doc) == []
    for key, bad in (
        ("feasible", 1),
        ("violating_steps", True),
        ("iterations", 1.5),
        ("median_ms", "1"),
        ("refines", "yes"),
        ("step_ms", ["a"]),
    ):
        broken = {**doc, "results": [{**entry, key: bad}]}
        assert report.validate(broken), key
    missing = {k: v for k, v in entry.items() if k != "metric"}
    assert report.validate({**doc, "results": [missing]})
    assert report.validate({**doc, "swmr_bench": 2})


def test_audited_counts_what_check_counts(imoro, paper) -> None:  # type: ignore[no-untyped-def]
    """e-LMPC's executed wheel speeds over 5 m/s: the steps the audit flags are exactly those
    rows, and the worst violation is the worst speed's excess over 5 m/s relative to it."""
    sim = simulate(imoro, paper, "reference", make_planner=ELMPC)
    steps, worst, failed = measures.audited(imoro, measures.plan_data(imoro, sim, "elmpc"))
    z = (sim.nu @ imoro.wheel_map).reshape(-1, imoro.N, 2)
    speed = np.hypot(z[..., 0], z[..., 1]).max(axis=1)
    rate = np.abs(np.diff(sim.angles, axis=0)).max(axis=1) / imoro.tau
    over = (speed > 5.0) | np.concatenate([[False], rate > imoro.steer_rate])
    assert steps == int(np.count_nonzero(over)) > 0
    assert worst == pytest.approx((speed.max() - 5.0) / 5.0, rel=1e-9)
    assert any(name.startswith("wheel_speed") for name in failed)


def test_predicted_measures_a_known_turn(imoro, paper) -> None:  # type: ignore[no-untyped-def]
    """A planned wheel turn of 2 * delta in one step: steering fraction 2, and the cone is
    missed by sin(delta) (the excess angle is delta)."""
    sim = simulate(imoro, paper[:11], "reference")
    base = measures.predicted(imoro, sim)
    assert base.bilinear == 0.0 and base.steering <= 1.0 + 1e-9
    # step 3's plan: nu^0 = (1, 0, 0) with the wheels at 0, then a velocity 2 * delta to the left
    angles = sim.angles.copy()
    angles[3] = 0.0
    nu = sim.nu.copy()
    nu[3] = [1.0, 0.0, 0.0]
    pred = sim.predictions.copy()
    d = 2 * imoro.delta
    pred[3] = np.tile([np.cos(d), np.sin(d), 0.0], (imoro.K, 1))
    turned = dataclasses.replace(sim, angles=angles, nu=nu, predictions=pred)
    got = measures.predicted(imoro, turned)
    assert got.steering == pytest.approx(2.0, rel=1e-9)
    assert got.bilinear == pytest.approx(np.sin(imoro.delta), rel=1e-9)


def test_refinability(imoro, paper) -> None:  # type: ignore[no-untyped-def]
    """proposed refines from 1 to 3 iterations on the paper scenario (lower metric, nothing
    broken); a family with one iteration count gets null."""
    outcomes = run.run_bench(imoro, paper[:31], "reference", ["proposed", "elmpc"], [1, 3], 1)
    by = {o.config.label: o for o in outcomes}
    assert by["proposed x3"].metric < by["proposed x1"].metric
    assert by["proposed x1"].refines is True and by["proposed x3"].refines is True
    assert by["elmpc"].refines is None
    worse = dataclasses.replace(by["proposed x3"], violating_steps=1)
    measures._refinability([by["proposed x1"], worse])
    assert worse.refines is False


def test_growth_exponent_known_answer() -> None:
    sizes = [6, 12, 25, 50]
    assert scaling.growth_exponent(sizes, [2.0 * s**1.5 for s in sizes]) == pytest.approx(1.5)


def test_scaling_runs_every_size(imoro, paper) -> None:  # type: ignore[no-untyped-def]
    res = scaling.run_scaling(imoro, paper[:6], "reference", 1, 1)
    assert res["K"]["sizes"] == list(scaling.SCALING_K)
    assert res["N"]["sizes"] == list(scaling.SCALING_N)
    for axis in ("K", "N"):
        assert all(v > 0 for v in res[axis]["median_ms"])
        assert np.isfinite(res[axis]["exponent"])
    model = scaling.polygon_model(imoro, 6, 0.37)
    assert model.N == 6 and np.allclose(np.hypot(*model.positions.T), 0.37)


def test_missing_package_is_skipped_with_a_note(imoro, monkeypatch: pytest.MonkeyPatch) -> None:  # type: ignore[no-untyped-def]
    real = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "cvxpy" else real(name, *a)
    )
    run, notes = methods.select_methods(imoro, None)
    assert "cvxpy" not in run and "proposed" in run
    assert 'cvxpy: skipped, cvxpy is not installed (pip install "swmr[bench]")' in notes
    # any other note is about a package that is really missing here (the bench extra is
    # optional: the quick start's install has neither casadi nor cvxpy)
    for note in notes:
        package = note.split(", ")[1].split(" is not installed")[0]
        assert package == "cvxpy" or real(package) is None, note


def test_unsupported_layout(tmp_path: Path, short_ref: Path) -> None:
    """rover6 has an acceleration limit: named baselines are refused (exit 2, one line), by
    default they are skipped with a note and proposed runs."""
    model = imoro_variant([{"type": "wheel_speed", "max": 5.0}, {"type": "acceleration", "max": 3}])
    run, notes = methods.select_methods(model, None)
    assert run == ["proposed"] and len(notes) == len(methods.METHODS) - 1
    assert all(": skipped, " in note for note in notes)
    with pytest.raises(ConfigError):
        methods.select_methods(model, ["proposed", "elmpc"])
    rover = str(ROOT / "layouts" / "rover6.toml")
    code, text = run_cli(
        "bench",
        rover,
        "--ref",
        str(short_ref),
        "--methods",
        "elmpc",
        "-o",
        str(tmp_path / "b.json"),
    )
    assert code == 2 and len(text.strip().splitlines()) == 1 and "rover6.toml" in text
    assert not (tmp_path / "b.json").exists()


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--methods", "proposed,fmincon"], "--methods"),
        (["--methods", ","], "--methods"),
        (["--iterations", "0"], "--iterations"),
        (["--iterations", "one"], "--iterations"),
    ],
)
def test_bad_options_exit_2(short_ref: Path, tmp_path: Path, args: list[str], needle: str) -> None:
    out = tmp_path / "b.json"
    code, text = run_cli("bench", LAYOUT, "--ref", str(short_ref), *args, "-o", str(out))
    assert code == 2, text
    assert len(text.strip().splitlines()) == 1 and needle in text
    assert not out.exists()


def test_bench_json_never_holds_a_non_finite_number() -> None:
    import json as _json
    import math as _math

    doc = {"results": [{"metric": _math.nan, "max_ms": _math.inf, "step_ms": [1.0, -_math.inf]}]}
    text = report.json_text(doc)
    back = _json.loads(text)
    assert back["results"][0] == {"metric": None, "max_ms": None, "step_ms": [1.0, None]}
    assert "NaN" not in text and "Infinity" not in text


def test_bench_refuses_an_infeasible_start_in_one_line(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from swmr_cli.cli import app

    fast = tmp_path / "fast.csv"
    fast.write_text("t,x,y,psi\n0,0,0,0\n0.02,1,0,0\n0.04,2,0,0\n0.5,2,0,0\n")
    layout = Path(__file__).resolve().parents[1] / "layouts" / "rover6.toml"
    res = CliRunner().invoke(app, ["bench", str(layout), "--ref", str(fast)])
    assert res.exit_code == 2
    lines = [line for line in res.output.splitlines() if line.strip()]
    # rover6's acceleration limit makes the baselines skip with a note; no note may come first
    assert len(lines) == 1 and "--start" in lines[0], res.output
