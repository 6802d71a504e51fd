"""PathPlanner paths and robots through the real PathPlannerLib (robotpy-pathplannerlib, extra
``interop``), on PathPlanner's own example project (tests/data/pathplanner, see SOURCE.md)."""

from __future__ import annotations

import json
import math
import os
import shutil
import sys
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swmr_cli.errors import ConfigError, ReferenceFileError
from swmr_cli.interop.pathplanner.path import read_path
from swmr_cli.interop.pathplanner.settings import read_settings
from swmr_cli.model.build import build_model
from swmr_cli.model.config import load_config
from swmr_cli.references.samples import load_samples

from .conftest import LAYOUT, run_cli

DATA = Path(__file__).resolve().parent / "data" / "pathplanner"
PROJECT = DATA / "deploy" / "pathplanner"
SETTINGS = PROJECT / "settings.json"
PICKUP, SCORE = PROJECT / "paths" / "Pickup.path", PROJECT / "paths" / "Score.path"
INSTALL = "pip install 'swmr[interop]'"

#: Whether this swmr has the force model (issue 20, sections 1-2).


@pytest.fixture
def lib() -> Any:
    return pytest.importorskip(
        "pathplannerlib.path", reason="PathPlannerLib is in the interop extra (swmr[interop])"
    )


def library_samples(monkeypatch: pytest.MonkeyPatch, name: str, tau: float) -> np.ndarray:
    """PathPlannerLib's own ideal trajectory of the example project's path ``name``, loaded
    by the library from the example's deploy tree, sampled at k * tau by its ``sample``:
    rows (t, x, y, heading in (-pi, pi], vx, vy, omega)."""
    import pathplannerlib.config as ppconfig
    import pathplannerlib.path as pppath

    for module in (pppath, ppconfig):
        monkeypatch.setattr(module, "getDeployDirectory", lambda: str(DATA / "deploy"))
    pppath.PathPlannerPath.clearPathCache()
    config = ppconfig.RobotConfig.fromGUISettings()
    trajectory = pppath.PathPlannerPath.fromPathFile(name).getIdealTrajectory(config)
    pppath.PathPlannerPath.clearPathCache()
    rows = []
    k = 0
    while k * tau <= trajectory.getTotalTimeSeconds():
        s = trajectory.sample(k * tau)
        v = s.fieldSpeeds
        rows.append(
            (k * tau, s.pose.X(), s.pose.Y(), s.pose.rotation().radians(), v.vx, v.vy, v.omega)
        )
        k += 1
    return np.array(rows)


def one_line_error(code: int, text: str, *needles: str) -> None:
    assert code == 2, text
    assert len(text.strip().splitlines()) == 1 and "Traceback" not in text, text
    for needle in needles:
        assert needle in text, text


def init_layout(
    tmp_path: Path, steer_rate: float = 100.0, settings: Path = SETTINGS, name: str = "robot"
) -> Path:
    out = tmp_path / f"{name}.toml"
    code, text = run_cli(
        "init", str(out), "--from-pathplanner", str(settings), "--steer-rate", str(steer_rate)
    )
    assert code == 0, text
    return out


def generous(tmp_path: Path, steer_rate: float = 100.0, name: str = "generous") -> Path:
    """The example robot's layout with a steering rate of ``steer_rate`` and a force cap of
    twice the friction limit (PathPlannerLib corners up to friction, its "Score" trajectory
    needs 168 % of the motor force cap)."""
    text = init_layout(tmp_path, steer_rate, name=f"{name}-init").read_text()
    head, _ = text.split('[[constraints]]\ntype = "module_force"')
    robot = read_settings(SETTINGS)
    head += f'[[constraints]]\ntype = "module_force"\nmass = {robot.mass!r}\n'
    head += f"moi = {robot.moi!r}\nmax_force = {2 * robot.grip_force!r}\n"
    path = tmp_path / f"{name}.toml"
    path.write_text(head)
    return path


# ---------------------------------------------------------------------- the reference


@pytest.mark.parametrize("name", ["Pickup", "Score"])
@pytest.mark.parametrize("tau", [0.01, 0.02])
def test_the_reference_is_the_librarys_own_trajectory(
    lib: Any, monkeypatch: pytest.MonkeyPatch, name: str, tau: float
) -> None:
    ref = load_samples(PROJECT / "paths" / f"{name}.path", tau)  # settings: the project's
    own = library_samples(monkeypatch, name, tau)
    assert ref.shape == (own.shape[0], 4)
    np.testing.assert_array_equal(ref[:, 0:3], own[:, 0:3])
    # the same heading, unwrapped: a whole number of turns apart, and continuous
    turns = (ref[:, 3] - own[:, 3]) / (2 * math.pi)
    np.testing.assert_allclose(turns, np.round(turns), rtol=0, atol=1e-12)
    assert np.max(np.abs(np.diff(ref[:, 3]))) < 1.0


def test_two_paths_in_one_process_are_each_their_own(lib: Any) -> None:
    # the library caches paths by name, and swmr gives every copy the same name
    first, second, again = (load_samples(p, 0.01) for p in (PICKUP, SCORE, PICKUP))
    assert first.shape != second.shape
    np.testing.assert_array_equal(first, again)
    # Score's reference ends within a period (at under 1 m/s) of its last waypoint
    assert second[-1, 1:3] == pytest.approx(read_path(SCORE).waypoints[-1], abs=0.01)


def test_a_path_anywhere_leaves_cwd_folders_and_library_alone(
    lib: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import pathplannerlib.config as ppconfig
    import pathplannerlib.path as pppath

    routes, robot = tmp_path / "my routes", tmp_path / "robot"
    routes.mkdir()
    robot.mkdir()
    shutil.copy(SCORE, routes / "to the speaker.path")
    shutil.copy(SETTINGS, robot / "settings.json")
    lookups = (pppath.getDeployDirectory, ppconfig.getDeployDirectory)
    cwd = os.getcwd()
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    ref = load_samples(
        routes / "to the speaker.path", 0.01, pathplanner_settings=robot / "settings.json"
    )
    assert os.getcwd() == cwd
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before
    assert (pppath.getDeployDirectory, ppconfig.getDeployDirectory) == lookups
    np.testing.assert_array_equal(ref[:, 0:3], library_samples(monkeypatch, "Score", 0.01)[:, 0:3])


def test_without_settings_beside_the_paths_folder_the_option_is_named(tmp_path: Path) -> None:
    shutil.copy(SCORE, tmp_path / "Score.path")
    with pytest.raises(ReferenceFileError, match="--pathplanner-settings"):
        load_samples(tmp_path / "Score.path", 0.01)


# ------------------------------------------------------------------ degrees and radians


def test_pathplanners_degrees_are_radians_in_swmr(lib: Any) -> None:
    doc = json.loads(SCORE.read_text())
    goal = doc["goalEndState"]["rotation"]
    assert 90 < goal < 180  # degrees, as PathPlanner writes them
    path = read_path(SCORE)
    assert path.goal_rotation == pytest.approx(math.radians(goal), rel=1e-15)
    c = doc["globalConstraints"]
    assert path.constraints.max_angular_velocity == pytest.approx(
        math.radians(c["maxAngularVelocity"]), rel=1e-15
    )
    assert path.constraints.max_angular_acceleration == pytest.approx(
        math.radians(c["maxAngularAcceleration"]), rel=1e-15
    )
    ref = load_samples(SCORE, 0.01)
    # the reference turns to the goal rotation in radians (its last sample is within one
    # period of the end, where the robot is at rest)
    assert ref[0, 3] == pytest.approx(math.radians(doc["idealStartingState"]["rotation"]))
    assert ref[-1, 3] == pytest.approx(math.radians(goal), abs=1e-3)


def test_a_rotation_target_in_degrees_is_read_in_radians(tmp_path: Path) -> None:
    doc = json.loads(PICKUP.read_text())
    doc["rotationTargets"] = [{"waypointRelativePos": 0.5, "rotationDegrees": -45.0}]
    path = tmp_path / "t.path"
    path.write_text(json.dumps(doc))
    assert read_path(path).rotation_targets == ((0.5, pytest.approx(-math.pi / 4)),)


# ---------------------------------------------------------------------------- init


def test_init_takes_the_robot_and_pathplannerlibs_motor_model(lib: Any, tmp_path: Path) -> None:
    from pathplannerlib.config import RobotConfig
    from wpimath.system.plant import DCMotor

    settings = json.loads(SETTINGS.read_text())
    out = init_layout(tmp_path, 25.0)
    text = out.read_text()
    doc = tomllib.loads(text)
    wheels = {w["name"]: w["position"] for w in doc["robot"]["wheels"]}
    assert list(wheels) == ["fl", "fr", "bl", "br"]
    for name, pos in wheels.items():
        assert pos == [settings[f"{name}ModuleX"], settings[f"{name}ModuleY"]]
    assert doc["robot"]["wheel_radius"] == settings["driveWheelRadius"]
    assert doc["limits"]["steer_rate"] == 25.0
    (speed,) = [c for c in doc["constraints"] if c["type"] == "wheel_speed"]
    assert speed["max"] == settings["maxDriveSpeed"]
    (force,) = [c for c in doc["constraints"] if c["type"] == "module_force"]
    assert force["mass"] == settings["robotMass"] and force["moi"] == settings["robotMOI"]
    assert force["gearing"] == settings["driveGearing"] and force["cof"] == settings["wheelCOF"]
    assert settings["driveMotorType"] == "krakenX60"
    kraken = DCMotor.krakenX60(1)
    limit = settings["driveCurrentLimit"]
    assert limit < kraken.stallCurrent  # so the limit, not the stall, sets the torque
    assert force["motor_torque"] == pytest.approx(kraken.Kt * limit, rel=1e-12)
    # the torque PathPlannerLib's own RobotConfig has at the wheel at the current limit
    monkey = pytest.MonkeyPatch()
    try:
        import pathplannerlib.config as ppconfig

        monkey.setattr(ppconfig, "getDeployDirectory", lambda: str(DATA / "deploy"))
        config = RobotConfig.fromGUISettings()
    finally:
        monkey.undo()
    wheel_torque = config.moduleConfig.driveMotor.torque(config.moduleConfig.driveCurrentLimit)
    assert force["motor_torque"] * force["gearing"] == pytest.approx(wheel_torque, rel=1e-12)
    grip = settings["wheelCOF"] * settings["robotMass"] * 9.8 / 4
    assert config.wheelFrictionForce == pytest.approx(grip, rel=1e-12)
    # the comments say which formula and which motor data
    assert "motor_torque * gearing / wheel_radius" in text and "DCMotor.krakenX60(1)" in text
    assert f"{kraken.Kt * limit * force['gearing'] / settings['driveWheelRadius']:.6g} N" in text
    assert f"{grip:.6g} N" in text


def test_init_above_the_stall_current_takes_the_stall_torque(lib: Any, tmp_path: Path) -> None:
    from wpimath.system.plant import DCMotor

    settings = json.loads(SETTINGS.read_text())
    settings.update(driveMotorType="NEO", driveCurrentLimit=500.0)
    path = tmp_path / "settings.json"
    path.write_text(json.dumps(settings))
    doc = tomllib.loads(init_layout(tmp_path, settings=path).read_text())
    (force,) = [c for c in doc["constraints"] if c["type"] == "module_force"]
    assert force["motor_torque"] == pytest.approx(DCMotor.NEO(1).stallTorque, rel=1e-12)


def test_the_written_layout_loads(lib: Any, tmp_path: Path) -> None:
    model = build_model(load_config(init_layout(tmp_path, 25.0)))
    assert model.wheel_names == ("fl", "fr", "bl", "br")


# --------------------------------------------------------------------- plan and check


def test_check_audits_pathplanners_trajectory(lib: Any, tmp_path: Path) -> None:
    layout = generous(tmp_path)
    code, text = run_cli("check", str(layout), str(SCORE), "--plain")
    assert code == 0, text
    assert "ideal trajectory" in text and "(540 deg/s)" in text
    assert "information only" in text  # the pose check
    # wheels at 0 rad would have to turn to the path's direction in the first period
    code, text = run_cli("check", str(layout), str(SCORE), "--initial-angles", "0,0,0,0")
    assert code == 1 and "from --initial-angles" in text, text
    assert "first in the period ending at t = 0.01 s" in text
    # the same trajectory at a steering rate it cannot keep: the steering rate fails
    slow = generous(tmp_path, 0.5, "slow")
    code, text = run_cli("check", str(slow), str(SCORE), "--plain")
    assert code == 1, text
    assert "steering_rate" in text and "steers faster than 0.5 rad/s" in text


def test_plan_follows_a_path_and_its_plan_passes_check(lib: Any, tmp_path: Path) -> None:
    layout = generous(tmp_path)
    plan = tmp_path / "score.csv"
    code, text = run_cli("plan", str(layout), "--ref", str(SCORE), "-o", str(plan), "-q")
    assert code == 0, text
    code, text = run_cli("check", str(layout), str(plan))
    assert code == 0, text


# ------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("command", ["plan", "check", "init"])
def test_without_the_extra_every_entry_names_the_install(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, command: str
) -> None:
    monkeypatch.setitem(sys.modules, "pathplannerlib", None)  # import fails as if not installed
    args = {
        "plan": ("plan", str(LAYOUT), "--ref", str(SCORE), "-o", str(tmp_path / "p.csv")),
        "check": ("check", str(LAYOUT), str(SCORE)),
        "init": (
            "init",
            str(tmp_path / "r.toml"),
            "--from-pathplanner",
            str(SETTINGS),
            "--steer-rate",
            "20",
        ),
    }[command]
    one_line_error(*run_cli(*args), INSTALL)
    assert list(tmp_path.iterdir()) == []


def _broken(tmp_path: Path, source: Path, change: Any) -> Path:
    doc = json.loads(source.read_text())
    change(doc)
    folder = tmp_path / "deploy" / "pathplanner"
    (folder / "paths").mkdir(parents=True)
    shutil.copy(SETTINGS, folder / "settings.json")
    out = folder / ("settings.json" if source == SETTINGS else "paths/Score.path")
    out.write_text(json.dumps(doc))
    return out


SETTINGS_FAULTS = [
    (lambda d: d.update(robotMass="heavy"), "robotMass", "finite number"),
    (lambda d: d.pop("robotMOI"), "robotMOI", "missing"),
    (lambda d: d.update(driveWheelRadius=-0.05), "driveWheelRadius", "positive"),
    (lambda d: d.update(driveMotorType="turbo"), "driveMotorType", "krakenX60"),
    (lambda d: d.update(holonomicMode=False), "holonomicMode", "swerve"),
    (lambda d: d.update(brModuleX=0.273, brModuleY=0.273), "brModuleX", "fl"),
]

PATH_FAULTS = [
    (lambda d: d.update(version="2024.0"), "version", "2025"),
    (lambda d: d["waypoints"][1]["anchor"].pop("x"), "waypoints[1].anchor.x", "missing"),
    (lambda d: d.update(waypoints=d["waypoints"][:1]), "waypoints", "at least 2"),
    (lambda d: d["goalEndState"].update(rotation=None), "goalEndState.rotation", "number"),
    (lambda d: d.update(idealStartingState=None), "idealStartingState", "starting state"),
    (
        lambda d: d["globalConstraints"].update(maxAngularVelocity=float("nan")),
        "globalConstraints.maxAngularVelocity",
        "finite",
    ),
    (lambda d: d["pointTowardsZones"][0].pop("fieldPosition"), "pointTowardsZones[0]", "object"),
]


@pytest.mark.parametrize(("change", "field", "needle"), SETTINGS_FAULTS)
def test_a_malformed_settings_json_is_one_line(
    tmp_path: Path, change: Any, field: str, needle: str
) -> None:
    settings = _broken(tmp_path, SETTINGS, change)
    path = settings.parent / "paths" / "Score.path"
    shutil.copy(SCORE, path)
    for args in (
        ("plan", str(LAYOUT), "--ref", str(path), "-o", str(tmp_path / "p.csv")),
        ("check", str(LAYOUT), str(path)),
        (
            "init",
            str(tmp_path / "r.toml"),
            "--from-pathplanner",
            str(settings),
            "--steer-rate",
            "9",
        ),
    ):
        one_line_error(*run_cli(*args), str(settings), field, needle)
    assert not (tmp_path / "p.csv").exists() and not (tmp_path / "r.toml").exists()
    with pytest.raises(ConfigError) as e:
        read_settings(settings)
    assert (e.value.source, e.value.field) == (str(settings), field)


@pytest.mark.parametrize(("change", "field", "needle"), PATH_FAULTS)
def test_a_malformed_path_is_one_line(tmp_path: Path, change: Any, field: str, needle: str) -> None:
    path = _broken(tmp_path, SCORE, change)
    for args in (
        ("plan", str(LAYOUT), "--ref", str(path), "-o", str(tmp_path / "p.csv")),
        ("check", str(LAYOUT), str(path)),
    ):
        one_line_error(*run_cli(*args), str(path), field, needle)
    assert not (tmp_path / "p.csv").exists()


def test_the_settings_option_is_for_paths_only(tmp_path: Path) -> None:
    from .conftest import REF

    code, text = run_cli(
        "plan",
        str(LAYOUT),
        "--ref",
        str(REF),
        "-o",
        str(tmp_path / "p.csv"),
        "--pathplanner-settings",
        str(SETTINGS),
    )
    one_line_error(code, text, "--pathplanner-settings", ".path")


def test_outputs_never_replace_the_robots_settings(tmp_path: Path) -> None:
    settings = _broken(tmp_path, SETTINGS, lambda d: None)
    path = settings.parent / "paths" / "Score.path"
    shutil.copy(SCORE, path)
    before = settings.read_bytes()
    code, text = run_cli("plan", str(LAYOUT), "--ref", str(path), "-o", str(settings))
    one_line_error(code, text, "--output", "PathPlanner settings")
    code, text = run_cli(
        "init", str(settings), "--from-pathplanner", str(settings), "--steer-rate", "9", "--force"
    )
    one_line_error(code, text, "--from-pathplanner")
    assert settings.read_bytes() == before
