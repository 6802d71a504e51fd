"""The smallest max module force of a wrench: the audit's routine (swmr_cli/audit/forces.py,
the dual maximised) and the planner's (swmr_cli/planner/forces.py, the primal by an interior
point and an active-set Newton polish) against Clarabel solving the second-order-cone program
directly, against each other, and the value's properties (a norm of the wrench)."""

from __future__ import annotations

import math
from collections.abc import Iterator

import clarabel
import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import sparse

from swmr_cli.audit.forces import GAP_RTOL, ForceSplit, smallest_max_force
from swmr_cli.errors import ConfigError
from swmr_cli.planner.forces import (
    CERTIFY_RTOL,
    ForceModel,
    certified_split,
    force_model,
    optimal_split,
)

Array = NDArray[np.float64]

#: Agreement with Clarabel (run at 1e-10), relative.
CLARABEL_RTOL = 1e-7

#: M F = w, relative to |w|.
WRENCH_RTOL = 1e-9


# ---------------------------------------------------------------------------------------------
# references


def wrench_map(r: Array) -> Array:
    """M (3 x 2N): M F = (sum F_i, sum x_i F_iy - y_i F_ix), F = (F_1x, F_1y, ...)."""
    N = r.shape[0]
    M = np.zeros((3, 2 * N))
    M[0, 0::2] = M[1, 1::2] = 1.0
    M[2, 0::2] = -r[:, 1]
    M[2, 1::2] = r[:, 0]
    return M


def clarabel_value(r: Array, w: Array) -> float:
    """min t s.t. M F = w, ||F_i|| <= t, by Clarabel at 1e-10; inf if infeasible.

    Clarabel solves w / |w| (its tolerances are partly absolute) and the value is scaled back
    (the value is positively homogeneous; the routines under test get w itself)."""
    norm = float(np.linalg.norm(w))
    if norm == 0:
        return 0.0
    N = r.shape[0]
    n = 1 + 2 * N
    A = np.zeros((3 + 3 * N, n))
    b = np.zeros(3 + 3 * N)
    A[:3, 1:] = wrench_map(r)
    b[:3] = w / norm
    for i in range(N):  # (t, F_i) in SOC(3): s = -A x
        A[3 + 3 * i, 0] = -1.0
        A[4 + 3 * i, 1 + 2 * i] = -1.0
        A[5 + 3 * i, 2 + 2 * i] = -1.0
    q = np.zeros(n)
    q[0] = 1.0
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    settings.tol_gap_abs = settings.tol_gap_rel = settings.tol_feas = 1e-10
    settings.tol_ktratio = 1e-10
    cones = [clarabel.ZeroConeT(3)] + [clarabel.SecondOrderConeT(3)] * N
    solver = clarabel.DefaultSolver(
        sparse.csc_matrix((n, n)), q, sparse.csc_matrix(A), b, cones, settings
    )
    sol = solver.solve()
    status = str(sol.status)
    if "Infeasible" in status:
        return math.inf
    assert status.endswith("Solved"), status
    return float(sol.obj_val) * norm


# ---------------------------------------------------------------------------------------------
# layouts and wrenches


def rectangle(a: float, b: float) -> Array:
    return np.array([[a, b], [-a, b], [-a, -b], [a, -b]])


def polygon(N: int, radius: float, phase: float = 0.0) -> Array:
    th = phase + 2 * np.pi * np.arange(N) / N
    return radius * np.stack([np.cos(th), np.sin(th)], axis=1)


def random_layouts(rng: np.random.Generator, count: int) -> Iterator[tuple[str, Array]]:
    """Layouts within 1 m: random (N = 2..8), collinear, symmetric rectangles, wheels on a
    circle (regular and not), a module at the centre of the others."""
    kinds = ("random", "collinear", "rectangle", "circle", "centre")
    for k in range(count):
        kind = kinds[k % len(kinds)]
        N = int(rng.integers(2, 9))
        if kind == "random":
            r = rng.uniform(-1, 1, (N, 2))
        elif kind == "collinear":
            d = rng.normal(size=2)
            d /= np.linalg.norm(d)
            r = rng.uniform(-0.7, 0.7, (N, 1)) * d + rng.uniform(-0.3, 0.3, 2)
        elif kind == "rectangle":
            r = rectangle(*rng.uniform(0.1, 0.5, 2))
        elif kind == "circle":
            th = np.sort(rng.uniform(0, 2 * np.pi, max(N, 3)))
            if k % 2:
                th = 2 * np.pi * np.arange(max(N, 3)) / max(N, 3)
            r = rng.uniform(0.2, 0.5) * np.stack([np.cos(th), np.sin(th)], 1)
        else:
            r = np.vstack([polygon(max(N, 4) - 1, rng.uniform(0.2, 0.5)), [[0.0, 0.0]]])
        yield kind, r


def random_wrenches(rng: np.random.Generator, r: Array, T: int) -> Array:
    """Random wrenches of magnitudes 1e-6..1e6, pure torque, pure force, zero, and wrenches
    whose optimum is at or next to a pure rotation about a module (an inactive module, or
    one just active)."""
    w = rng.normal(size=(T, 3)) * 10.0 ** rng.uniform(-6, 6, (T, 1))
    w[0] = [0.0, 0.0, rng.normal()]
    w[1] = [rng.normal(), rng.normal(), 0.0]
    w[2] = 0.0
    M = wrench_map(r)
    for q in range(3, min(T, 7)):  # every other module tangential about module k
        k = int(rng.integers(r.shape[0]))
        d = r - r[k]
        dist = np.linalg.norm(d, axis=1)
        F = np.zeros_like(r)
        moving = dist > 0
        F[moving] = np.stack([-d[moving, 1], d[moving, 0]], 1) / dist[moving, None]
        ang = rng.uniform(0, 2 * np.pi)
        F[k] = (1 + rng.choice([-1, 1]) * 10.0 ** rng.uniform(-9, -1)) * np.array(
            [np.cos(ang), np.sin(ang)]
        )
        w[q] = M @ F.ravel()
    return w


def check_split(r: Array, w: Array, forces: Array, value: Array) -> None:
    """M F = w to WRENCH_RTOL relative and max_i ||F_i|| = value."""
    M = wrench_map(r)
    made = forces.reshape(forces.shape[0], -1) @ M.T
    scale = np.maximum(np.linalg.norm(w, axis=1), 1e-300)
    assert np.all(np.linalg.norm(made - w, axis=1) <= WRENCH_RTOL * scale)
    top = np.linalg.norm(forces, axis=2).max(axis=1)
    np.testing.assert_allclose(top, value, rtol=1e-12, atol=0)


# ---------------------------------------------------------------------------------------------
# against Clarabel


def _against_clarabel(seed: int, layouts: int, rows: int) -> dict[str, float]:
    """The worst relative error against Clarabel per routine, asserting all of the above."""
    rng = np.random.default_rng(seed)
    worst: dict[str, float] = {}
    for kind, r in random_layouts(rng, layouts):
        w = random_wrenches(rng, r, rows)
        ref = np.array([clarabel_value(r, wk) for wk in w])
        audit = smallest_max_force(r, w)
        fm = ForceModel(r)
        cold = fm.optimal_split(w)
        warm = fm.optimal_split(w * (1 + 1e-3), warm=cold.forces * (1 + 1e-3))
        assert np.all(audit.closed), kind
        assert np.all(audit.upper - audit.lower <= GAP_RTOL * audit.upper)
        live = ref > 0
        for name, value in (
            ("audit", audit.value),
            ("planner", cold.max_force),
            ("planner warm", warm.max_force / (1 + 1e-3)),
        ):
            err = np.abs(value[live] - ref[live]) / ref[live]
            assert np.all(err <= CLARABEL_RTOL), (kind, name, r, w[live][err > CLARABEL_RTOL])
            assert np.all(value[~live] == 0)
            worst[name] = max(worst.get(name, 0.0), float(err.max(initial=0.0)))
        # the audit's bounds bracket the optimum, and the two routines agree
        assert np.all(audit.lower <= ref * (1 + CLARABEL_RTOL))
        assert np.all(audit.upper >= ref * (1 - CLARABEL_RTOL))
        # each routine's bounds hold the other's value: the planner's split is no better than
        # the audit's dual bound, and at most its own certified gap above the audit's
        assert np.all(cold.max_force >= audit.lower * (1 - 1e-12))
        assert np.all(cold.max_force <= audit.value * (1 + CERTIFY_RTOL))
        assert np.all(audit.value <= cold.max_force * (1 + GAP_RTOL))
        check_split(r, w, audit.forces, audit.value)
        check_split(r, w, cold.forces, cold.max_force)
        # the planner's own certificate (a dual point): optimal to about 1e-9
        assert np.all(cold.gap <= CERTIFY_RTOL * cold.max_force)
    return worst


def test_both_routines_match_clarabel() -> None:
    """Both routines' values within 1e-7 of Clarabel at 1e-10 on random layouts (N = 2..8,
    collinear, rectangles, circles, a module at the centre) and wrenches (pure torque, pure
    force, zero, 1e-6..1e6, inactive modules); their splits make the wrench; the audit's
    bounds bracket Clarabel's value with the gap closed; the two agree within their gaps
    (1e-10 and about 1e-9)."""
    _against_clarabel(seed=1, layouts=40, rows=12)


@pytest.mark.slow
def test_both_routines_match_clarabel_at_length() -> None:
    _against_clarabel(seed=2, layouts=400, rows=16)


# ---------------------------------------------------------------------------------------------
# the minimum-norm split is not the optimum


def test_minimum_norm_split_overestimates_on_a_rectangle() -> None:
    """On an FRC-sized rectangle, force with torque: the least-squares split's max module force
    is over 20 % above the optimum for some wrench (never below it), while pure force is split
    evenly by both."""
    r = rectangle(0.3, 0.25)
    fm = ForceModel(r)
    th, ph = np.meshgrid(np.linspace(0, np.pi, 91), np.linspace(-1.4, 1.4, 91))
    w = (
        np.stack(
            [
                np.cos(th).ravel() * np.cos(ph).ravel(),
                np.sin(th).ravel() * np.cos(ph).ravel(),
                0.4 * np.sin(ph).ravel(),
            ],
            axis=1,
        )
        * 400.0
    )
    best = smallest_max_force(r, w).value
    mn = np.linalg.norm(fm.minimum_norm(w), axis=2).max(axis=1)
    ratio = mn / best
    assert np.all(ratio >= 1 - 1e-12)
    k = int(np.argmax(ratio))
    assert ratio[k] > 1.2, ratio[k]
    assert abs(w[k, 2]) > 0 and np.hypot(w[k, 0], w[k, 1]) > 0
    assert abs(clarabel_value(r, w[k]) - best[k]) <= CLARABEL_RTOL * best[k]
    pure = np.array([[300.0, -120.0, 0.0]])
    np.testing.assert_allclose(
        np.linalg.norm(fm.minimum_norm(pure), axis=2).max(), np.hypot(300, 120) / 4
    )


# ---------------------------------------------------------------------------------------------
# properties of the value


def both(r: Array, w: Array) -> tuple[Array, Array]:
    return smallest_max_force(r, w).value, ForceModel(r).optimal_split(w).max_force


def test_value_is_a_norm() -> None:
    """Positively homogeneous, even, and subadditive on random pairs, for both routines."""
    rng = np.random.default_rng(7)
    for _, r in random_layouts(rng, 10):
        w1 = rng.normal(size=(30, 3)) * [100, 100, 30]
        w2 = rng.normal(size=(30, 3)) * [100, 100, 30]
        c = 10.0 ** rng.uniform(-3, 3, (30, 1))
        for v1, v2, v12, vc, vneg in zip(
            both(r, w1), both(r, w2), both(r, w1 + w2), both(r, c * w1), both(r, -w1), strict=True
        ):
            np.testing.assert_allclose(vc, c[:, 0] * v1, rtol=1e-9)
            np.testing.assert_allclose(vneg, v1, rtol=1e-9)
            assert np.all(v12 <= (v1 + v2) * (1 + 1e-9))
            assert np.all(v1 > 0)


def test_pure_force_on_a_centred_layout_is_shared_evenly() -> None:
    """value(f, 0) = |f| / N when the centroid is the origin (every module pushes f / N, and
    |sum F_i| <= N max |F_i|); and pure torque on a regular polygon of radius R is |tau| / (N R)."""
    rng = np.random.default_rng(3)
    for N in (2, 3, 4, 6, 8):
        r = rng.uniform(-0.5, 0.5, (N, 2))
        r -= r.mean(axis=0)
        f = rng.normal(size=(20, 2)) * 100
        w = np.concatenate([f, np.zeros((20, 1))], axis=1)
        for value in both(r, w):
            np.testing.assert_allclose(value, np.linalg.norm(f, axis=1) / N, rtol=1e-9)
        if N >= 3:
            R = 0.37
            tau = rng.normal(size=(5, 1)) * 50
            w = np.concatenate([np.zeros((5, 2)), tau], axis=1)
            for value in both(polygon(N, R, 0.3), w):
                np.testing.assert_allclose(value, np.abs(tau[:, 0]) / (N * R), rtol=1e-9)


def test_value_is_frame_invariant() -> None:
    """Moving the layout by c (torque about the new origin tau + c x f) or rotating layout and
    force together leaves the value unchanged, also 100 m from the origin (where Clarabel
    loses digits, hence no Clarabel here)."""
    rng = np.random.default_rng(5)
    for _, r in random_layouts(rng, 10):
        w = rng.normal(size=(20, 3)) * [100, 100, 30]
        base = both(r, w)
        for c in (np.array([100.0, -60.0]), rng.uniform(-2, 2, 2)):
            moved = w.copy()
            moved[:, 2] += c[0] * w[:, 1] - c[1] * w[:, 0]
            for v0, v1 in zip(base, both(r + c, moved), strict=True):
                np.testing.assert_allclose(v1, v0, rtol=1e-8)
        a = rng.uniform(0, 2 * np.pi)
        R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        turned = np.concatenate([w[:, :2] @ R.T, w[:, 2:]], axis=1)
        for v0, v1 in zip(base, both(r @ R.T, turned), strict=True):
            np.testing.assert_allclose(v1, v0, rtol=1e-9)


def test_two_modules() -> None:
    """N = 2: pure torque tau needs |tau| / d at each (a couple across the distance d), any
    torque is achievable, and pure force along the pair is shared evenly."""
    r = np.array([[0.2, 0.1], [-0.4, 0.1]])
    d = 0.6
    w = np.array([[0.0, 0.0, 3.0], [0.0, 0.0, -1.5], [5.0, 0.0, 0.0], [1.0, 2.0, -0.7]])
    ref = np.array([clarabel_value(r, wk) for wk in w])
    np.testing.assert_allclose(ref[:2], np.abs(w[:2, 2]) / d, rtol=1e-8)
    for value in both(r, w):
        np.testing.assert_allclose(value, ref, rtol=CLARABEL_RTOL)
    # pure force along the pair, about its midpoint: 5 / 2 each
    np.testing.assert_allclose(both(r, np.array([[5.0, 0.0, -0.5]]))[0], 2.5, rtol=1e-12)


def test_an_inactive_module() -> None:
    """A module at the centre of a triangle: pure torque leaves it below the max (it cannot
    help), the others push tangentially; the audit's split gives it force 0."""
    r = np.vstack([polygon(3, 0.4), [[0.0, 0.0]]])
    w = np.array([[0.0, 0.0, 12.0]])
    audit = smallest_max_force(r, w)
    np.testing.assert_allclose(audit.value, 12.0 / (3 * 0.4), rtol=1e-12)
    assert np.linalg.norm(audit.forces[0, 3]) < 1e-9 * audit.value[0]
    assert audit.module[0] in (0, 1, 2)
    split = ForceModel(r).optimal_split(w)
    np.testing.assert_allclose(split.max_force, audit.value, rtol=1e-10)
    assert np.linalg.norm(split.forces[0, 3]) < audit.value[0] * (1 - 1e-3)


# ---------------------------------------------------------------------------------------------
# degenerate rows and layouts


def test_zero_and_non_finite_rows() -> None:
    r = rectangle(0.3, 0.2)
    w = np.array([[0.0, 0.0, 0.0], [np.nan, 1.0, 0.0], [1.0, 2.0, 3.0], [np.inf, 0, 0]])
    audit = smallest_max_force(r, w)
    assert audit.value[0] == 0 and np.all(audit.forces[0] == 0) and audit.closed[0]
    assert np.isnan(audit.value[1]) and not audit.closed[1] and audit.module[1] == -1
    assert np.isnan(audit.value[3])
    assert audit.closed[2] and audit.value[2] > 0
    split = ForceModel(r).optimal_split(w[[0, 2]])
    assert split.max_force[0] == 0 and np.all(split.forces[0] == 0)
    assert smallest_max_force(r, np.zeros((0, 3))).value.shape == (0,)
    assert ForceModel(r).optimal_split(np.zeros((0, 3))).forces.shape == (0, 4, 2)


def test_modules_at_one_point() -> None:
    """All modules at p: M has rank 2. A torque other than p x f is unachievable: inf, with a
    Farkas ray (sum_i |A_i lambda| = 0 < lambda'w); the one torque p x f: |f| / N. The
    planner refuses the layout."""
    p = np.array([0.3, -0.2])
    r = np.tile(p, (3, 1))
    f = np.array([2.0, 1.0])
    good = [f[0], f[1], p[0] * f[1] - p[1] * f[0]]
    w = np.array([[0.0, 0.0, 1.0], good])
    audit: ForceSplit = smallest_max_force(r, w)
    assert not audit.achievable[0] and audit.value[0] == math.inf
    lam = audit.dual[0]
    speeds = np.linalg.norm(lam[:2] + lam[2] * np.stack([-r[:, 1], r[:, 0]], 1), axis=1)
    assert np.all(speeds <= 1e-15) and lam @ w[0] > 0
    assert clarabel_value(r, w[0]) == math.inf
    assert audit.achievable[1]
    np.testing.assert_allclose(audit.value[1], np.linalg.norm(f) / 3, rtol=1e-12)
    check_split(r, w[1:], audit.forces[1:], audit.value[1:])
    with pytest.raises(ConfigError):
        ForceModel(r)


def test_bad_shapes() -> None:
    with pytest.raises(ValueError):
        smallest_max_force(np.zeros((1, 2)), np.zeros((1, 3)))
    with pytest.raises(ValueError):
        smallest_max_force(rectangle(1, 1), np.zeros((2, 2)))
    with pytest.raises(ConfigError):
        ForceModel(np.zeros((3, 3)))
    with pytest.raises(ValueError):
        ForceModel(rectangle(1, 1)).optimal_split(np.zeros(3))


def test_the_audit_reports_its_certificate() -> None:
    """lower = lambda'w with sum_i |A_i lambda| = 1 for the reported lambda; the module with
    the largest force is the reported one."""
    rng = np.random.default_rng(11)
    r = rng.uniform(-0.5, 0.5, (5, 2))
    w = rng.normal(size=(50, 3)) * [50, 50, 20]
    audit = smallest_max_force(r, w)
    J = np.stack([-r[:, 1], r[:, 0]], axis=1)
    v = audit.dual[:, None, :2] + audit.dual[:, None, 2:3] * J[None]
    np.testing.assert_allclose(np.linalg.norm(v, axis=2).sum(axis=1), 1.0, rtol=1e-12)
    np.testing.assert_allclose(np.sum(audit.dual * w, axis=1), audit.lower, rtol=1e-12)
    norms = np.linalg.norm(audit.forces, axis=2)
    np.testing.assert_allclose(norms[np.arange(50), audit.module], audit.upper, rtol=1e-9)


# ---------------------------------------------------------------------------------------------
# the planner's pieces


def test_force_model_pieces() -> None:
    """M Z = 0, Z'Z = I, M lstsq = I, and a correction of the wrench by (df, dtau) moves module
    i's force by at most force_gain_i |df| + torque_gain_i |dtau|."""
    rng = np.random.default_rng(13)
    for _, r in random_layouts(rng, 10):
        fm = ForceModel(r)
        N = r.shape[0]
        assert fm.Z.shape == (2 * N, 2 * N - 3)
        np.testing.assert_allclose(fm.M, wrench_map(r))
        assert np.abs(fm.M @ fm.Z).max() <= 1e-12 * (1 + np.abs(r).max())
        np.testing.assert_allclose(fm.Z.T @ fm.Z, np.eye(2 * N - 3), atol=1e-12)
        np.testing.assert_allclose(fm.M @ fm.lstsq, np.eye(3), atol=1e-12)
        e = rng.normal(size=(100, 3))
        dF = np.linalg.norm(fm.minimum_norm(e), axis=2)
        bound = fm.force_gain * np.linalg.norm(e[:, :2], axis=1)[:, None]
        bound += fm.torque_gain * np.abs(e[:, 2:3])
        assert np.all(dF <= bound * (1 + 1e-12))
        assert force_model(r) is force_model(r.copy())


def test_certified_split() -> None:
    """Without a hint: the minimum-norm split; with the optimal split as the hint: the optimum;
    with a hint for a slightly different wrench: corrected onto the new wrench, close to the
    optimum; with a threshold under the max: a few interior-point iterations that only lower
    it. Every split makes the wrench and is no better than the optimum."""
    rng = np.random.default_rng(17)
    r = rectangle(0.3, 0.25)
    fm = ForceModel(r)
    w = rng.normal(size=(20, 3)) * [300, 300, 90]
    opt = fm.optimal_split(w)
    plain = fm.certified_split(w)
    np.testing.assert_allclose(plain.forces, fm.minimum_norm(w))
    same = fm.certified_split(w, hint=opt.forces)
    np.testing.assert_allclose(same.max_force, opt.max_force, rtol=1e-12)
    w2 = w * (1 + 1e-3 * rng.normal(size=w.shape))
    opt2 = fm.optimal_split(w2)
    near = fm.certified_split(w2, hint=opt.forces)
    check_split(r, w2, near.forces, near.max_force)
    assert np.all(near.max_force >= opt2.max_force * (1 - 1e-12))
    assert np.all(near.max_force <= opt2.max_force * 1.01)
    threshold = float(np.median(plain.max_force))
    fixed = fm.certified_split(w2, threshold=threshold)
    check_split(r, w2, fixed.forces, fixed.max_force)
    over = plain.max_force > threshold
    assert np.all(fixed.max_force <= fm.certified_split(w2).max_force)
    assert np.all(fixed.iterations[over] > 0) and np.all(fixed.iterations[~over] == 0)
    assert np.all(fixed.max_force >= opt2.max_force * (1 - 1e-12))
    forces, top = certified_split(r, w2, hint=opt.forces)
    np.testing.assert_allclose(top, near.max_force)
    check_split(r, w2, forces, top)
    forces, top = optimal_split(r, w2, warm=opt.forces)
    np.testing.assert_allclose(top, opt2.max_force, rtol=2 * CERTIFY_RTOL)
    check_split(r, w2, forces, top)


def test_warm_start_from_a_previous_iterate() -> None:
    """The planner's use: the wrench moves a little between accepted iterates; the warm start
    (the last optimal split) reaches the same optimum as a cold start in fewer iterations."""
    rng = np.random.default_rng(19)
    for r in (rectangle(0.3, 0.25), polygon(8, 0.35) * [1.0, 0.8], polygon(6, 0.4)):
        fm = ForceModel(r)
        w = rng.normal(size=(50, 3)) * [300, 300, 90]
        opt = fm.optimal_split(w)
        for _ in range(3):
            w = w * (1 + 1e-2 * rng.normal(size=w.shape))
            cold = fm.optimal_split(w)
            warm = fm.optimal_split(w, warm=opt.forces)
            np.testing.assert_allclose(warm.max_force, cold.max_force, rtol=2 * CERTIFY_RTOL)
            check_split(r, w, warm.forces, warm.max_force)
            assert np.median(warm.iterations) < np.median(cold.iterations)
            opt = warm


def test_the_planners_lower_bound_is_below_the_smallest_max_force_and_tight_when_even() -> None:
    """ForceModel.lower_bound (the dual point of the minimum-norm split, with which the
    planner's check rejects a candidate before any Newton iteration) never exceeds the audit's
    smallest max force, and equals it where the minimum-norm split loads every module alike."""
    rng = np.random.default_rng(23)
    for kind, r in random_layouts(rng, 12):
        w = random_wrenches(rng, r, 40)
        value = smallest_max_force(r, w).value
        bound = ForceModel(r).lower_bound(w)
        assert np.all(bound <= value * (1 + 1e-12)), kind
        assert np.all(bound >= 0.0)
    square = np.array([[0.3, 0.3], [-0.3, 0.3], [-0.3, -0.3], [0.3, -0.3]])
    w = np.array([[120.0, -40.0, 0.0], [0.0, 0.0, 30.0]])  # pure force, pure torque
    np.testing.assert_allclose(
        ForceModel(square).lower_bound(w), smallest_max_force(square, w).value, rtol=1e-9
    )
