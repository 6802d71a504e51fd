"""WPILib's swerve kinematics and ChoreoLib's parser as oracles (optional extra ``interop``)."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

wpimath_kinematics = pytest.importorskip(
    "wpimath.kinematics",
    reason="needs the interop extra (robotpy-wpimath): pip install -e '.[interop]'",
)
wpimath_geometry = pytest.importorskip(
    "wpimath.geometry",
    reason="needs the interop extra (robotpy-wpimath): pip install -e '.[interop]'",
)

from swmr_cli.closed_loop import Simulation, simulate  # noqa: E402
from swmr_cli.interop.choreo.traj import read_traj, sample_at  # noqa: E402
from swmr_cli.interop.choreo.traj_plan import load_traj_plan  # noqa: E402
from swmr_cli.interop.choreo.traj_write import config_from_layout, traj_text  # noqa: E402
from swmr_cli.model.build import Model, build_model  # noqa: E402
from swmr_cli.model.config import load_config, parse_config  # noqa: E402
from swmr_cli.references.generators import generate  # noqa: E402
from swmr_cli.references.samples import paper_bezier, resample  # noqa: E402

from .conftest import LAYOUT, ROOT, check_simulation  # noqa: E402

ChassisSpeeds = wpimath_kinematics.ChassisSpeeds
Translation2d = wpimath_geometry.Translation2d
Rotation2d = wpimath_geometry.Rotation2d
KINEMATICS = {
    2: wpimath_kinematics.SwerveDrive2Kinematics,
    3: wpimath_kinematics.SwerveDrive3Kinematics,
    4: wpimath_kinematics.SwerveDrive4Kinematics,
    6: wpimath_kinematics.SwerveDrive6Kinematics,
}


def two_wheels() -> Model:
    doc = {
        "robot": {
            "name": "duo",
            "wheels": [
                {"name": "front", "position": [0.3, 0.05]},
                {"name": "back", "position": [-0.3, -0.05]},
            ],
        },
        "limits": {"steer_rate": 12.0},
        "constraints": [{"type": "wheel_speed", "max": 3.0}],
    }
    return build_model(parse_config(doc, "two wheels"))


def layouts() -> dict[str, Model]:
    files = {name: ROOT / "layouts" / f"{name}.toml" for name in ("tri", "imoro", "rover6")}
    return {"duo": two_wheels(), **{k: build_model(load_config(p)) for k, p in files.items()}}


def references(tau: float) -> list[np.ndarray]:
    """The paper's curve (moving and spinning) and a there-and-back line (stops, reverses)."""
    back = generate("polyline", waypoints="0,0;0.3,0;0,0", speed=0.6, heading="fixed")
    return [resample(paper_bezier(), tau), resample(back, tau)]


@pytest.fixture(scope="module")
def plans(tmp_path_factory: pytest.TempPathFactory) -> list[tuple[str, Model, Simulation]]:
    out = []
    d = tmp_path_factory.mktemp("oracle")
    for name, model in layouts().items():
        for i, ref in enumerate(references(model.tau)):
            # the Euler plant: ChoreoLib's motion between samples is then the plan's
            sim = simulate(model.with_settings(plant="euler"), ref, "rest")
            check_simulation(model, sim, d / f"{name}{i}.csv")  # every plan here passes check
            out.append((name, model, sim))
    return out


def wrap(a: np.ndarray | float, period: float) -> np.ndarray:
    return np.asarray(np.mod(np.asarray(a) + period / 2, period) - period / 2)


def test_every_row_matches_wpilib_module_states(
    plans: list[tuple[str, Model, Simulation]],
) -> None:
    seen_n: set[int] = set()
    stopped_after_moving = 0
    for name, model, sim in plans:
        kin = KINEMATICS[model.N](*(Translation2d(float(x), float(y)) for x, y in model.positions))
        seen_n.add(model.N)
        moved = False
        for k in range(sim.t.size):
            vx, vy, om = (float(v) for v in sim.nu[k])
            states = kin.toSwerveModuleStates(ChassisSpeeds(vx, vy, om))
            speed = np.array([s.speed for s in states])
            angle = np.array([s.angle.radians() for s in states])
            np.testing.assert_allclose(
                np.abs(speed), np.abs(sim.speeds[k]), rtol=0, atol=1e-9, err_msg=f"{name} k={k}"
            )
            if vx == vy == om == 0.0:
                # both hold the angles of the last motion (WPILib: its last module headings)
                assert np.all(np.abs(wrap(sim.angles[k] - angle, math.pi)) < 1e-9), (name, k)
                stopped_after_moving += moved
                continue
            moved = True
            for n in range(model.N):
                if abs(speed[n]) < 1e-7:  # no direction to compare
                    continue
                # the same heading modulo pi, the signed speed flipping with it
                assert abs(wrap(sim.angles[k, n] - angle[n], math.pi)) < 1e-9, (name, k, n)
                ours = sim.speeds[k, n] * np.array(
                    [math.cos(sim.angles[k, n]), math.sin(sim.angles[k, n])]
                )
                theirs = speed[n] * np.array([math.cos(angle[n]), math.sin(angle[n])])
                np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9)
    assert seen_n == {2, 3, 4, 6}
    assert stopped_after_moving > 0  # the there-and-back runs stop between the legs


def test_field_frame_velocities_convert_like_wpilib(
    plans: list[tuple[str, Model, Simulation]],
) -> None:
    name, model, sim = next(p for p in plans if p[0] == "imoro")
    cfg = config_from_layout(model.positions, 5.0, 0.05)
    samples = json.loads(traj_text(name, sim.t, sim.poses, sim.nu, cfg))["trajectory"]["samples"]
    for k, s in enumerate(samples):
        robot = ChassisSpeeds.fromFieldRelativeSpeeds(
            s["vx"], s["vy"], s["omega"], Rotation2d(s["heading"])
        )
        np.testing.assert_allclose([robot.vx, robot.vy, robot.omega], sim.nu[k], rtol=0, atol=1e-9)


def test_traj_audit_reader_converts_like_wpilib(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.02, 0.07, 20)])
    rows = []
    for ti in t:
        h = 0.8 * ti + 2.9  # crosses pi: Choreo writes it wrapped
        rows.append(
            {
                "t": ti,
                "x": ti,
                "y": 0.5 * ti,
                "heading": math.remainder(h, 2 * math.pi),
                "vx": 1.0 + 0.1 * math.sin(ti),
                "vy": 0.5,
                "omega": 0.8,
                "ax": 0.0,
                "ay": 0.0,
                "alpha": 0.0,
                "fx": [0.0] * 4,
                "fy": [0.0] * 4,
            }
        )
    doc = {
        "name": "wp",
        "version": 3,
        "snapshot": {},
        "params": {},
        "events": [],
        "trajectory": {"sampleType": "Swerve", "samples": rows, "splits": [0], "waypoints": []},
    }
    path = tmp_path / "wp.traj"
    path.write_text(json.dumps(doc))
    model = build_model(load_config(LAYOUT))
    cols = load_traj_plan(path, model).columns
    state = sample_at(read_traj(path), cols["t"], own_samples=True)
    for k in range(cols["t"].size):
        robot = ChassisSpeeds.fromFieldRelativeSpeeds(
            float(state[k, 4]),
            float(state[k, 5]),
            float(state[k, 6]),
            Rotation2d(float(state[k, 3])),
        )
        assert [cols["vx"][k], cols["vy"][k], cols["omega"][k]] == pytest.approx(
            [robot.vx, robot.vy, robot.omega], abs=1e-12
        )


# ------------------------------------------------------------------------- ChoreoLib


@pytest.fixture(scope="module")
def choreo():  # type: ignore[no-untyped-def]
    return pytest.importorskip(
        "choreo",
        reason="needs the interop extra (sleipnirgroup-choreolib): pip install -e '.[interop]'",
    )


def test_choreolib_loads_and_follows_the_written_plan(
    choreo,
    plans: list[tuple[str, Model, Simulation]],  # type: ignore[no-untyped-def]
) -> None:
    for name, model, sim in plans[:4]:  # duo and tri, both references
        text = traj_text(
            name, sim.t, sim.poses, sim.nu, config_from_layout(model.positions, None, None)
        )
        traj = choreo.load_swerve_trajectory_string(text)
        t = sim.t - sim.t[0]
        assert traj.get_total_time() == pytest.approx(t[-1])
        for k in np.linspace(0, t.size - 1, 15).astype(int):
            s = traj.sample_at(float(t[k]))
            assert math.hypot(s.x - sim.poses[k, 0], s.y - sim.poses[k, 1]) < 1e-4, (name, k)
            assert abs(math.remainder(s.heading - sim.poses[k, 2], 2 * math.pi)) < 1e-4
            if k + 1 < t.size:
                # between samples: the plan's motion (nu^k held over the period, eq. 19)
                h = 0.5 * (t[k + 1] - t[k])
                s = traj.sample_at(float(t[k] + h))
                c, sn = math.cos(sim.poses[k, 2]), math.sin(sim.poses[k, 2])
                x = sim.poses[k, 0] + h * (c * sim.nu[k, 0] - sn * sim.nu[k, 1])
                y = sim.poses[k, 1] + h * (sn * sim.nu[k, 0] + c * sim.nu[k, 1])
                assert math.hypot(s.x - x, s.y - y) < 1e-3
                robot = ChassisSpeeds.fromFieldRelativeSpeeds(
                    s.vx, s.vy, s.omega, Rotation2d(sim.poses[k, 2])
                )
                assert [robot.vx, robot.vy, robot.omega] == pytest.approx(list(sim.nu[k]), abs=1e-9)
        # its mirroring reads four module forces
        assert len(traj.samples[1].mirror_x().fx) == 4


def test_our_sample_at_is_choreolibs(choreo, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    rng = np.random.default_rng(11)
    t = np.cumsum(np.r_[0.0, rng.uniform(0.01, 0.1, 25)])
    t = np.r_[t, t[-1] + 1e-5, t[-1] + 2e-5, t[-1] + 2e-5 + 5e-7]  # Choreo's close final samples
    vals = rng.normal(size=(t.size, 9))
    rows = [
        {
            "t": float(ti),
            **dict(
                zip(
                    ("x", "y", "heading", "vx", "vy", "omega", "ax", "ay", "alpha"),
                    map(float, v),
                    strict=True,
                )
            ),
            "fx": [0.0] * 4,
            "fy": [0.0] * 4,
        }
        for ti, v in zip(t, vals, strict=True)
    ]
    doc = {
        "name": "r",
        "version": 3,
        "snapshot": {},
        "params": {},
        "events": [],
        "trajectory": {"sampleType": "Swerve", "samples": rows, "splits": [0], "waypoints": []},
    }
    text = json.dumps(doc)
    path = tmp_path / "r.traj"
    path.write_text(text)
    theirs = choreo.load_swerve_trajectory_string(text)
    times = np.r_[-0.1, t, rng.uniform(t[0], t[-1], 300), t[-1] + 0.5, t[-1] - 1e-5 + 1e-7]
    ours = sample_at(read_traj(path), times)
    for i, ti in enumerate(times):
        s = theirs.sample_at(float(ti))
        got = ours[i]
        assert [got[1], got[2], got[4], got[5], got[6]] == pytest.approx(
            [s.x, s.y, s.vx, s.vy, s.omega], abs=1e-12
        )
        assert abs(math.remainder(got[3] - s.heading, 2 * math.pi)) < 1e-12


def test_choreolib_loads_the_file_swmr_plan_writes(choreo, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    from .conftest import read_plan, run_cli

    ref = ROOT / "examples" / "paper_bezier.csv"
    for out in (tmp_path / "p.traj", tmp_path / "p.csv"):
        code, text = run_cli("plan", str(LAYOUT), "--ref", str(ref), "-o", str(out), "-q")
        assert code == 0, text
    plan = read_plan(tmp_path / "p.csv")
    traj = choreo.load_swerve_trajectory_string((tmp_path / "p.traj").read_text())
    t = plan["t"] - plan["t"][0]
    assert len(traj.samples) == t.size and traj.name == "p"
    for k in (1, 17, 50, 83, t.size - 1):
        s = traj.sample_at(float(t[k]))
        assert math.hypot(s.x - plan["x"][k], s.y - plan["y"][k]) < 1e-4
        assert abs(math.remainder(s.heading - plan["psi"][k], 2 * math.pi)) < 1e-4
        if k + 1 < t.size:
            s = traj.sample_at(float(t[k] + 0.25 * (t[k + 1] - t[k])))
            x = plan["x"][k] + 0.25 * (plan["x"][k + 1] - plan["x"][k])
            y = plan["y"][k] + 0.25 * (plan["y"][k + 1] - plan["y"][k])
            assert math.hypot(s.x - x, s.y - y) < 1e-3
