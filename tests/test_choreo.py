"""Choreo .traj in and out, layouts from Choreo configs, ROS-shaped plans (no optional extras)."""

from __future__ import annotations

import ast
import json
import math
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swmr_cli.audit.checks import audit
from swmr_cli.closed_loop import simulate
from swmr_cli.errors import PlanError, ReferenceFileError
from swmr_cli.interop.choreo.robot import modules_by_position
from swmr_cli.interop.choreo.traj import read_traj, reference_samples, sample_at
from swmr_cli.interop.choreo.traj_plan import load_traj_plan
from swmr_cli.interop.choreo.traj_write import config_from_layout, traj_text
from swmr_cli.interop.ros import joint_names, ros_text, stamp
from swmr_cli.model.build import build_model
from swmr_cli.model.config import load_config, parse_config
from swmr_cli.references.samples import resample

from .conftest import LAYOUT, ROOT, run_cli

FIELDS = ("t", "x", "y", "heading", "vx", "vy", "omega", "ax", "ay", "alpha")


def traj_doc(rows: list[tuple[float, ...]], **trajectory: Any) -> dict[str, Any]:
    """A minimal Choreo .traj (schema 3) with swerve samples (t, x, y, heading, vx, vy, omega,
    ax, ay, alpha), written from the format alone."""
    samples = [
        {**dict(zip(FIELDS, r, strict=True)), "fx": [0.0] * 4, "fy": [0.0] * 4} for r in rows
    ]
    body = {
        "config": {
            "frontLeft": {"x": 0.3, "y": 0.25},
            "backLeft": {"x": -0.3, "y": 0.25},
            "mass": 60.0,
            "inertia": 5.0,
            "gearing": 6.0,
            "radius": 0.05,
            "vmax": 600.0,
            "tmax": 1.0,
            "cof": 1.2,
            "bumper": {"front": 0.4, "side": 0.4, "back": 0.4},
            "differentialTrackWidth": 0.5,
        },
        "sampleType": "Swerve",
        "waypoints": [rows[0][0], rows[-1][0]],
        "samples": samples,
        "splits": [0],
        "forcesAvailable": False,
        **trajectory,
    }
    return {
        "name": "hand",
        "version": 3,
        "snapshot": {"waypoints": [], "constraints": [], "targetDt": 0.05},
        "params": {"waypoints": [], "constraints": [], "targetDt": {"exp": "0.05 s", "val": 0.05}},
        "trajectory": body,
        "events": [],
    }


def write(path: Path, doc: dict[str, Any]) -> Path:
    path.write_text(json.dumps(doc))
    return path


def accelerating(a: float = 2.0, times: tuple[float, ...] = (0.0, 0.07, 0.2, 0.26, 0.5)) -> list:
    """Rows of a robot accelerating along field x at ``a`` from rest, uneven sample times."""
    return [(t, a * t * t / 2, 0.0, 0.0, a * t, 0.0, 0.0, a, 0.0, 0.0) for t in times]


def sideways(steps: int = 30, dt: float = 0.02, v: float = 0.5) -> list:
    """Rows of a robot at heading 0 standing, then driving along field +y at v from t = dt."""
    rows = [(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)]
    rows += [
        (k * dt, 0.0, v * (k - 1) * dt, 0.0, 0.0, v, 0.0, 0.0, 0.0, 0.0) for k in range(1, steps)
    ]
    return rows


# ------------------------------------------------------------------------- reading .traj


def test_reference_from_traj_follows_the_files_own_motion(tmp_path: Path) -> None:
    path = write(tmp_path / "acc.traj", traj_doc(accelerating()))
    ref = reference_samples(path, 0.01)
    t = ref[:, 0]
    assert t[0] == 0.0 and t[-1] == pytest.approx(0.5) and np.allclose(np.diff(t), 0.01)
    # x = a t^2 / 2 exactly: each sample's own acceleration carries it to the next
    np.testing.assert_allclose(ref[:, 1], t * t, atol=1e-12)
    assert np.all(ref[:, 2] == 0.0) and np.all(ref[:, 3] == 0.0)


def test_reference_heading_is_unwrapped(tmp_path: Path) -> None:
    w = 2.0
    times = np.arange(0.0, 3.01, 0.1)
    rows = [
        (t, 0.0, 0.0, math.remainder(w * t, 2 * math.pi), 0.0, 0.0, w, 0.0, 0.0, 0.0) for t in times
    ]
    ref = reference_samples(write(tmp_path / "spin.traj", traj_doc(rows)), 0.01)
    np.testing.assert_allclose(ref[:, 3], w * ref[:, 0], atol=1e-12)
    assert ref[-1, 3] == pytest.approx(6.0)  # past pi: the wrapped samples jump there


def test_plan_follows_a_traj_reference_and_the_plan_passes_check(tmp_path: Path) -> None:
    path = write(tmp_path / "acc.traj", traj_doc(accelerating(a=1.0)))
    out = tmp_path / "plan.csv"
    code, text = run_cli("plan", str(LAYOUT), "--ref", str(path), "-o", str(out), "--quiet")
    assert code == 0, text
    code, text = run_cli("check", str(LAYOUT), str(out))
    assert code == 0, text


def test_sample_at_uses_the_earlier_samples_acceleration_and_the_close_rule() -> None:
    rows = [
        (0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.0, 0.0),
        (1.0, 5.0, 0.0, 0.0, 3.0, 0.0, 0.0, -1.0, 0.0, 0.0),
        (1.0 + 1e-7, 7.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    ]
    from swmr_cli.interop.choreo.traj import ChoreoTrajectory

    traj = ChoreoTrajectory("x", np.array(rows), None, "mem")
    got = sample_at(traj, np.array([-1.0, 0.0, 0.5, 1.0, 1.0 + 5e-8, 2.0]))
    # before: sample 0; 0.5: 0 + 1*0.5 + 2*0.25/2; at t = 1 ChoreoLib moves from sample 0
    # (1 + 2 = 2 m, v = 3); within 1e-6 of each other the later sample; after: the last
    np.testing.assert_allclose(got[:, 1], [0.0, 0.0, 0.75, 2.0, 7.0, 7.0])
    np.testing.assert_allclose(got[:, 4], [1.0, 1.0, 2.0, 3.0, 0.0, 0.0])
    own = sample_at(traj, np.array([1.0, 1.0 + 2e-10]), own_samples=True)
    np.testing.assert_allclose(own[:, 1], [5.0, 5.0])


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        ({"version": 2}, "version is 2"),
        ({"version": "v2025.0.0"}, "version is 'v2025.0.0'"),
        ({"trajectory": {"sampleType": "Differential", "samples": []}}, "Differential"),
    ],
)
def test_other_versions_and_differential_are_refused(
    tmp_path: Path, change: dict[str, Any], needle: str
) -> None:
    doc = traj_doc(accelerating())
    doc.update(change)
    path = write(tmp_path / "bad.traj", doc)
    for args in (
        ("plan", str(LAYOUT), "--ref", str(path), "-o", str(tmp_path / "p.csv"), "--quiet"),
        ("check", str(LAYOUT), str(path)),
        ("init", str(tmp_path / "r.toml"), "--from-choreo", str(path), "--steer-rate", "20"),
    ):
        code, text = run_cli(*args)
        assert code == 2, text
        assert needle in text and str(path) in text
        assert len(text.strip().splitlines()) == 1 and "Traceback" not in text
    assert not (tmp_path / "p.csv").exists() and not (tmp_path / "r.toml").exists()


def test_malformed_samples_name_the_field(tmp_path: Path) -> None:
    doc = traj_doc(accelerating())
    doc["trajectory"]["samples"][2]["vx"] = None
    with pytest.raises(ReferenceFileError) as err:
        read_traj(write(tmp_path / "a.traj", doc))
    assert err.value.field == "trajectory.samples[2].vx"
    doc = traj_doc(accelerating())
    doc["trajectory"]["samples"][3]["t"] = 0.01
    with pytest.raises(PlanError) as perr:
        read_traj(write(tmp_path / "b.traj", doc), PlanError)
    assert perr.value.field == "trajectory.samples[3].t"


# ------------------------------------------------------------------------- auditing .traj


def test_check_takes_initial_angles_from_the_first_moving_sample(tmp_path: Path) -> None:
    path = write(tmp_path / "side.traj", traj_doc(sideways()))
    code, text = run_cli("check", str(LAYOUT), str(path))
    assert code == 0, text
    model = build_model(load_config(LAYOUT))
    plan = load_traj_plan(path, model)
    # every wheel of a robot sliding left points along +y (or -y) from the start
    for name in model.wheel_names:
        assert np.allclose(np.abs(plan.columns[f"{name}_angle"]), math.pi / 2)


def test_check_with_initial_angles_names_wheel_time_and_excess(tmp_path: Path) -> None:
    path = write(tmp_path / "side.traj", traj_doc(sideways()))
    code, text = run_cli("check", str(LAYOUT), str(path), "--initial-angles", "0,0,0,0", "--json")
    assert code == 1, text
    report = json.loads(text)
    bad = [c for c in report["checks"] if c["check"] == "steering_rate" and not c["ok"]]
    assert sorted(c["wheel"] for c in bad) == ["fl", "fr", "rl", "rr"]
    # the wheels turn pi/2 in the first period that moves (t = 0.01 .. 0.02 s at tau = 0.01)
    rate = (math.pi / 2) / 0.01
    assert all(c["worst"] == pytest.approx(rate) for c in bad)
    note = next(n for n in report["notes"] if n.startswith("fl: steers faster"))
    assert "in 1 of 58 periods" in note and "ending at t = 0.02 s" in note
    assert f"worst {rate:.6g} rad/s" in note


def test_initial_angles_must_match_the_wheels(tmp_path: Path) -> None:
    path = write(tmp_path / "side.traj", traj_doc(sideways()))
    code, text = run_cli("check", str(LAYOUT), str(path), "--initial-angles", "0,0")
    assert code == 2 and "--initial-angles" in text and "4" in text
    code, text = run_cli("check", str(LAYOUT), str(tmp_path / "x.csv"), "--initial-angles", "0")
    assert code == 2 and "--initial-angles" in text


def test_velocities_are_rotated_into_the_chassis_frame(tmp_path: Path) -> None:
    # heading pi/2, moving along field +y: the chassis moves forward, every wheel at angle 0
    rows = [
        (k * 0.02, 0.0, 0.4 * k * 0.02, math.pi / 2, 0.0, 0.4, 0.0, 0.0, 0.0, 0.0)
        for k in range(10)
    ]
    plan = load_traj_plan(
        write(tmp_path / "f.traj", traj_doc(rows)), build_model(load_config(LAYOUT))
    )
    np.testing.assert_allclose(plan.columns["vx"], 0.4, atol=1e-12)
    np.testing.assert_allclose(plan.columns["vy"], 0.0, atol=1e-12)
    np.testing.assert_allclose(plan.columns["fl_angle"], 0.0, atol=1e-12)


def test_foreign_poses_are_information_not_violations(tmp_path: Path) -> None:
    rows = accelerating()
    good = write(tmp_path / "good.traj", traj_doc(rows))
    rows[3] = (rows[3][0], rows[3][1] + 0.01, *rows[3][2:])  # x off its own motion by 1 cm
    bad = write(tmp_path / "bad.traj", traj_doc(rows))
    model = build_model(load_config(LAYOUT))
    for path, word in ((good, "rounding to 1e-05 allows"), (bad, "more than rounding")):
        report = audit(model, load_traj_plan(path, model))
        assert report.ok, report.failed
        assert not [c for c in report.checks if c.check == "pose"]
        assert any(word in n for n in report.notes), report.notes


# ------------------------------------------------------------------------- writing .traj


@pytest.fixture(scope="module")
def written(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """The paper scenario planned once, as a .traj and as a plan CSV (same run)."""
    d = tmp_path_factory.mktemp("traj")
    ref = ROOT / "examples" / "paper_bezier.csv"
    # the Euler plant: ChoreoLib's motion between samples is then the plan's, to rounding
    euler = ("--plant", "euler")
    code, text = run_cli(
        "plan", str(LAYOUT), "--ref", str(ref), "-o", str(d / "p.traj"), "-q", *euler
    )
    assert code == 0, text
    code, text = run_cli(
        "plan", str(LAYOUT), "--ref", str(ref), "-o", str(d / "p.csv"), "-q", *euler
    )
    assert code == 0, text
    return d / "p.traj", d / "p.csv"


def test_written_traj_has_the_schema_and_passes_check(written: tuple[Path, Path]) -> None:
    path, csv_path = written
    doc = json.loads(path.read_text())
    assert doc["version"] == 3 and doc["events"] == [] and doc["name"] == "p"
    tr = doc["trajectory"]
    assert tr["sampleType"] == "Swerve" and tr["splits"] == [0] and tr["forcesAvailable"] is False
    assert all(s["fx"] == [0.0] * 4 and s["fy"] == [0.0] * 4 for s in tr["samples"])
    assert tr["samples"][0]["t"] == 0.0
    assert all(-math.pi <= s["heading"] <= math.pi for s in tr["samples"])
    for p in (path, csv_path):
        code, text = run_cli("check", str(LAYOUT), str(p))
        assert code == 0, text


def test_written_traj_reproduces_the_plan(written: tuple[Path, Path]) -> None:
    from .conftest import read_plan

    path, csv_path = written
    plan = read_plan(csv_path)
    traj = read_traj(path)
    t = plan["t"] - plan["t"][0]
    poses = np.column_stack([plan["x"], plan["y"], plan["psi"]])
    # ChoreoLib's interpolation at the sample times lands on the plan's poses ...
    got = sample_at(traj, t)
    assert np.max(np.abs(got[:, 1:4] - poses)) < 1e-9
    # ... and between them on the plan's motion (eq. 19: nu^k held over the period)
    mid = t[:-1] + 0.37 * np.diff(t)
    between = sample_at(traj, mid)
    c, s = np.cos(poses[:-1, 2]), np.sin(poses[:-1, 2])
    h = mid - t[:-1]
    ex = poses[:-1, 0] + h * (c * plan["vx"][:-1] - s * plan["vy"][:-1])
    ey = poses[:-1, 1] + h * (s * plan["vx"][:-1] + c * plan["vy"][:-1])
    assert max(np.max(np.abs(between[:, 1] - ex)), np.max(np.abs(between[:, 2] - ey))) < 1e-9
    # the audit reader recovers the plan's chassis velocities and wheel angles
    model = build_model(load_config(LAYOUT))
    cols = load_traj_plan(path, model).columns
    for key in ("vx", "vy", "omega", "x", "y", "psi"):
        np.testing.assert_allclose(cols[key], plan[key], atol=1e-9)


def test_written_traj_as_a_reference(written: tuple[Path, Path], tmp_path: Path) -> None:
    from .conftest import read_plan

    path, csv_path = written
    out = tmp_path / "again.csv"
    code, text = run_cli("plan", str(LAYOUT), "--ref", str(path), "-o", str(out), "-q")
    assert code == 0, text
    code, text = run_cli("check", str(LAYOUT), str(out))
    assert code == 0, text
    # the reference read back is the first plan's executed path, pose for pose
    first, again = read_plan(csv_path), read_plan(out)
    for a, b in (("x", "ref_x"), ("y", "ref_y"), ("psi", "ref_psi")):
        np.testing.assert_allclose(again[b], first[a], atol=1e-9)


def test_modules_are_mapped_by_position_not_layout_order() -> None:
    model = build_model(load_config(LAYOUT))  # imoro: fl, rl, fr, rr
    assert modules_by_position(model.positions) == {"FL": 0, "FR": 2, "BL": 1, "BR": 3}
    cfg = config_from_layout(model.positions, 5.0, 0.05)
    assert cfg["frontLeft"] == {"x": 0.3275, "y": 0.1675}
    assert cfg["backLeft"] == {"x": -0.3275, "y": 0.1675}
    assert cfg["vmax"] / cfg["gearing"] * cfg["radius"] == pytest.approx(5.0)
    tri = build_model(load_config(ROOT / "layouts" / "tri.toml"))
    assert modules_by_position(tri.positions) is None
    cfg = config_from_layout(tri.positions, None, None)
    d = tri.positions
    assert cfg["frontLeft"]["x"] == pytest.approx(d[:, 0].max())
    assert cfg["backLeft"]["x"] == pytest.approx(d[:, 0].min())


def test_choreo_config_option_copies_the_robot(tmp_path: Path) -> None:
    chor = write(tmp_path / "robot.chor", chor_doc())
    ref = tmp_path / "line.csv"
    assert run_cli("ref", "line", "-o", str(ref), "--length", "0.2", "--duration", "0.3")[0] == 0
    out = tmp_path / "p.traj"
    code, text = run_cli(
        "plan", str(LAYOUT), "--ref", str(ref), "-o", str(out), "-q", "--choreo-config", str(chor)
    )
    assert code == 0, text
    cfg = json.loads(out.read_text())["trajectory"]["config"]
    assert cfg["frontLeft"] == {"x": 0.28, "y": 0.26} and cfg["vmax"] == 600.0
    assert cfg["mass"] == 55.0
    code, text = run_cli(
        "plan",
        str(LAYOUT),
        "--ref",
        str(ref),
        "-o",
        str(tmp_path / "p.csv"),
        "-q",
        "--choreo-config",
        str(chor),
    )
    assert code == 2 and "--choreo-config" in text


def test_traj_text_accelerations_carry_each_sample_to_the_next() -> None:
    rng = np.random.default_rng(3)
    t = 0.02 * np.arange(30)
    poses = np.cumsum(rng.normal(size=(30, 3)) * 0.01, axis=0)
    nu = rng.normal(size=(30, 3))
    doc = json.loads(traj_text("r", t, poses, nu, {}))
    s = doc["trajectory"]["samples"]
    for k in range(29):
        a, b = s[k], s[k + 1]
        h = b["t"] - a["t"]
        assert a["x"] + a["vx"] * h + a["ax"] * h * h / 2 == pytest.approx(b["x"], abs=1e-12)
        turned = a["heading"] + a["omega"] * h + a["alpha"] * h * h / 2 - b["heading"]
        assert abs(math.remainder(turned, 2 * math.pi)) < 1e-12
        psi = poses[k, 2]
        assert a["vx"] == pytest.approx(math.cos(psi) * nu[k, 0] - math.sin(psi) * nu[k, 1])


# ------------------------------------------------------------------------- init --from-choreo


def chor_doc(kind: str = "Swerve") -> dict[str, Any]:
    def ev(exp: str, val: float) -> dict[str, Any]:
        return {"exp": exp, "val": val}

    return {
        "name": "robot",
        "version": 1,
        "type": kind,
        "variables": {"expressions": {}, "poses": {}},
        "config": {
            "frontLeft": {"x": ev("28 cm", 0.28), "y": ev("26 cm", 0.26)},
            "backLeft": {"x": ev("-24 cm", -0.24), "y": ev("26 cm", 0.26)},
            "mass": ev("55 kg", 55.0),
            "inertia": ev("5 kg m ^ 2", 5.0),
            "gearing": ev("6", 6.0),
            "radius": ev("5 cm", 0.05),
            "vmax": ev("600 rad / s", 600.0),
            "cof": ev("1.2", 1.2),
            "tmax": ev("1 N * m", 1.0),
            "bumper": {
                "front": ev("0.4 m", 0.4),
                "side": ev("0.4 m", 0.4),
                "back": ev("0.4 m", 0.4),
            },
            "differentialTrackWidth": ev("0.5 m", 0.5),
        },
    }


def test_init_from_chor_builds_the_robot(tmp_path: Path) -> None:
    chor = write(tmp_path / "robot.chor", chor_doc())
    out = tmp_path / "bot.toml"
    code, text = run_cli("init", str(out), "--from-choreo", str(chor), "--steer-rate", "18")
    assert code == 0, text
    raw = out.read_text()
    doc = tomllib.loads(raw)
    wheels = {w["name"]: w["position"] for w in doc["robot"]["wheels"]}
    assert wheels == {
        "fl": [0.28, 0.26],
        "fr": [0.28, -0.26],
        "bl": [-0.24, 0.26],
        "br": [-0.24, -0.26],
    }
    assert doc["robot"]["wheel_radius"] == 0.05 and doc["limits"]["steer_rate"] == 18.0
    by_type = {c["type"]: c for c in doc["constraints"]}
    assert by_type["wheel_speed"]["max"] == pytest.approx(600.0 / 6.0 * 0.05)
    assert "acceleration" not in by_type
    forces = by_type["module_force"]
    assert (forces["mass"], forces["motor_torque"], forces["gearing"]) == (55.0, 1.0, 6.0)
    assert forces["cof"] == 1.2 and forces["moi"] == chor_doc()["config"]["inertia"]["val"]
    term = build_model(parse_config(doc, str(out))).constraints[1]
    assert term.max_force == pytest.approx(min(1.0 * 6.0 / 0.05, 1.2 * 55.0 * 9.8 / 4))
    for words in (
        "Choreo frontLeft (28 cm)",
        "frontLeft mirrored",
        "--steer-rate",
        "(600 rad / s)",
    ):
        assert words in raw
    build_model(parse_config(doc, str(out)))
    # the layout plans (a short line) and its plan passes check
    ref, plan = tmp_path / "l.csv", tmp_path / "l.csv.plan.csv"
    assert run_cli("ref", "line", "-o", str(ref), "--length", "0.2", "--duration", "0.3")[0] == 0
    assert run_cli("plan", str(out), "--ref", str(ref), "-o", str(plan), "-q")[0] == 0
    assert run_cli("check", str(out), str(plan))[0] == 0


def test_init_from_traj_reads_its_config(tmp_path: Path) -> None:
    traj = write(tmp_path / "t.traj", traj_doc(accelerating()))
    out = tmp_path / "t.toml"
    code, text = run_cli("init", str(out), "--from-choreo", str(traj), "--steer-rate", "25")
    assert code == 0, text
    doc = tomllib.loads(out.read_text())
    assert doc["robot"]["wheels"][0]["position"] == [0.3, 0.25]
    speed = next(c["max"] for c in doc["constraints"] if c["type"] == "wheel_speed")
    assert speed == pytest.approx(600.0 / 6.0 * 0.05)


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        ((), "--steer-rate"),
        (("--steer-rate", "200"), "--steer-rate"),  # 200 * 0.01 >= pi/2
    ],
)
def test_init_from_choreo_needs_a_usable_steer_rate(
    tmp_path: Path, args: tuple[str, ...], needle: str
) -> None:
    chor = write(tmp_path / "robot.chor", chor_doc())
    code, text = run_cli("init", str(tmp_path / "x.toml"), "--from-choreo", str(chor), *args)
    assert code == 2 and needle in text and len(text.strip().splitlines()) == 1
    assert not (tmp_path / "x.toml").exists()


def test_init_from_choreo_refuses_bad_configs(tmp_path: Path) -> None:
    diff = write(tmp_path / "d.chor", chor_doc("Differential"))
    code, text = run_cli(
        "init", str(tmp_path / "x.toml"), "--from-choreo", str(diff), "--steer-rate", "9"
    )
    assert code == 2 and "Differential" in text
    doc = chor_doc()
    doc["config"]["radius"] = {"exp": "0 m", "val": 0.0}
    bad = write(tmp_path / "r.chor", doc)
    code, text = run_cli(
        "init", str(tmp_path / "x.toml"), "--from-choreo", str(bad), "--steer-rate", "9"
    )
    assert code == 2 and "config.radius" in text and "positive" in text


# ------------------------------------------------------------------------- ROS


def test_stamp_splits_seconds() -> None:
    assert stamp(1.25) == {"sec": 1, "nanosec": 250_000_000}
    assert stamp(0.0) == {"sec": 0, "nanosec": 0}
    assert stamp(2.9999999999) == {"sec": 3, "nanosec": 0}


def test_ros_text_matches_the_simulation() -> None:
    model = build_model(load_config(LAYOUT))
    from swmr_cli.references.samples import paper_bezier

    sim = simulate(model, resample(paper_bezier(duration=0.5, samples=51), model.tau), "rest")
    r = 0.05
    doc = json.loads(ros_text(sim.t, sim.poses, sim.angles, sim.speeds, model.wheel_names, r))
    jt = doc["joint_trajectory"]
    N = model.N
    assert jt["joint_names"] == joint_names(model.wheel_names)
    assert jt["joint_names"][:2] == ["fl_steer", "rl_steer"] and jt["joint_names"][N] == "fl_drive"
    pos = np.array([p["positions"] for p in jt["points"]])
    vel = np.array([p["velocities"] for p in jt["points"]])
    assert pos.shape == (sim.t.size, 2 * N) and vel.shape == pos.shape
    np.testing.assert_array_equal(pos[:, :N], sim.angles)
    np.testing.assert_allclose(vel[:, N:], sim.speeds / r)
    # drive angle: each speed held over its period
    np.testing.assert_allclose(np.diff(pos[:, N:], axis=0), sim.speeds[:-1] / r * model.tau)
    np.testing.assert_allclose(vel[:-1, :N], np.diff(sim.angles, axis=0) / model.tau)
    assert all(
        p["time_from_start"] == stamp(t - sim.t[0])
        for p, t in zip(jt["points"], sim.t, strict=True)
    )
    poses = doc["path"]["poses"]
    assert len(poses) == sim.t.size
    q = poses[-1]["pose"]["orientation"]
    assert 2 * math.atan2(q["z"], q["w"]) == pytest.approx(
        math.remainder(sim.poses[-1, 2], 2 * math.pi)
    )


def test_ros_format_needs_wheel_radius(tmp_path: Path) -> None:
    ref = tmp_path / "l.csv"
    assert run_cli("ref", "line", "-o", str(ref), "--length", "0.2", "--duration", "0.3")[0] == 0
    out = tmp_path / "r.json"
    code, text = run_cli(
        "plan", str(LAYOUT), "--ref", str(ref), "-o", str(out), "--format", "ros", "-q"
    )
    assert code == 2 and "robot.wheel_radius" in text and str(LAYOUT) in text
    assert not out.exists()
    layout = tmp_path / "wr.toml"
    layout.write_text(
        LAYOUT.read_text().replace('name = "imoro"', 'name = "imoro"\nwheel_radius = 0.06')
    )
    code, text = run_cli(
        "plan", str(layout), "--ref", str(ref), "-o", str(out), "--format", "ros", "-q"
    )
    assert code == 0, text
    doc = json.loads(out.read_text())
    assert doc["wheel_radius"] == 0.06 and len(doc["joint_trajectory"]["joint_names"]) == 8
    code, text = run_cli(
        "plan", str(layout), "--ref", str(ref), "-o", str(tmp_path / "r.csv"), "--format", "ros"
    )
    assert code == 2 and "--format" in text and ".json" in text


def test_interop_imports_nothing_of_the_planner() -> None:
    forbidden = {"compile", "solve", "planner", "motion", "simulate", "strategies", "backends"}
    for path in (ROOT / "swmr_cli" / "interop").glob("*.py"):
        imported: set[str] = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                imported |= {f"{node.module}", *(f"{node.module}.{a.name}" for a in node.names)}
            elif isinstance(node, ast.Import):
                imported |= {a.name for a in node.names}
        assert not [m for m in imported if set(str(m).split(".")) & forbidden], (path, imported)
        if path.name == "choreo.py":
            assert "audit" in imported  # the .traj audit reader builds on the audit's rules
