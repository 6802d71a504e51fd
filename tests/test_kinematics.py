"""Known-answer and geometric tests of ``swmr_cli.kinematics`` (eq. 2-4, 11-12 of the paper).

Frames: chassis x forward, y left; angles counter-clockwise from +x.  Every expected value below
is derived by hand from the definitions (H_n = [[1, 0, -d_y], [0, 1, d_x]], z_n = H_n nu), never
copied from a run of the library.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from swmr_cli.kinematics import (
    STOP_SPEED,
    angle_track,
    characteristic_matrices,
    next_angles,
    signed_speeds,
    steer_rotations,
    wheel_velocities,
    wrap_half_pi,
)


def rot(theta: float) -> np.ndarray:
    """Counter-clockwise rotation by theta (own implementation, independent of the library)."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def unit(theta: float) -> np.ndarray:
    return np.array([math.cos(theta), math.sin(theta)])


# --------------------------------------------------------------------------------------------
# H_n and z_n = H_n nu
# --------------------------------------------------------------------------------------------


def test_characteristic_matrices_known_answer():
    positions = np.array([[0.3, 0.2], [-0.1, 0.5], [0.0, -0.4]])
    H = characteristic_matrices(positions)
    expected = np.array(
        [
            [[1.0, 0.0, -0.2], [0.0, 1.0, 0.3]],
            [[1.0, 0.0, -0.5], [0.0, 1.0, -0.1]],
            [[1.0, 0.0, 0.4], [0.0, 1.0, 0.0]],
        ]
    )
    assert H.shape == (3, 2, 3)
    np.testing.assert_array_equal(H, expected)


def test_characteristic_matrices_accepts_lists():
    H = characteristic_matrices([[1.5, -2.0], [0.25, 0.75]])
    np.testing.assert_array_equal(H[0], [[1.0, 0.0, 2.0], [0.0, 1.0, 1.5]])
    np.testing.assert_array_equal(H[1], [[1.0, 0.0, -0.75], [0.0, 1.0, 0.25]])


def test_pure_rotation_about_centre():
    """omega about the centre moves wheel n with omega x d_n = omega * (-d_y, d_x)."""
    positions = np.array([[0.3275, 0.1675], [-0.3275, 0.1675], [0.5, -0.2], [-0.1, -0.6]])
    omega = 2.5
    z = wheel_velocities(np.array([0.0, 0.0, omega]), positions)
    expected = omega * np.column_stack([-positions[:, 1], positions[:, 0]])
    assert z.shape == (4, 2)
    np.testing.assert_allclose(z, expected, rtol=0, atol=1e-15)
    # Each wheel moves perpendicular to its lever arm with speed |omega| * |d_n|.
    np.testing.assert_allclose(np.sum(z * positions, axis=1), 0.0, atol=1e-15)
    np.testing.assert_allclose(
        np.hypot(z[:, 0], z[:, 1]), abs(omega) * np.hypot(*positions.T), rtol=1e-15
    )


def test_specific_wheel_velocity_values():
    # Front-left wheel at (0.3, 0.2), nu = (1, 0, 2): z = (1 - 2*0.2, 0 + 2*0.3) = (0.6, 0.6).
    z = wheel_velocities(np.array([1.0, 0.0, 2.0]), np.array([[0.3, 0.2], [-0.3, -0.2]]))
    np.testing.assert_allclose(z[0], [0.6, 0.6], atol=1e-15)
    # Rear-right wheel at (-0.3, -0.2): z = (1 + 0.4, 0 - 0.6) = (1.4, -0.6).
    np.testing.assert_allclose(z[1], [1.4, -0.6], atol=1e-15)


def test_pure_translation_moves_every_wheel_alike():
    positions = np.array([[0.4, 0.1], [-0.2, 0.7], [0.0, -0.3]])
    z = wheel_velocities(np.array([0.7, -1.3, 0.0]), positions)
    np.testing.assert_array_equal(z, np.tile([0.7, -1.3], (3, 1)))


def test_wheel_velocities_match_H_and_broadcast():
    rng = np.random.default_rng(1)
    positions = rng.uniform(-0.8, 0.8, size=(5, 2))
    nu = rng.normal(size=(4, 7, 3))  # arbitrary leading axes
    z = wheel_velocities(nu, positions)
    assert z.shape == (4, 7, 5, 2)
    H = characteristic_matrices(positions)
    np.testing.assert_allclose(z, np.einsum("nij,abj->abni", H, nu), atol=1e-14)
    # Linear in nu.
    a, b = rng.normal(size=3), rng.normal(size=3)
    np.testing.assert_allclose(
        wheel_velocities(2.0 * a - 3.0 * b, positions),
        2.0 * wheel_velocities(a, positions) - 3.0 * wheel_velocities(b, positions),
        atol=1e-14,
    )


def test_instantaneous_centre_of_rotation_wheel_is_still():
    """A wheel sitting on the ICR has zero velocity (rotation about that wheel)."""
    positions = np.array([[0.3, 0.2], [-0.3, 0.2], [0.3, -0.2]])
    omega = 1.7
    p = positions[0]
    # Rotation about p: v = omega x (0 - p) = omega * (p_y, -p_x).
    nu = np.array([omega * p[1], -omega * p[0], omega])
    z = wheel_velocities(nu, positions)
    np.testing.assert_allclose(z[0], 0.0, atol=1e-15)
    # The others move with omega x (d_n - p).
    for n in (1, 2):
        r = positions[n] - p
        np.testing.assert_allclose(z[n], omega * np.array([-r[1], r[0]]), atol=1e-15)


# --------------------------------------------------------------------------------------------
# Angles: continuity, stop, backward roll
# --------------------------------------------------------------------------------------------


def test_wrap_half_pi_range_and_congruence():
    x = np.linspace(-20.0, 20.0, 4001)
    w = wrap_half_pi(x)
    assert np.all(w >= -np.pi / 2) and np.all(w < np.pi / 2)
    k = (x - w) / np.pi
    np.testing.assert_allclose(k, np.round(k), atol=1e-9)


def test_heading_sweeping_through_pi_is_continuous():
    """A wheel whose heading sweeps 3pi/4 -> 5pi/4 (through +-pi) must not jump by 2pi."""
    theta = np.linspace(3 * np.pi / 4, 5 * np.pi / 4, 201)  # atan2 wraps at pi in here
    z = np.stack([np.cos(theta), np.sin(theta)], axis=-1)[:, None, :]  # (T, 1, 2)
    angles = angle_track(z, np.array([3 * np.pi / 4]))[:, 0]
    step = theta[1] - theta[0]
    np.testing.assert_allclose(np.diff(angles), step, atol=1e-12)
    np.testing.assert_allclose(angles, theta, atol=1e-12)
    # Rolling forward the whole time: signed speed +1.
    speeds = signed_speeds(z[:, 0, :], angles)
    np.testing.assert_allclose(speeds, 1.0, atol=1e-12)


def test_heading_sweeping_clockwise_through_minus_pi():
    theta = np.linspace(-3 * np.pi / 4, -5 * np.pi / 4, 151)
    z = np.stack([np.cos(theta), np.sin(theta)], axis=-1)[:, None, :]
    angles = angle_track(z, np.array([-3 * np.pi / 4]))[:, 0]
    np.testing.assert_allclose(angles, theta, atol=1e-12)


def test_several_full_turns_accumulate():
    """Three full counter-clockwise turns in 5-degree steps give an angle rising by 6*pi."""
    theta = np.deg2rad(np.arange(0.0, 3 * 360.0 + 1e-9, 5.0))
    z = 0.8 * np.stack([np.cos(theta), np.sin(theta)], axis=-1)[:, None, :]
    angles = angle_track(z, np.array([0.0]))[:, 0]
    assert np.max(np.abs(np.diff(angles))) <= np.deg2rad(5.0) + 1e-12
    assert angles[-1] - angles[0] == pytest.approx(6 * np.pi, abs=1e-9)


def test_angle_track_equals_repeated_next_angles():
    rng = np.random.default_rng(7)
    z = rng.normal(size=(20, 4, 2))
    z[5, 2] = 0.0  # a stop in the middle
    initial = rng.uniform(-3, 3, size=4)
    track = angle_track(z, initial)
    prev = initial.copy()
    for k in range(z.shape[0]):
        prev = next_angles(prev, z[k])
        np.testing.assert_array_equal(track[k], prev)


def test_stopped_wheel_keeps_its_angle():
    prev = np.array([0.7, -2.9, 4.0, 0.1])
    z = np.array(
        [
            [0.0, 0.0],  # stopped
            [STOP_SPEED, 0.0],  # exactly at the threshold: still stopped
            [0.0, -0.5 * STOP_SPEED],  # below the threshold
            [0.0, 1.0],  # moving: heading pi/2, which is within pi/2 of 0.1
        ]
    )
    out = next_angles(prev, z)
    assert out[0] == prev[0]
    assert out[1] == prev[1]
    assert out[2] == prev[2]
    assert out[3] == pytest.approx(np.pi / 2, abs=1e-15)


def test_slightly_above_stop_speed_moves():
    prev = np.array([0.3])
    z = np.array([[0.0, 2.0 * STOP_SPEED]])
    out = next_angles(prev, z)
    assert out[0] == pytest.approx(np.pi / 2, abs=1e-12)


def test_hold_then_resume_through_stop():
    """Stop for a few samples: the angle is held, then continues from the held value."""
    z = np.array([[1.0, 0.1], [0.0, 0.0], [0.0, 0.0], [1.0, 0.2]])[:, None, :]
    angles = angle_track(z, np.array([0.0]))[:, 0]
    assert angles[1] == angles[0] == angles[2]
    assert angles[0] == pytest.approx(math.atan2(0.1, 1.0), abs=1e-15)
    assert angles[3] == pytest.approx(math.atan2(0.2, 1.0), abs=1e-15)


def test_backward_roll_keeps_heading_and_gives_negative_speed():
    """Velocity reversing (heading + pi) must roll backward, not steer by 180 degrees."""
    prev = np.array([0.1])
    z = np.array([[-1.0, -0.05]])  # heading pi + atan(0.05), i.e. nearly opposite to 0.1
    out = next_angles(prev, z)
    expected = math.atan2(0.05, 1.0)  # the heading modulo pi nearest 0.1
    assert out[0] == pytest.approx(expected, abs=1e-15)
    assert abs(out[0] - prev[0]) < np.pi / 2
    speed = signed_speeds(z, out)
    assert speed[0] == pytest.approx(-math.hypot(1.0, 0.05), rel=1e-14)


def test_backward_roll_with_large_accumulated_angle():
    """The same choice must hold when the previous angle has wound up (prev = 0.1 + 4*pi)."""
    prev = np.array([0.1 + 4 * np.pi])
    z = np.array([[-1.0, -0.05]])
    out = next_angles(prev, z)
    assert out[0] == pytest.approx(math.atan2(0.05, 1.0) + 4 * np.pi, abs=1e-12)
    assert signed_speeds(z, out)[0] < 0


def test_next_angles_general_properties():
    """For random data: |change| <= pi/2, wheel axis parallel to z, |signed speed| = |z|."""
    rng = np.random.default_rng(3)
    prev = rng.uniform(-10, 10, size=(50, 6))
    z = rng.normal(size=(50, 6, 2))
    out = next_angles(prev, z)
    assert out.shape == prev.shape
    assert np.all(np.abs(out - prev) <= np.pi / 2 + 1e-12)
    e = np.stack([np.cos(out), np.sin(out)], axis=-1)
    cross = e[..., 0] * z[..., 1] - e[..., 1] * z[..., 0]
    speed = np.hypot(z[..., 0], z[..., 1])
    np.testing.assert_allclose(cross, 0.0, atol=1e-12 * speed.max())
    np.testing.assert_allclose(np.abs(signed_speeds(z, out)), speed, rtol=1e-12)


def test_signed_speeds_known_values():
    z = np.array([[3.0, 4.0], [3.0, 4.0], [0.0, 2.0]])
    angles = np.array([math.atan2(4, 3), math.atan2(4, 3) + np.pi, 0.0])
    s = signed_speeds(z, angles)
    np.testing.assert_allclose(s, [5.0, -5.0, 0.0], atol=1e-14)


# --------------------------------------------------------------------------------------------
# steer_rotations: the cone of eq. (12)
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("delta", [0.157, 0.05, 0.6, 1.2])
def test_steer_rotations_are_the_paper_rotations(delta):
    R1, R2 = steer_rotations(delta)
    np.testing.assert_allclose(R1, rot(np.pi / 2 - delta), atol=1e-15)
    np.testing.assert_allclose(R2, R1.T, atol=0)
    for R in (R1, R2):
        np.testing.assert_allclose(R @ R.T, np.eye(2), atol=1e-15)
        assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-15)
    # R2 is a distinct array (mutating it must not change R1).
    R2[0, 0] += 1.0
    np.testing.assert_allclose(R1, rot(np.pi / 2 - delta), atol=1e-15)


def _cone_values(delta: float, a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    R1, R2 = steer_rotations(delta)
    return float((R1 @ a) @ b), float((R2 @ a) @ b)


@pytest.mark.parametrize("delta", [0.157, 0.05, 0.6])
@pytest.mark.parametrize("base", [0.0, 1.0, 2.5, -2.9])
@pytest.mark.parametrize("scale", [(1.0, 1.0), (0.01, 3.0), (4.0, 0.2)])
def test_cone_boundary_is_exactly_delta(delta, base, scale):
    """b rotated from a by +-delta lies on the cone boundary; a little more is outside."""
    sa, sb = scale
    a = sa * unit(base)
    norm = sa * sb
    tol = 1e-14 * norm
    for sign in (+1.0, -1.0):
        # On the boundary: one value vanishes (to rounding), the other is sin(2 delta)|a||b|.
        v = _cone_values(delta, a, sb * unit(base + sign * delta))
        assert min(v) == pytest.approx(0.0, abs=tol)
        assert max(v) == pytest.approx(math.sin(2 * delta) * norm, rel=1e-12)
        # Slightly inside: both strictly positive.
        vin = _cone_values(delta, a, sb * unit(base + sign * delta * (1 - 1e-6)))
        assert min(vin) > 0
        assert min(vin) == pytest.approx(math.sin(1e-6 * delta) * norm, rel=1e-6)
        # Slightly outside: the boundary one turns negative.
        vout = _cone_values(delta, a, sb * unit(base + sign * delta * (1 + 1e-6)))
        assert min(vout) < 0
        assert min(vout) == pytest.approx(-math.sin(1e-6 * delta) * norm, rel=1e-6)


@pytest.mark.parametrize("delta", [0.157, 0.6])
def test_cone_is_about_direction_not_axis(delta):
    """The reversed vector (phi = pi) is outside: the cone is a direction cone, not mod pi."""
    a = unit(0.4)
    v = _cone_values(delta, a, -a)
    assert max(v) < 0
    # Values for a sweep phi in (-pi, pi]: inside iff |phi| <= delta, matching the closed forms
    # (R1 a)'b = sin(phi + delta), (R2 a)'b = sin(delta - phi) for unit a, b = R(phi) a.
    for phi in np.linspace(-np.pi + 1e-3, np.pi, 721):
        v1, v2 = _cone_values(delta, a, rot(phi) @ a)
        assert v1 == pytest.approx(math.sin(phi + delta), abs=1e-14)
        assert v2 == pytest.approx(math.sin(delta - phi), abs=1e-14)
        inside = v1 >= 0 and v2 >= 0
        if abs(abs(phi) - delta) > 1e-9:
            assert inside == (abs(phi) < delta)
