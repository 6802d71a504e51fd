"""Reference generators: known answers, heading profiles, sampling, option errors and CSV."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swmr_cli.errors import SwmrError
from swmr_cli.references import samples as reference
from swmr_cli.references.generators import (
    GENERATORS,
    circle,
    generate,
    lemniscate,
    line,
    paper_bezier,
    polyline,
    to_csv_text,
)
from swmr_cli.references.profiles import _tangent

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "paper_bezier.csv"


def wrap(a: np.ndarray) -> np.ndarray:
    """Angle to (-pi, pi]."""
    return np.asarray(np.angle(np.exp(1j * a)))


def fd_direction(ref: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Direction of travel from central differences of the positions, at the interior samples."""
    d = ref[2:, 1:3] - ref[:-2, 1:3]
    return np.arctan2(d[:, 1], d[:, 0]), ref[1:-1, 3]


# ----------------------------------------------------------------------------- sampling


@pytest.mark.parametrize("name", sorted(GENERATORS))
def test_every_generator_is_a_valid_reference(name: str) -> None:
    r = generate(name)
    assert r.ndim == 2 and r.shape[1] == 4 and r.shape[0] >= 2
    assert r.dtype == np.float64
    assert np.all(np.isfinite(r))
    assert r[0, 0] == 0.0
    assert np.all(np.diff(r[:, 0]) > 0)
    assert np.allclose(r[0, 1:3], [0.0, 0.0])  # every generator starts at the origin


@pytest.mark.parametrize(
    ("name", "options", "duration"),
    [
        ("line", {}, 2.0),
        ("circle", {}, 8.0),
        ("lemniscate", {}, 16.0),
        ("line", {"duration": 3.0, "dt": 0.05}, 3.0),
        ("circle", {"duration": 1.0, "dt": 0.1}, 1.0),
        ("paper-bezier", {"duration": 2.0, "dt": 0.02}, 2.0),
    ],
)
def test_samples_on_the_dt_grid(name: str, options: dict[str, Any], duration: float) -> None:
    dt = options.get("dt", 0.01)
    r = generate(name, **options)
    n = round(duration / dt)
    assert r.shape[0] == n + 1
    assert np.allclose(r[:, 0], dt * np.arange(n + 1), atol=1e-12)
    assert r[-1, 0] == duration


def test_duration_not_a_multiple_of_dt_ends_exactly_with_a_short_last_interval() -> None:
    r = line(duration=1.005, dt=0.01)
    t = r[:, 0]
    assert t[-1] == 1.005
    assert np.allclose(t[:-1], 0.01 * np.arange(t.size - 1))
    assert 0 < t[-1] - t[-2] < 0.01
    assert np.allclose(r[-1, 1:3], [1.0, 0.0])
    # 3 * 0.1 != 0.3 in floating point: still 4 samples, the last exactly at the duration
    assert line(duration=0.3, dt=0.1)[:, 0].tolist() == [0.0, 0.1, 0.2, 0.3]
    # dt longer than the duration still gives both ends
    assert line(duration=0.5, dt=2.0)[:, 0].tolist() == [0.0, 0.5]


# ----------------------------------------------------------------------------- known answers


def test_line_end_point_and_constant_speed() -> None:
    a, L, T = 2.5, 3.0, 1.5
    r = line(length=L, heading_angle=a, duration=T, dt=0.01)
    assert np.allclose(r[-1, 1:3], [L * math.cos(a), L * math.sin(a)], atol=1e-12)
    step = np.hypot(*np.diff(r[:, 1:3], axis=0).T) / np.diff(r[:, 0])
    assert np.allclose(step, L / T)
    # all samples lie on the ray from the origin along heading_angle
    cross = r[:, 1] * math.sin(a) - r[:, 2] * math.cos(a)
    assert np.allclose(cross, 0.0, atol=1e-12)
    assert np.all(r[:, 3] == 0.0)  # default heading is fixed at 0


def test_circle_radius_centre_direction_and_closing() -> None:
    R = 0.7
    r = circle(radius=R, duration=2.0, dt=0.01)
    dist = np.hypot(r[:, 1], r[:, 2] - R)
    assert np.allclose(dist, R, atol=1e-12)
    assert np.allclose(r[-1, 1:3], r[0, 1:3], atol=1e-12)  # closes after one turn
    # counter-clockwise: the first step goes +x with y rising (centre on the left)
    assert r[1, 1] > 0 and r[1, 2] > 0
    ang = np.unwrap(np.arctan2(r[:, 2] - R, r[:, 1]))
    assert np.all(np.diff(ang) > 0)
    speed = np.hypot(*np.diff(r[:, 1:3], axis=0).T) / np.diff(r[:, 0])
    assert np.allclose(speed, speed[0], rtol=1e-9)


def test_circle_half_turn_ends_opposite_the_start() -> None:
    r = circle(radius=0.5, turns=0.5, duration=1.0)
    assert np.allclose(r[-1, 1:3], [0.0, 1.0], atol=1e-12)


def test_lemniscate_is_gerono_through_the_origin_and_closed() -> None:
    a = 1.3
    r = lemniscate(size=a, duration=4.0, dt=0.01)
    x, y = r[:, 1], r[:, 2]
    assert np.allclose(x**4, a**2 * (x**2 - y**2), atol=1e-12)  # Gerono: x^4 = a^2 (x^2 - y^2)
    mid = r.shape[0] // 2
    assert r[mid, 0] == pytest.approx(2.0)
    for k in (0, mid, -1):
        assert np.allclose(r[k, 1:3], [0.0, 0.0], atol=1e-12)
    assert np.allclose(r[-1, 1:], r[0, 1:], atol=1e-9)  # closed, heading included
    assert np.max(np.abs(x)) == pytest.approx(a, rel=1e-4)
    assert np.max(np.abs(y)) == pytest.approx(a / 2, rel=1e-4)
    assert np.min(x) < 0 < np.max(x)  # a figure eight: both lobes


def test_polyline_visits_waypoints_on_the_grid_and_has_constant_speed() -> None:
    wp = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (-1.0, 1.0)]
    v, dt = 0.5, 0.01
    r = polyline(waypoints=wp, speed=v, dt=dt)
    # segment lengths 1, 1, 2 at 0.5 m/s: the corners are at t = 2 s and 4 s, on the grid
    assert r[-1, 0] == pytest.approx(8.0)
    for k, p in zip((0, 200, 400, r.shape[0] - 1), wp, strict=True):
        assert np.allclose(r[k, 1:3], p, atol=1e-12)
    step = np.hypot(*np.diff(r[:, 1:3], axis=0).T) / np.diff(r[:, 0])
    assert np.allclose(step, v)
    assert r[-1, 1:3].tolist() == [-1.0, 1.0]  # exactly


def test_polyline_off_grid_waypoints_and_short_last_interval() -> None:
    wp = np.array([(0.0, 0.0), (0.33, 0.1), (0.5, -0.4), (0.12, -0.41)])
    v, dt = 0.3, 0.05
    r = polyline(waypoints=wp, speed=v, dt=dt)
    length = float(np.sum(np.hypot(*np.diff(wp, axis=0).T)))
    assert r[-1, 0] == pytest.approx(length / v, rel=1e-12)
    assert np.all(np.diff(r[:, 0]) > 0) and np.diff(r[:, 0])[-1] <= dt + 1e-12
    assert np.allclose(r[:-1, 0], dt * np.arange(r.shape[0] - 1))
    assert r[-1, 1:3].tolist() == wp[-1].tolist()
    for p in wp:  # every waypoint is passed within half a step of travel
        assert np.min(np.hypot(*(r[:, 1:3] - p).T)) <= v * dt / 2 + 1e-12
    # samples lie on the polyline: each one is on some segment
    for q in r[:, 1:3]:
        a, b = wp[:-1], wp[1:]
        u = np.clip(np.sum((q - a) * (b - a), axis=1) / np.sum((b - a) ** 2, axis=1), 0, 1)
        assert np.min(np.hypot(*(a + u[:, None] * (b - a) - q).T)) < 1e-12


def test_polyline_accepts_cli_strings() -> None:
    from_str = generate("polyline", waypoints="0,0; 1,0;1,1", speed="0.5", dt="0.01")
    from_list = polyline(waypoints=[(0, 0), (1, 0), (1, 1)], speed=0.5, dt=0.01)
    assert np.array_equal(from_str, from_list)


# ----------------------------------------------------------------------------- headings


@pytest.mark.parametrize(
    "ref",
    [
        circle(radius=0.4, duration=2.0),
        lemniscate(size=1.0, duration=4.0),
        paper_bezier(heading="tangent", samples=1001),
        line(heading_angle=-2.0, heading="tangent"),
    ],
    ids=["circle", "lemniscate", "paper-bezier", "line"],
)
def test_tangent_heading_is_the_direction_of_travel(ref: np.ndarray) -> None:
    direction, psi = fd_direction(ref)
    assert np.max(np.abs(wrap(psi - direction))) < 1e-3
    assert np.max(np.abs(np.diff(ref[:, 3]))) < 0.1  # continuous: no 2*pi jumps


def test_tangent_of_polyline_is_the_segment_direction() -> None:
    wp = [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (-1.0, 1.0)]
    r = polyline(waypoints=wp, speed=0.5, dt=0.01)
    assert np.allclose(r[:200, 3], 0.0)
    assert np.allclose(r[200:400, 3], math.pi / 2)
    assert np.allclose(r[400:, 3], math.pi)


def test_tangent_is_unwrapped_over_two_turns() -> None:
    r = circle(radius=0.5, duration=4.0, turns=2.0)
    psi = r[:, 3]
    assert psi[0] == pytest.approx(0.0)
    assert psi[-1] - psi[0] == pytest.approx(4 * math.pi, abs=1e-9)
    assert np.all(np.diff(psi) > 0)
    assert np.max(np.diff(psi)) < 0.1
    # it equals the polar angle of the position about the centre (start at 0, rising)
    phi = np.unwrap(np.arctan2(r[:, 1], 0.5 - r[:, 2]))
    assert np.allclose(psi, phi, atol=1e-9)


def test_tangent_keeps_the_previous_heading_where_stationary() -> None:
    vel = np.array([[0.0, 0.0], [0.0, 1.0], [0.0, 0.0], [-1.0, 0.0], [0.0, 0.0], [0.0, -1.0]])
    psi = _tangent(vel)
    half = math.pi / 2
    assert np.allclose(psi, [half, half, half, 2 * half, 2 * half, 3 * half])
    assert np.all(_tangent(np.zeros((3, 2))) == 0.0)


def test_spinning_heading_slope_and_offset() -> None:
    r = line(heading="spinning", spin_rate=1.25, heading_value=0.3, duration=2.0)
    slope = np.diff(r[:, 3]) / np.diff(r[:, 0])
    assert np.allclose(slope, 1.25)
    assert r[0, 3] == pytest.approx(0.3)
    default = circle(heading="spinning")
    assert np.allclose(np.diff(default[:, 3]) / np.diff(default[:, 0]), math.pi / 2)
    assert default[0, 3] == 0.0


# moving-icr's heading is its motion (it turns at omega about the ICR): no heading profile
@pytest.mark.parametrize("name", sorted(set(GENERATORS) - {"moving-icr"}))
def test_fixed_heading_is_constant(name: str) -> None:
    r = generate(name, heading="fixed", heading_value=-1.2)
    assert np.all(r[:, 3] == -1.2)
    assert np.all(generate(name, heading="fixed")[:, 3] == 0.0)


def test_headings_do_not_move_the_path() -> None:
    base = circle(radius=0.3)
    for h in ("fixed", "spinning"):
        assert np.array_equal(circle(radius=0.3, heading=h)[:, :3], base[:, :3])


# ----------------------------------------------------------------------------- paper Bezier


def test_paper_bezier_default_is_the_paper_reference() -> None:
    assert np.array_equal(generate("paper-bezier"), reference.paper_bezier())
    assert np.array_equal(
        paper_bezier(duration=2.0, samples=51, turns=2.0),
        reference.paper_bezier(duration=2.0, samples=51, turns=2.0),
    )
    # dt is an alternative to samples
    assert np.array_equal(paper_bezier(dt=0.02), reference.paper_bezier(samples=51))


def test_paper_bezier_other_headings_keep_the_path() -> None:
    base = reference.paper_bezier()
    for h in ("fixed", "tangent", "spinning"):
        r = paper_bezier(heading=h)
        assert np.array_equal(r[:, :3], base[:, :3])
    assert not np.allclose(paper_bezier(heading="tangent")[:, 3], base[:, 3])


def test_to_csv_text_reproduces_the_shipped_example() -> None:
    text = to_csv_text(generate("paper-bezier"))
    assert text == EXAMPLE.read_text(encoding="utf-8")


def test_to_csv_text_format() -> None:
    text = to_csv_text(np.array([[0.0, 1.0, -2.5, 1 / 3], [0.5, 1e-10, 2.0, -0.0]]))
    lines = text.split("\n")
    assert lines[0] == "t,x,y,psi"
    assert lines[1] == "0.000000000,1.000000000,-2.500000000,0.333333333"
    assert len(lines) == 4 and lines[-1] == ""  # newline-terminated
    with pytest.raises(SwmrError):
        to_csv_text(np.zeros((3, 3)))


# ----------------------------------------------------------------------------- errors


def test_unknown_generator_names_the_known_ones() -> None:
    with pytest.raises(SwmrError) as info:
        generate("spiral")
    assert info.value.field == "NAME"
    for name in ("paper-bezier", "line", "circle", "lemniscate", "polyline"):
        assert name in info.value.message


def test_unknown_option_is_named() -> None:
    with pytest.raises(SwmrError) as info:
        generate("circle", radus=1.0)
    assert info.value.field == "radus"
    assert "radius" in info.value.message  # lists the known options


BAD = [
    ("line", {"length": 0.0}, "length"),
    ("line", {"length": -1.0}, "length"),
    ("line", {"duration": 0.0}, "duration"),
    ("line", {"dt": -0.01}, "dt"),
    ("line", {"dt": 0.0}, "dt"),
    ("line", {"dt": float("nan")}, "dt"),
    ("line", {"heading_angle": float("inf")}, "heading_angle"),
    ("line", {"length": "abc"}, "length"),
    ("line", {"length": True}, "length"),
    ("line", {"dt": 1e-9, "duration": 100.0}, "dt"),
    ("circle", {"radius": 0.0}, "radius"),
    ("circle", {"radius": float("inf")}, "radius"),
    ("circle", {"turns": 0.0}, "turns"),
    ("circle", {"heading": "sideways"}, "heading"),
    ("circle", {"heading": "paper"}, "heading"),
    ("circle", {"heading_value": 1.0}, "heading_value"),  # unused by the tangent heading
    ("circle", {"spin_rate": 1.0}, "spin_rate"),  # unused unless spinning
    ("circle", {"heading": "spinning", "spin_rate": float("nan")}, "spin_rate"),
    ("line", {"heading_value": float("nan")}, "heading_value"),
    ("lemniscate", {"size": -1.0}, "size"),
    ("lemniscate", {"duration": -4.0}, "duration"),
    ("polyline", {"waypoints": [(0.0, 0.0)]}, "waypoints"),
    ("polyline", {"waypoints": []}, "waypoints"),
    ("polyline", {"waypoints": [(0, 0), (1, 0), (1, 0), (2, 0)]}, "waypoints"),
    ("polyline", {"waypoints": [(0, 0), (float("nan"), 1.0)]}, "waypoints"),
    ("polyline", {"waypoints": [(0, 0, 0), (1, 1, 1)]}, "waypoints"),
    ("polyline", {"waypoints": "0,0;x,1"}, "waypoints"),
    ("polyline", {"speed": 0.0}, "speed"),
    ("polyline", {"speed": -0.5}, "speed"),
    ("paper-bezier", {"samples": 1}, "samples"),
    ("paper-bezier", {"samples": 10.5}, "samples"),
    ("paper-bezier", {"dt": 0.03}, "dt"),  # 1 s is not a multiple of 0.03 s
    ("paper-bezier", {"dt": 0.01, "samples": 101}, "dt"),
    ("paper-bezier", {"duration": 0.0}, "duration"),
    ("paper-bezier", {"heading": "fixed", "turns": 2.0}, "turns"),
    ("paper-bezier", {"spin_rate": 1.0}, "spin_rate"),
    ("paper-bezier", {"heading": "wobbly"}, "heading"),
]


@pytest.mark.parametrize(("name", "options", "field"), BAD)
def test_bad_options_name_the_field(name: str, options: dict[str, Any], field: str) -> None:
    with pytest.raises(SwmrError) as info:
        generate(name, **options)
    assert info.value.field == field
    assert info.value.message  # says what to do


def test_repeated_waypoint_message_says_which() -> None:
    with pytest.raises(SwmrError, match="1 and 2"):
        polyline(waypoints=[(0, 0), (1, 0), (1, 0)])


def test_old_sweep_name_still_writes_moving_icr_with_a_note(tmp_path: Path) -> None:
    """``swmr ref sweep`` (the name before ``swmr sweep`` became the parameter sweep) writes
    what ``moving-icr`` writes, and says so in one note on stderr only."""
    from typer.testing import CliRunner

    from swmr_cli.cli import app

    old, new = tmp_path / "old.csv", tmp_path / "new.csv"
    runner = CliRunner()
    res_old = runner.invoke(app, ["ref", "sweep", "-o", str(old)])
    res_new = runner.invoke(app, ["ref", "moving-icr", "-o", str(new)])
    assert res_old.exit_code == 0 and res_new.exit_code == 0, res_old.output
    assert old.read_bytes() == new.read_bytes()
    notes = [ln for ln in res_old.stderr.splitlines() if ln.startswith("note:")]
    assert len(notes) == 1 and "moving-icr" in notes[0]
    assert "note:" not in res_new.stderr and "note:" not in res_old.stdout
