"""What limits the plan: binding limits on scenarios whose answer is known, and --explain."""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import swmr_cli as swmr
from swmr_cli.closed_loop import simulate
from swmr_cli.figures.binding import BINDING_USE
from swmr_cli.figures.explain import relaxed_model
from swmr_cli.figures.summary import plan_summary
from swmr_cli.model.build import Model
from swmr_cli.references.generators import generate, to_csv_text
from swmr_cli.references.samples import resample
from swmr_cli.status import Status
from swmr_cli.terms import Trajectory

from .conftest import LAYOUT, imoro_variant, run_cli

#: A wheel-speed limit below the speed of the fast line (1.5 m/s straight ahead).
SLOW_WHEELS = 1.0


def _term(summary: dict[str, Any], name: str) -> dict[str, Any]:
    return next(t for t in summary["binding"]["terms"] if t["term"] == name)


def _binding(model: Model, ref: np.ndarray, start: str = "rest") -> dict[str, Any]:
    return plan_summary(model, simulate(model, resample(ref, model.tau), start))


def test_wheel_speed_binds_on_a_line_faster_than_it() -> None:
    model = imoro_variant([{"type": "wheel_speed", "max": SLOW_WHEELS}])
    fast = _binding(model, generate("line", length=3.0, duration=2.0))  # 1.5 m/s
    top = fast["binding"]["terms"][0]
    assert top["term"] == "wheel_speed" and top["constraint"] == 0
    # every wheel runs at the limit once the robot has reached it (a pure translation)
    assert top["share"] > 0.9
    assert [e["wheel"] for e in top["limits"]] == list(model.wheel_names)
    assert all(e["share"] > 0.9 for e in top["limits"])
    # the same line at half the limit's speed: nothing binds
    slow = _binding(model, generate("line", length=1.0, duration=2.0))
    assert all(t["active"] == 0 for t in slow["binding"]["terms"])


@pytest.mark.parametrize(("turn", "inside"), [(1.0, {"fl", "rl"}), (-1.0, {"fr", "rr"})])
def test_the_steering_limit_binds_at_a_sharp_corner(
    imoro: Model, turn: float, inside: set[str]
) -> None:
    # 1 m straight on, then a 90 degree turn (left or right) at t = 1 s
    corner = [(0, 0), (1, 0), (1, turn)]
    # heading fixed (a pure translation): every wheel steers alike, only at the corner
    s = _binding(imoro, generate("polyline", waypoints=corner, speed=1.0, heading="fixed"))
    steer = _term(s, "steering_rate")
    assert steer["constraint"] is None and steer["active"] > 0
    for r in steer["ranges"]:
        assert 0.9 <= r["from"] <= r["to"] <= 1.2, steer["ranges"]
    assert len({e["active"] for e in steer["limits"]}) == 1  # all wheels alike
    # heading along the path: the chassis turns too, and the wheels on the inside of the
    # turn steer the most (z_n = v + omega x d_n shortens their forward part); it binds from
    # the corner on (the heading's step of 90 degrees is caught up with after it)
    s = _binding(imoro, generate("polyline", waypoints=corner, speed=1.0, heading="tangent"))
    steer = _term(s, "steering_rate")
    assert steer["limits"][0]["wheel"] in inside
    assert 0.9 <= steer["ranges"][0]["from"] <= 1.05, steer["ranges"]
    # the straight part alone: the steering limit never binds
    straight = _binding(imoro, generate("polyline", waypoints=corner[:2], speed=1.0))
    assert _term(straight, "steering_rate")["active"] == 0


def test_the_table_agrees_with_the_rows(imoro: Model) -> None:
    """The active count of every evaluation is the count of rows within BINDING_USE of the
    limit, recomputed from the plan's own columns."""
    ref = generate("polyline", waypoints=[(0, 0), (1, 0), (1, 1)], speed=1.0)
    sim = simulate(imoro, resample(ref, imoro.tau), "rest")
    steer = _term(plan_summary(imoro, sim), "steering_rate")
    assert steer["share"] == steer["active"] / 200
    for e, n in zip(
        sorted(steer["limits"], key=lambda e: e["name"]),
        sorted(range(imoro.N), key=lambda n: f"steering_rate[{imoro.wheel_names[n]}]"),
        strict=True,
    ):
        rate = np.abs(sim.rates[1:, n])
        assert e["active"] == int(np.count_nonzero(rate >= BINDING_USE * imoro.steer_rate))
        assert sum(r["active"] for r in e["ranges"]) == e["active"]
    # any wheel: the union of the wheels' active periods
    union = np.any(np.abs(sim.rates[1:]) >= BINDING_USE * imoro.steer_rate, axis=1)
    assert steer["active"] == int(np.count_nonzero(union))


def test_relaxed_terms_scale_their_limits() -> None:
    model = imoro_variant(
        [
            {"type": "wheel_speed", "max": 2.0},
            {"type": "acceleration", "max": 30.0},
            {"type": "chassis_velocity", "linear": 1.5, "angular": 3.0},
            {"type": "velocity_direction", "wheel": "fl", "beta": [1.0, 0.0]},
        ]
    )
    rng = np.random.default_rng(3)
    nu = rng.normal(size=(50, 3))
    traj = Trajectory(nu, np.diff(nu, axis=0, prepend=0 * nu[:1]), nu, model.positions, 0.01)
    for term in model.constraints[:3]:
        loose = term.relaxed(1.1)
        assert loose is not None and type(loose) is type(term) and loose is not term
        for a, b in zip(term.evaluate(traj), loose.evaluate(traj), strict=True):
            assert b.name == a.name and b.limit == pytest.approx(1.1 * a.limit, rel=1e-15)
            assert np.array_equal(a.used, b.used)
    assert model.constraints[3].relaxed(1.1) is None  # a half-plane: no limit to scale
    steer = {"term": "steering_rate", "constraint": None}
    relaxed = relaxed_model(model, steer)
    assert isinstance(relaxed, Model) and relaxed.steer_rate == pytest.approx(1.1 * 5 * np.pi)
    assert isinstance(relaxed_model(model, {"term": "velocity_direction", "constraint": 3}), str)
    # steer_rate * tau may not reach pi/2
    fast = model.with_settings(steer_rate=0.95 * 0.5 * np.pi / model.tau)
    assert "pi/2" in str(relaxed_model(fast, steer))


def test_an_infeasible_period_names_the_limits() -> None:
    """A measured velocity above the wheel-speed limit that the acceleration limit cannot
    brake below in one period: holding it breaks wheel_speed, stopping breaks acceleration."""
    model = imoro_variant(
        [{"type": "wheel_speed", "max": 1.0}, {"type": "acceleration", "max": 2.0}]
    )
    planner = swmr.Planner(model, np.zeros(3))
    ref = np.zeros((model.K + 1, 3))
    ref[:, 0] = np.linspace(0.0, 1.5 * model.K * model.tau, model.K + 1)
    res = planner.step(np.zeros(3), ref, swmr.Measured(velocity=np.array([1.5, 0.0, 0.0])))
    parsed = Status.parse(res.status)
    assert res.status == "infeasible:stop:wheel_speed+acceleration"
    assert parsed.limits == ("wheel_speed", "acceleration") and parsed.failure is None
    assert not parsed.feasible_command


def test_infeasible_details_parse() -> None:
    s = Status.parse("infeasible:stop:keepout+acceleration/raised")
    assert s.outcome is swmr.Outcome.STOP and s.limits == ("keepout", "acceleration")
    assert s.failure == "raised"
    assert Status.parse("infeasible:stop:steering_rate").limits == ("steering_rate",)
    assert Status.parse("infeasible:stop:/bad_answer").limits == ()
    assert Status.parse("infeasible:stop:/bad_answer").failure == "bad_answer"
    assert Status.parse("warm:kept:infeasible").limits == ()  # only infeasible periods name any
    assert Status.parse("warm:solver_failed:raised").failure == "raised"
    assert Status.parse("warm:converged").failure is None


@pytest.fixture(scope="module")
def fast_line(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The paper's robot with wheels limited to 1 m/s, and a 1.5 m/s line."""
    root = tmp_path_factory.mktemp("fast")
    layout = root / "slow.toml"
    layout.write_text(LAYOUT.read_text().replace("max = 5.0", f"max = {SLOW_WHEELS}"))
    ref = root / "line.csv"
    ref.write_text(to_csv_text(generate("line", length=3.0, duration=2.0)))
    return layout, ref


def test_plan_prints_the_binding_limits_and_the_header_holds_them(
    fast_line: tuple[Path, Path], tmp_path: Path
) -> None:
    layout, ref = fast_line
    out = tmp_path / "plan.json"
    code, text = run_cli("plan", str(layout), "--ref", str(ref), "-o", str(out))
    assert code == 0, text
    flat = " ".join(text.split())
    m = re.search(
        r"wheel_speed binds at wheels fl, rl, fr, rr in (\d+) % of periods, "
        r"mostly (\d+\.\d\d)-(\d+\.\d\d) s",
        flat,
    )
    assert m, flat
    assert "relaxing" not in flat  # measured only with --explain
    header = json.loads(out.read_text())["header"]
    table = header["summary"]["binding"]
    assert table["periods"] == 200
    top = table["terms"][0]
    assert int(m.group(1)) == round(100 * top["limits"][0]["share"])
    assert [float(m.group(2)), float(m.group(3))] == pytest.approx(top["mostly"], abs=5e-3)
    assert {t["term"] for t in table["terms"]} == {"wheel_speed", "steering_rate"}
    assert all(t["relaxed"] is None for t in table["terms"])
    for t in table["terms"]:  # the full table: every term and wheel, binding or not
        assert {e["wheel"] for e in t["limits"]} == {"fl", "rl", "fr", "rr"}


def test_explain_measures_what_relaxing_buys(fast_line: tuple[Path, Path], tmp_path: Path) -> None:
    layout, ref = fast_line
    out = tmp_path / "plan.json"
    code, text = run_cli("plan", str(layout), "--ref", str(ref), "-o", str(out), "--explain")
    assert code == 0, text
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]  # no other file
    header = json.loads(out.read_text())["header"]
    top = header["summary"]["binding"]["terms"][0]
    r = top["relaxed"]
    assert r["relaxable"] and r["factor"] == 1.1
    # 10 % faster wheels follow a reference that is too fast for them more closely
    assert r["metric_21"] < header["summary"]["metric_21"] and r["metric_21_change"] < -0.05
    assert r["position_error_max"] < header["summary"]["position_error"]["max"]
    flat = " ".join(text.split())
    m = re.search(r"relaxing it 10 % lowers metric \(21\) by (\d+\.\d) %", flat)
    assert m and float(m.group(1)) == pytest.approx(-100 * r["metric_21_change"], abs=0.051)
    # the relaxed run is the same closed loop: the plan itself is the one without --explain
    plain = tmp_path / "plain.json"
    code, _ = run_cli("plan", str(layout), "--ref", str(ref), "-o", str(plain), "-q")
    a, b = json.loads(plain.read_text()), json.loads(out.read_text())
    timed = a["columns"].index("solve_ms")  # wall time: the one column that may differ
    assert [r[:timed] + r[timed + 1 :] for r in a["rows"]] == [
        r[:timed] + r[timed + 1 :] for r in b["rows"]
    ]
    code, text = run_cli("check", str(layout), str(out))
    assert code == 0, text
