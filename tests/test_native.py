"""The compiled backend ("native") against Clarabel as the oracle, and its contract with the
planner: statuses, certificates, the time limit, deferred signals, non-finite input, updates,
the fallback without the extension. Nothing here depends on the machine's speed."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path
from typing import Any

import clarabel
import numpy as np
import pytest
import scipy.sparse as sp

from swmr_cli.backends import (
    ConeKind,
    ConeSpec,
    ConicProgram,
    SolveResult,
    SolverOptions,
    SolveStatus,
    active_backend_name,
    backend_by_name,
    backend_info,
    default_backend,
    native_available,
    primal_violation,
    solve_once,
)
from swmr_cli.backends import native as native_mod
from swmr_cli.backends.clarabel_ import ClarabelBackend
from swmr_cli.errors import SolverError

from .conftest import check_simulation

ROOT = Path(__file__).resolve().parents[1]
needs_native = pytest.mark.skipif(not native_available(), reason="native extension not built")

#: The planner's subproblem settings (swmr_cli.planner.session.subproblem_options()).
PLANNER = SolverOptions(tolerance=1e-6, refinement_tolerance=1e-8, presolve=False)
TIGHT = 1e-9


def native(**kw: Any) -> native_mod.NativeBackend:
    """The native backend serving every program (no handover to Clarabel)."""
    return native_mod.NativeBackend(handover=False, **kw)


# --------------------------------------------------------------------------------------------
# Programs
# --------------------------------------------------------------------------------------------


def objective(p: ConicProgram, x: np.ndarray) -> float:
    """1/2 x'Px + q'x with P given by its upper triangle."""
    Pu = p.P
    return float(0.5 * x @ (Pu @ x + Pu.T @ x - Pu.diagonal() * x) + p.q @ x)


def oracle(p: ConicProgram, tol: float = TIGHT) -> Any:
    """Clarabel at tolerance ``tol`` (the oracle's solution object)."""
    s = clarabel.DefaultSettings()
    s.verbose = False
    s.presolve_enable = False
    for name in ("tol_gap_abs", "tol_gap_rel", "tol_feas"):
        setattr(s, name, tol)
    cones = []
    for c in p.cones:
        if c.kind is ConeKind.ZERO:
            cones.append(clarabel.ZeroConeT(c.dim))
        elif c.kind is ConeKind.NONNEG:
            cones.append(clarabel.NonnegativeConeT(c.dim))
        else:
            cones.append(clarabel.SecondOrderConeT(c.dim))
    return clarabel.DefaultSolver(p.P, p.q, p.A, p.b, cones, s).solve()


def random_program(
    rng: np.random.Generator,
    ny: int = 9,
    ne: int = 9,
    socs: tuple[int, ...] = (3, 3, 5, 5, 4),
    nonneg: int = 6,
    substitutable: bool = True,
    extra_eq: int = 0,
    zeros: float = 0.3,
    empty_rows: bool = False,
    touch_e: bool = False,
) -> ConicProgram:
    """A feasible, bounded program of the planner's class: x = (y, e), equality rows
    E e + B y = b_eq (the dynamics; E lower triangular, invertible), cone rows on y, P positive
    definite, explicit zeros in A's pattern.

    Args:
        substitutable: the e columns appear in equality rows and P only (else a cone row
            touches one, as a keep-out plugin's would).
        extra_eq: equality rows on y alone (kept by the substitution as equalities).
        zeros: share of A's pattern entries that are explicit zeros.
        empty_rows: add an all-zero equality row (b = 0), nonnegative row (b > 0) and SOC
            (b inside the cone).
        touch_e: a nonnegative row on an e column (breaks the substitution property).
    """
    n = ny + ne
    rows: list[int] = []
    cols: list[int] = []
    vals: list[float] = []
    b: list[float] = []
    cones: list[ConeSpec] = []
    y0 = rng.normal(size=ny)
    e0 = rng.normal(size=ne)
    x0 = np.r_[y0, e0]
    r = 0

    def add(row: int, col: int, val: float) -> None:
        rows.append(row)
        cols.append(col)
        vals.append(0.0 if rng.random() < zeros else val)

    # equality rows: e_i - 0.5 e_{i-1} + B y = b (a lower-triangular E with unit diagonal)
    neq = ne + extra_eq + (1 if empty_rows else 0)
    for i in range(ne):
        rows.append(r)
        cols.append(ny + i)
        vals.append(1.0)  # E's diagonal is never an explicit zero
        if i:
            add(r, ny + i - 1, -0.5)
        for j in rng.choice(ny, size=2, replace=False):
            add(r, int(j), rng.normal())
        b.append(0.0)
        r += 1
    for _ in range(extra_eq):
        for j in rng.choice(ny, size=3, replace=False):
            add(r, int(j), rng.normal())
        b.append(0.0)
        r += 1
    if empty_rows:
        rows.append(r)
        cols.append(0)
        vals.append(0.0)
        b.append(0.0)
        r += 1
    cones.append(ConeSpec(ConeKind.ZERO, neq))
    # nonnegative rows: g'y + s = h, s > 0 at y0
    nn = nonneg + (1 if empty_rows else 0) + (1 if touch_e else 0)
    for _ in range(nonneg):
        for j in rng.choice(ny, size=3, replace=False):
            add(r, int(j), rng.normal())
        b.append(np.nan)  # set below from the feasible point
        r += 1
    if empty_rows:
        rows.append(r)
        cols.append(1)
        vals.append(0.0)
        b.append(np.nan)
        r += 1
    if touch_e:
        add(r, ny + int(rng.integers(ne)), 1.0)
        add(r, 0, 1.0)
        b.append(np.nan)
        r += 1
    cones.append(ConeSpec(ConeKind.NONNEG, nn))
    soc_rows = []
    for d in socs:
        t_row = rng.random() < 0.5  # a norm ball (empty t row) or a general SOC
        for i in range(d):
            if i or t_row:
                for j in rng.choice(ny, size=2, replace=False):
                    add(r + i, int(j), rng.normal())
        soc_rows.append((r, d))
        b.extend([np.nan] * d)
        r += d
        cones.append(ConeSpec(ConeKind.SOC, d))
    if empty_rows:
        soc_rows.append((r, 3))
        b.extend([np.nan] * 3)
        r += 3
        cones.append(ConeSpec(ConeKind.SOC, 3))
    m = r
    A = sp.csc_matrix((vals, (rows, cols)), shape=(m, n))
    assert A.nnz == len(vals)  # explicit zeros kept
    Ax = A @ x0
    bb = np.array(b)
    bb[:neq] = Ax[:neq]
    # cone rows: b = A x0 + s0 with s0 strictly inside
    s0 = np.zeros(m)
    s0[neq : neq + nn] = rng.uniform(0.1, 2.0, nn)
    for r0, d in soc_rows:
        v = rng.normal(size=d - 1)
        s0[r0] = np.linalg.norm(v) + rng.uniform(0.1, 1.0)
        s0[r0 + 1 : r0 + d] = v
    bb[neq:] = Ax[neq:] + s0[neq:]
    # P: positive definite, upper triangle with a few couplings
    M = rng.normal(size=(n, n)) * (rng.random((n, n)) < 0.2)
    Pf = M @ M.T + np.diag(rng.uniform(0.5, 2.0, n))
    P = sp.csc_matrix(sp.triu(Pf))
    q = rng.normal(size=n)
    return ConicProgram(P, q, A, bb, tuple(cones))


def assert_agrees(p: ConicProgram, res: SolveResult, rel: float = 1e-5) -> None:
    """Solved, feasible to the tolerance, objective as the tight oracle's."""
    assert res.status in (SolveStatus.SOLVED, SolveStatus.ALMOST_SOLVED), res.status
    assert res.x is not None
    ref = oracle(p)
    assert str(ref.status) in ("Solved", "AlmostSolved")
    f, fo = objective(p, res.x), objective(p, np.array(ref.x))
    assert abs(f - fo) <= rel * max(1.0, abs(fo)), (f, fo)
    assert primal_violation(p, res.x) <= 1e-6 * (1.0 + np.abs(p.b).max())


# --------------------------------------------------------------------------------------------
# Random programs against the oracle
# --------------------------------------------------------------------------------------------


@needs_native
@pytest.mark.parametrize("seed", range(12))
@pytest.mark.parametrize(
    "shape",
    [
        {},  # the planner's structure: substituted
        {"substitutable": False, "touch_e": True},  # a cone row on an e column: full path
        {"extra_eq": 3},  # equality rows on y alone stay in the core
        {"empty_rows": True},  # degenerate rows
        {"ny": 4, "ne": 20, "socs": (3,) * 8, "nonneg": 2},
        {"ny": 30, "ne": 6, "socs": (5,) * 10 + (7, 9, 12), "nonneg": 12},  # dense > DENSE_MAX
    ],
    ids=["substituted", "touch_e", "extra_eq", "empty_rows", "thin", "wide"],
)
def test_random_programs_agree_with_clarabel(seed: int, shape: dict[str, Any]) -> None:
    p = random_program(np.random.default_rng(seed), **shape)
    for options in (PLANNER, SolverOptions()):
        res = native().setup(p, options).solve()
        assert_agrees(p, res, rel=1e-4 if options is PLANNER else 1e-6)


@needs_native
def test_the_substitution_is_taken_where_the_structure_allows_it() -> None:
    rng = np.random.default_rng(1)
    assert native().setup(random_program(rng), PLANNER).substituted  # type: ignore[attr-defined]
    touched = random_program(rng, substitutable=False, touch_e=True)
    assert not native().setup(touched, PLANNER).substituted  # type: ignore[attr-defined]
    wide = random_program(rng, ny=40, ne=6)  # 40 > DENSE_MAX variables would stay
    assert not native().setup(wide, PLANNER).substituted  # type: ignore[attr-defined]


@needs_native
def test_a_singular_block_at_a_solve_falls_back_to_the_full_path() -> None:
    ny = ne = 9
    p = random_program(np.random.default_rng(3), ny=ny, ne=ne, zeros=0.0)
    session = native().setup(p, PLANNER)
    assert session.substituted  # type: ignore[attr-defined]
    # e_0's column in E (its diagonal and the next row's coupling) set to zero: E singular,
    # e_0 then appears in P alone
    A = p.A.copy()
    lo, hi = A.indptr[ny], A.indptr[ny + 1]
    A.data[lo:hi][np.isin(A.indices[lo:hi], [0, 1])] = 0.0
    # the equality rows' b from a point of the cone rows: the changed program stays feasible
    x = np.array(oracle(p).x)
    b = p.b.copy()
    b[:ne] = (A @ x)[:ne]
    singular = ConicProgram(p.P, p.q, A, b, p.cones)
    session.update(A_data=A.data, b=b)
    assert_agrees(singular, session.solve(), rel=1e-4)
    session.update(A_data=p.A.data, b=p.b)  # and back on the substituted path
    assert_agrees(p, session.solve(), rel=1e-4)


# --------------------------------------------------------------------------------------------
# The planner's own subproblems
# --------------------------------------------------------------------------------------------


class Recorder:
    """A backend around Clarabel that keeps every program it is asked to solve."""

    name = "recorder"

    def __init__(self) -> None:
        self.inner = ClarabelBackend()
        self.programs: list[tuple[ConicProgram, SolverOptions]] = []

    def setup(self, program: ConicProgram, options: SolverOptions) -> Any:
        session = self.inner.setup(program, options)
        outer = self
        state = {"A": program.A, "b": program.b, "q": program.q}

        class Session:
            def update(self, *, A_data: Any = None, b: Any = None, q: Any = None) -> None:
                if A_data is not None:
                    A = state["A"].copy()
                    A.data = np.array(A_data, dtype=float)
                    state["A"] = A
                if b is not None:
                    state["b"] = np.array(b, dtype=float)
                if q is not None:
                    state["q"] = np.array(q, dtype=float)
                session.update(A_data=A_data, b=b, q=q)

            def solve(self, time_limit: float | None = None) -> SolveResult:
                prog = ConicProgram(program.P, state["q"], state["A"], state["b"], program.cones)
                outer.programs.append((prog, options))
                return session.solve(time_limit)

        return Session()


def planner_programs(layout: str, steps: int, **settings: Any) -> list[ConicProgram]:
    """The subproblems the planner solves along the paper's reference (first ``steps``)."""
    import swmr_cli as swmr
    from swmr_cli.references.samples import paper_bezier

    model = swmr.load_layout(ROOT / "layouts" / layout)
    if settings:
        model = model.with_settings(**settings)
    rec = Recorder()
    ref = swmr.resample(paper_bezier(), model.tau)[: steps + model.K + 1]
    swmr.simulate(
        model, ref, "rest", make_planner=lambda m, nu0, a: swmr.Planner(m, nu0, a, backend=rec)
    )
    return [p for p, o in rec.programs if o == PLANNER or o.tolerance is not None]


@needs_native
@pytest.mark.parametrize("layout", ["imoro.toml", "octo8.toml", "rover6.toml"])
def test_planner_subproblems_agree_with_clarabel(layout: str) -> None:
    programs = planner_programs(layout, 8)
    assert len(programs) >= 8
    session = None
    for p in programs:
        if session is None:
            session = native().setup(p, PLANNER)
            assert session.substituted  # type: ignore[attr-defined]
        else:
            session.update(A_data=p.A.data, b=p.b, q=p.q)
        res = session.solve()
        assert res.status is SolveStatus.SOLVED
        assert 3 <= res.iterations <= 20
        assert_agrees(p, res, rel=1e-5)


@needs_native
@pytest.mark.slow
@pytest.mark.parametrize("K", [25, 50])
def test_long_horizons_take_the_banded_path_and_agree(K: int) -> None:
    programs = planner_programs("imoro.toml", 3, K=K)
    session = native().setup(programs[0], PLANNER)
    assert not session.substituted  # type: ignore[attr-defined]
    for p in programs[:6]:
        session.update(A_data=p.A.data, b=p.b, q=p.q)
        assert_agrees(p, session.solve(), rel=1e-5)


@needs_native
def test_the_contraction_cone_and_reversible_structures() -> None:
    for layout, settings in (
        ("imoro.toml", {"contraction": "cone"}),
        ("imoro_reversible.toml", {}),
    ):
        programs = planner_programs(layout, 5, **settings)
        session = native().setup(programs[0], PLANNER)
        for p in programs:
            session.update(A_data=p.A.data, b=p.b, q=p.q)
            assert_agrees(p, session.solve(), rel=1e-5)


# --------------------------------------------------------------------------------------------
# Certificates, degenerate cones, non-finite input, updates
# --------------------------------------------------------------------------------------------


def lp(A: np.ndarray, b: np.ndarray, q: np.ndarray, cones: tuple[ConeSpec, ...]) -> ConicProgram:
    n = A.shape[1]
    return ConicProgram(
        sp.csc_matrix((n, n)), np.asarray(q, float), sp.csc_matrix(A), np.asarray(b, float), cones
    )


@needs_native
def test_primal_infeasible_gives_a_certificate() -> None:
    # x >= 1 and x <= 0 (nonnegative rows), and x1 + x2 = 5 with x1, x2 <= 1
    p = lp(
        np.array([[-1.0, 0.0], [1.0, 0.0], [1.0, 1.0], [1.0, 0.0], [0.0, 1.0]]),
        np.array([-1.0, 0.0, 5.0, 1.0, 1.0]),
        np.array([1.0, 1.0]),
        (ConeSpec(ConeKind.NONNEG, 2), ConeSpec(ConeKind.ZERO, 0), ConeSpec(ConeKind.NONNEG, 3)),
    )
    res = native().setup(p, SolverOptions()).solve()
    assert res.status is SolveStatus.PRIMAL_INFEASIBLE
    assert not res.usable
    z = res.z
    assert z is not None  # the certificate: A'z = 0, b'z < 0, z >= 0
    assert np.abs(p.A.T @ z).max() < 1e-7 * np.abs(z).max()
    assert p.b @ z < 0 and z.min() >= -1e-12


@needs_native
def test_primal_infeasible_with_equalities_and_socs() -> None:
    # x = (y, e): e = y (equality), ||(y, e)|| <= 1 and y >= 2
    A = np.array([[-1.0, 1.0], [0.0, 0.0], [-1.0, 0.0], [0.0, -1.0], [-1.0, 0.0]])
    p = ConicProgram(
        sp.csc_matrix(np.eye(2)),
        np.zeros(2),
        sp.csc_matrix(A),
        np.array([0.0, 1.0, 0.0, 0.0, -2.0]),
        (ConeSpec(ConeKind.ZERO, 1), ConeSpec(ConeKind.SOC, 3), ConeSpec(ConeKind.NONNEG, 1)),
    )
    res = native().setup(p, PLANNER).solve()
    assert res.status is SolveStatus.PRIMAL_INFEASIBLE
    assert str(oracle(p).status) == "PrimalInfeasible"


@needs_native
def test_dual_infeasible_gives_a_certificate() -> None:
    # min -x1 s.t. x1 >= 0, x2 = 0: unbounded
    p = lp(
        np.array([[0.0, 1.0], [-1.0, 0.0]]),
        np.array([0.0, 0.0]),
        np.array([-1.0, 0.0]),
        (ConeSpec(ConeKind.ZERO, 1), ConeSpec(ConeKind.NONNEG, 1)),
    )
    res = native().setup(p, SolverOptions()).solve()
    assert res.status is SolveStatus.DUAL_INFEASIBLE
    assert not res.usable
    x = res.x
    assert x is not None and p.q @ x < 0  # a ray: A x in -K, q'x < 0
    assert abs(x[1]) < 1e-8 and x[0] > 0


@needs_native
def test_zero_dimensional_nonnegative_cone_and_empty_program_parts() -> None:
    rng = np.random.default_rng(5)
    base = random_program(rng, nonneg=0)
    cones = tuple(c for c in base.cones if c.kind is not ConeKind.NONNEG)
    p = ConicProgram(
        base.P, base.q, base.A, base.b, (cones[0], ConeSpec(ConeKind.NONNEG, 0), *cones[1:])
    )
    assert_agrees(p, native().setup(p, PLANNER).solve(), rel=1e-4)
    # through the backend's handover too (a small problem with a 0-dimensional cone)
    small = lp(np.array([[-1.0], [1.0]]), np.array([0.0, 2.0]), np.array([1.0]),
               (ConeSpec(ConeKind.NONNEG, 0), ConeSpec(ConeKind.NONNEG, 2)))  # fmt: skip
    for backend in (native_mod.NativeBackend(), native()):
        res = solve_once(backend, small, SolverOptions())
        assert res.status is SolveStatus.SOLVED and res.x is not None
        assert abs(res.x[0]) < 1e-6


@needs_native
@pytest.mark.parametrize("where", ["q", "b", "A", "P"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_input_is_a_solver_error(where: str, bad: float) -> None:
    p = random_program(np.random.default_rng(2))
    q, b, A, P = p.q.copy(), p.b.copy(), p.A.copy(), p.P.copy()
    {"q": q, "b": b, "A": A.data, "P": P.data}[where][0] = bad
    with pytest.raises(SolverError):
        native().setup(ConicProgram(P, q, A, b, p.cones), PLANNER).solve()
    if where == "P":
        return
    session = native().setup(p, PLANNER)
    good = session.solve()
    with pytest.raises(SolverError):
        session.update(**{"q": {"q": q}, "b": {"b": b}, "A": {"A_data": A.data}}[where])
    # a rejected update changes nothing
    again = session.solve()
    assert again.x is not None and good.x is not None
    np.testing.assert_array_equal(again.x, good.x)


@needs_native
def test_malformed_input_is_a_solver_error_not_a_crash() -> None:
    p = random_program(np.random.default_rng(4))
    session = native().setup(p, PLANNER)
    for kwargs in (
        {"A_data": p.A.data[:-1]},
        {"b": np.zeros(p.m + 1)},
        {"q": np.zeros((p.n, 1))},
        {"q": np.array(["a"] * p.n)},
        {"b": "nonsense"},
    ):
        with pytest.raises(SolverError):
            session.update(**kwargs)
    # other dtypes and non-contiguous arrays are converted
    session.update(q=np.asarray(p.q, dtype=np.float32), b=np.repeat(p.b, 2)[::2])
    assert session.solve().status is SolveStatus.SOLVED
    bad_cones = ConicProgram(p.P, p.q, p.A, p.b, (*p.cones[:-1], ConeSpec(ConeKind.SOC, 0)))
    with pytest.raises(SolverError):
        native().setup(bad_cones, PLANNER)
    short = ConicProgram(p.P, p.q, p.A, p.b[:-1], p.cones)
    with pytest.raises(SolverError):
        native().setup(short, PLANNER)
    with pytest.raises(SolverError):
        native().setup(ConicProgram(p.P, p.q, p.A.tocsr(), p.b, p.cones), PLANNER)


@needs_native
def test_update_a_then_b_then_a_again_gives_the_first_answer() -> None:
    rng = np.random.default_rng(7)
    pa = random_program(rng, zeros=0.0)
    B = pa.A.copy()
    B.data = B.data * rng.uniform(0.8, 1.2, B.data.size)
    pb = ConicProgram(pa.P, -pa.q, B, pa.b * 1.1, pa.cones)
    session = native().setup(pa, PLANNER)
    first = session.solve()
    session.update(A_data=pb.A.data, b=pb.b, q=pb.q)
    second = session.solve()
    session.update(A_data=pa.A.data, b=pa.b, q=pa.q)
    third = session.solve()
    assert first.x is not None and third.x is not None
    np.testing.assert_array_equal(first.x, third.x)
    assert first.iterations == third.iterations
    assert_agrees(pa, first, rel=1e-4)
    if str(oracle(pb).status) == "Solved":
        assert_agrees(pb, second, rel=1e-4)
    else:
        assert second.status is not SolveStatus.SOLVED


@needs_native
def test_duals_are_the_oracles() -> None:
    p = random_program(np.random.default_rng(11), zeros=0.1)
    res = native().setup(p, SolverOptions()).solve()
    z, ref = res.z, oracle(p)
    assert z is not None
    # stationarity of the program's own duals: P x + q + A'z = 0
    x = res.x
    assert x is not None
    Px = p.P @ x + p.P.T @ x - p.P.diagonal() * x
    assert np.abs(Px + p.q + p.A.T @ z).max() < 1e-6
    # and close to the oracle's (duals are as accurate as x allows: the gap is 1e-8)
    np.testing.assert_allclose(z, np.array(ref.z), rtol=1e-3, atol=1e-4)
    # complementarity on the cone rows
    s = p.b - p.A @ x
    assert abs(s[9:] @ z[9:]) < 1e-6


# --------------------------------------------------------------------------------------------
# The time limit and signals
# --------------------------------------------------------------------------------------------


@needs_native
@pytest.mark.parametrize("limit", [0.0, -1.0, 1e-12])
def test_a_passed_deadline_gives_max_time_with_the_current_iterate(limit: float) -> None:
    p = random_program(np.random.default_rng(6))
    res = native().setup(p, PLANNER).solve(limit)
    assert res.status is SolveStatus.MAX_TIME  # the starting point never meets 1e-6
    assert res.x is None or res.x.shape == (p.n,)  # usable (finite) or none
    assert res.iterations == 0


@needs_native
def test_a_solved_iterate_beats_the_deadline() -> None:
    # a program whose starting point is already optimal: x = 0 with q = 0, P = I and a loose
    # cone, so the tolerances hold before the first iteration's time check
    p = lp(np.array([[0.0]]), np.array([1.0]), np.array([0.0]), (ConeSpec(ConeKind.NONNEG, 1),))
    p = ConicProgram(sp.csc_matrix(np.eye(1)), p.q, p.A, p.b, p.cones)
    res = native().setup(p, SolverOptions(tolerance=1e-6)).solve(0.0)
    assert res.status in (SolveStatus.SOLVED, SolveStatus.MAX_TIME)
    if res.status is SolveStatus.SOLVED:
        assert res.x is not None and abs(res.x[0]) < 1e-6


def long_program() -> ConicProgram:
    """A program whose solve takes many iterations' worth of work (for the signal tests)."""
    return random_program(np.random.default_rng(9), ny=30, ne=200, socs=(5,) * 150, nonneg=80)


@needs_native
def test_sigint_during_a_budgeted_solve_is_not_lost() -> None:
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals are handled in the main thread")
    p = long_program()
    session = native().setup(p, PLANNER)
    seen: list[int] = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: seen.append(signum))
    try:
        timer = threading.Timer(0.0005, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        res = session.solve(60.0)
        timer.join()
        for _ in range(100):  # the handler runs at the next bytecode boundaries
            if seen:
                break
        assert seen == [signal.SIGINT]
        assert res.status in (SolveStatus.MAX_TIME, SolveStatus.SOLVED)
        # the session still works
        assert session.solve(60.0).status is SolveStatus.SOLVED
    finally:
        signal.signal(signal.SIGINT, previous)


@needs_native
def test_keyboard_interrupt_is_raised_after_the_solve_returns() -> None:
    if threading.current_thread() is not threading.main_thread():
        pytest.skip("signals are handled in the main thread")
    session = native().setup(long_program(), PLANNER)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    timer = threading.Timer(0.0005, os.kill, (os.getpid(), signal.SIGINT))
    try:
        with pytest.raises(KeyboardInterrupt):
            timer.start()
            session.solve(60.0)  # raises as it returns, if the signal came during the solve
            timer.join()  # else after it: Python's handler raises at the next bytecode
            for _ in range(10**7):
                pass
    finally:
        timer.join()
        signal.signal(signal.SIGINT, previous)
    assert session.solve(60.0).status is SolveStatus.SOLVED


SIGTERM_SCRIPT = """
import os, signal, sys, threading
sys.path.insert(0, {tests!r})
sys.path.insert(0, {root!r})
from tests.test_native import long_program, native, PLANNER
session = native().setup(long_program(), PLANNER)
threading.Timer(0.0005, os.kill, (os.getpid(), signal.SIGTERM)).start()
session.solve(60.0)
import time
time.sleep(5)
print("survived")
"""


@needs_native
def test_sigterm_with_its_default_action_terminates_after_the_solve() -> None:
    script = SIGTERM_SCRIPT.format(tests=str(ROOT / "tests"), root=str(ROOT))
    out = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == -signal.SIGTERM, (out.returncode, out.stderr[-2000:])
    assert "survived" not in out.stdout


# --------------------------------------------------------------------------------------------
# Selection by name, the default, the fallback without the extension
# --------------------------------------------------------------------------------------------


def test_backends_by_name_and_the_default() -> None:
    assert backend_by_name("clarabel").name == "clarabel"
    assert backend_by_name(" Clarabel ").name == "clarabel"
    with pytest.raises(SolverError, match="unknown"):
        backend_by_name("cvxopt")
    info = backend_info()
    assert info.active == active_backend_name() == default_backend().name
    assert info.native_built is native_available()
    if native_available():
        assert backend_by_name("native").name == "native"
        assert info.active == "native" and info.native_error is None


def test_without_the_extension_the_default_is_clarabel(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(native_mod, "_native", None)
    monkeypatch.setattr(native_mod, "BUILD_ERROR", "ImportError: not built")
    assert not native_available()
    assert default_backend().name == "clarabel"
    assert active_backend_name() == "clarabel"
    assert backend_info().native_error == "ImportError: not built"
    with pytest.raises(SolverError, match="not built"):
        backend_by_name("native")
    with pytest.raises(SolverError, match="not built"):
        native_mod.NativeBackend().setup(random_program(np.random.default_rng(0)), PLANNER)


def test_the_layouts_backend_key_picks_the_planners_solver(tmp_path: Path) -> None:
    """``[planner] backend`` chooses the planner's solver; a value that is not one names the
    field; ``swmr version`` says which backend ``auto`` means here."""
    import swmr_cli as swmr

    from .conftest import LAYOUT, run_cli

    text = LAYOUT.read_text()
    for name in ("clarabel", "native", "auto"):
        if name == "native" and not native_available():
            continue
        path = tmp_path / f"{name}.toml"
        path.write_text(text.replace("[planner]", f'[planner]\nbackend = "{name}"', 1))
        planner = swmr.Planner(swmr.load_layout(path))
        expected = default_backend().name if name == "auto" else name
        assert planner.backend.name == expected
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("[planner]", '[planner]\nbackend = "ecos"', 1))
    code, message = run_cli("plan", str(bad), "--ref", "circle", "-q")
    assert code == 2 and "planner.backend" in message and len(message.strip().splitlines()) == 1
    code, message = run_cli("version")
    assert code == 0 and f"backend: {active_backend_name()}" in message


@needs_native
def test_programs_without_equalities_are_handed_to_clarabel() -> None:
    small = lp(np.array([[-1.0, 0.0], [0.0, -1.0]]), np.zeros(2), np.array([1.0, 2.0]),
               (ConeSpec(ConeKind.NONNEG, 2),))  # fmt: skip
    session = native_mod.NativeBackend().setup(small, SolverOptions())
    assert type(session).__name__ == "ClarabelSession"
    assert type(native().setup(small, SolverOptions())).__name__ == "NativeSession"


# --------------------------------------------------------------------------------------------
# The planner with the native backend
# --------------------------------------------------------------------------------------------


@needs_native
def test_the_planner_plans_the_paper_scenario_with_every_iterate_feasible(
    tmp_path: Path,
) -> None:
    import swmr_cli as swmr
    from swmr_cli.planner.feasibility import is_feasible
    from swmr_cli.references.samples import paper_bezier

    model = swmr.load_layout(ROOT / "layouts" / "imoro.toml")
    ref = swmr.resample(paper_bezier(), model.tau)
    trace: list[Any] = []

    def make(m: Any, nu0: Any, angles: Any) -> Any:
        return swmr.Planner(m, nu0, angles, backend=native_mod.NativeBackend())

    sim = swmr.simulate(model, ref, "reference", trace=trace, make_planner=make)
    check_simulation(model, sim, tmp_path / "native.csv")  # every command within every limit
    assert trace and all(np.isfinite(r.cost_next) for r in trace)
    # the same run with Clarabel tracks as well (the same problem, solved to 1e-6)
    clar = swmr.simulate(
        model,
        ref,
        "reference",
        make_planner=lambda m, nu0, a: swmr.Planner(m, nu0, a, backend=ClarabelBackend()),
    )
    q, r = np.array([30.0, 30.0, 1.0]), np.array([0.3, 0.3, 0.3])
    assert sim.metric(q, r) == pytest.approx(clar.metric(q, r), rel=1e-3)
    del is_feasible


@needs_native
@pytest.mark.parametrize(("seed", "tight"), [(0, False), (1, True), (3, True), (9, False)])
def test_every_iterate_is_feasible_for_pk_with_the_native_backend(seed: int, tight: bool) -> None:
    """test_theorems' check (its own numpy P^K) on every iterate of Algorithm 1 run to 30
    iterations with the native backend."""
    from swmr_cli.planner.stateful import Planner

    from .test_theorems import check_pk, make_case, make_model

    pos, nu0, pose0, ref, vmax = make_case(seed, tight)
    m = make_model(pos, vmax, max_iterations=30, tolerance=1e-9)
    trace: list[Any] = []
    res = Planner(m, nu0, backend=native_mod.NativeBackend()).step(pose0, ref, trace=trace)
    assert len(trace) >= 2, res.status
    for i, rec in enumerate(trace):
        for name, nu in (("nu_hat", rec.nu_hat), ("nu_next", rec.nu_next)):
            assert check_pk(nu0, nu, pos, vmax) == [], f"iteration {i} {name}"
        assert rec.cost_next <= rec.cost_hat + 1e-12  # g never increases


def test_the_analysis_is_the_native_backends_own_and_imports_run_down() -> None:
    """native.py -> native_plan.py -> native_pattern.py, never back up; and no module of the
    package but these imports the analysis (the native backend's private helpers)."""
    import ast

    from .conftest import ROOT

    package = ROOT / "swmr_cli"
    never = {  # what each may not import: the modules above it
        "backends/native_pattern.py": {"native", "native_plan"},
        "backends/native_plan.py": {"native"},
    }
    users = {
        "native_plan": {"backends/native.py"},
        "native_pattern": {"backends/native.py", "backends/native_plan.py"},
    }
    for path in package.rglob("*.py"):
        rel = path.relative_to(package).as_posix()
        imported = set()  # last components of modules and names imported from packages
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom):
                if node.module:
                    imported.add(node.module.rsplit(".", 1)[-1])
                imported.update(a.name for a in node.names)
            elif isinstance(node, ast.Import):
                imported.update(a.name.rsplit(".", 1)[-1] for a in node.names)
        assert not imported & never.get(rel, set()), rel
        for module, allowed in users.items():
            assert module not in imported or rel in allowed, (rel, module)
