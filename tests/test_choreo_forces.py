"""Choreo's own v3 test trajectories (tests/data/choreo, see SOURCE.md) under module_force.

The layouts are made from each file's own config by ``swmr init --from-choreo``. The force test
of ``swmr check`` runs at the file's samples with its own ax, ay, alpha; the torque balance
below is computed here, from the file's config and samples alone.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from .conftest import ROOT, run_cli

DATA = ROOT / "tests" / "data" / "choreo"
SWERVE = DATA / "swerve.traj"  # test-jsons/trajectory/3/swerve.traj: no forcesAvailable key
CHOREOLIB = DATA / "swerve_test.traj"  # ChoreoLib's own test file: forcesAvailable false

#: The stated tolerance: Choreo's solver tolerance and its 1e-5 rounding of samples.
TOLERANCE = "1e-3"


def layout(tmp_path: Path, traj: Path, steer_rate: float) -> Path:
    out = tmp_path / f"{traj.stem}-{steer_rate:g}.toml"
    code, text = run_cli(
        "init", str(out), "--from-choreo", str(traj), "--steer-rate", str(steer_rate)
    )
    assert code == 0, text
    return out


def test_choreos_trajectory_passes_check_under_its_own_config(tmp_path: Path) -> None:
    lay = layout(tmp_path, SWERVE, 100.0)
    assert 'type = "module_force"' in lay.read_text()
    code, text = run_cli(
        "check", str(lay), str(SWERVE), "--tolerance", TOLERANCE, "--plain", "--all"
    )
    assert code == 0, text
    assert "module_force tested at the file's 55 samples with its own ax, ay, alpha" in text
    assert "a ready proof where within the cap" in text
    # Choreo's solver holds the force limit at its samples, up to its tolerance
    rows = [ln for ln in text.splitlines() if ln.startswith("module_force")]
    use = max(float(ln.split("%")[0].split()[-1]) for ln in rows)
    assert 99.0 < use <= 100.0 + 1e-3 * 100
    # without the tolerance the wheel speed's 4.91258 against 4.91055 m/s shows
    code, text = run_cli("check", str(lay), str(SWERVE))
    assert code == 1 and "wheel_speed" in text.splitlines()[0], text


def test_at_ten_rad_per_second_the_steering_rate_fails_not_a_force(tmp_path: Path) -> None:
    lay = layout(tmp_path, SWERVE, 10.0)
    code, text = run_cli("check", str(lay), str(SWERVE), "--tolerance", TOLERANCE)
    assert code == 1, text
    first = text.splitlines()[0]
    assert "steering_rate" in first and "module_force" not in first, first


def test_choreolibs_file_meets_the_force_limit_at_its_samples(tmp_path: Path) -> None:
    """ChoreoLib's own test file: the forces hold at its samples (and balance); between its
    sparse samples ChoreoLib's interpolation (x + v t + a t^2 / 2 with the earlier sample's
    a, which this file stores for the interval ending at a sample) overshoots the wheel speed,
    which check reports: the file's samples themselves stay under it."""
    lay = layout(tmp_path, CHOREOLIB, 100.0)
    code, text = run_cli(
        "check", str(lay), str(CHOREOLIB), "--tolerance", TOLERANCE, "--plain", "--all"
    )
    forces = [ln for ln in text.splitlines() if ln.startswith("module_force")]
    assert len(forces) == 4 and all(ln.split()[3] == "0" for ln in forces), text
    assert "a ready proof where within the cap" in text
    assert code == 1 and "wheel_speed" in text.splitlines()[0]
    samples = json.loads(CHOREOLIB.read_text())["trajectory"]["samples"]
    assert max(np.hypot(s["vx"], s["vy"]) for s in samples) < 4.9106  # the file's own limit


def translations(config: dict[str, Any]) -> np.ndarray:
    """Choreo's module translations, FL, BL, BR, FR (its own order)."""
    fl, bl = config["frontLeft"], config["backLeft"]
    return np.array(
        [[fl["x"], fl["y"]], [bl["x"], bl["y"]], [bl["x"], -bl["y"]], [fl["x"], -fl["y"]]]
    )


@pytest.mark.parametrize("path", [SWERVE, CHOREOLIB], ids=["swerve", "choreolib"])
def test_fx_fy_are_field_frame_forces_in_fl_bl_br_fr_order(path: Path) -> None:
    """The torque balance sum_i (R r_i) x F_i = I alpha holds in Choreo's module order and
    misses in the FL, FR, BL, BR order ChoreoLib documents."""
    tr = json.loads(path.read_text())["trajectory"]
    cfg = tr["config"]
    r = translations(cfg)
    mass, inertia = cfg["mass"], cfg["inertia"]

    def worst(order: list[int]) -> tuple[float, float]:
        force = torque = 0.0
        for s in tr["samples"]:
            fx, fy = np.array(s["fx"])[order], np.array(s["fy"])[order]
            c, sn = np.cos(s["heading"]), np.sin(s["heading"])
            rx, ry = c * r[:, 0] - sn * r[:, 1], sn * r[:, 0] + c * r[:, 1]
            force = max(force, abs(fx.sum() - mass * s["ax"]), abs(fy.sum() - mass * s["ay"]))
            torque = max(torque, abs(np.sum(rx * fy - ry * fx) - inertia * s["alpha"]))
        return force, torque

    force, torque = worst([0, 1, 2, 3])
    assert force < 1e-2 and torque < 1e-2, (force, torque)
    # read as FL, FR, BL, BR (the file's second entry taken as FR, ...): the torque misses
    _, wrong = worst([0, 3, 1, 2])
    assert wrong > 100 * max(torque, 1e-6), wrong
