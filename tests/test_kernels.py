"""The compiled kernels (swmr_cli/_kernels.c) and their Python twins give the same results.

Each kernel is called through the Python function that uses it, once with the extension and
once with ``kernels.compiled = None`` (the twin), on random inputs, non-finite entries and
boundary cases: the exact numbers must be equal bit for bit where the kernels claim so
(rollout, decision vector, relinearisation, finiteness, wheel speed, window bounds), the
verdicts equal elsewhere. The last tests check that the package runs without the extension.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from swmr_cli import kernels, load_layout, motion
from swmr_cli.errors import Inputs
from swmr_cli.planner.feasibility import is_feasible
from swmr_cli.planner.stateful import Planner
from swmr_cli.planner.states import check_window
from swmr_cli.program.iteration import decision_vector, relinearise
from swmr_cli.program.step import build_step
from swmr_cli.program.structure import build_structure, horizon_for
from swmr_cli.terms import Trajectory

ROOT = Path(__file__).resolve().parents[1]
LAYOUTS = sorted((ROOT / "layouts").glob("*.toml"))

pytestmark = pytest.mark.skipif(
    not kernels.available(), reason="the compiled kernels are not built (no C compiler)"
)


def both(monkeypatch: pytest.MonkeyPatch, f, *args):
    """f(*args) with the compiled kernels, then with the Python twins."""
    compiled = f(*args)
    with monkeypatch.context() as m:
        m.setattr(kernels, "compiled", None)
        twin = f(*args)
    return compiled, twin


def same(a, b) -> None:
    """Equal bit for bit (NaN included) and of the same shape."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    assert a.tobytes() == b.tobytes()


def awkward(rng: np.random.Generator, shape: tuple[int, ...], scale: float) -> np.ndarray:
    """Random values with some zeros, tiny and huge entries, and signed zeros."""
    v = scale * rng.normal(size=shape)
    mask = rng.random(shape)
    v[mask < 0.05] = 0.0
    v[(mask >= 0.05) & (mask < 0.08)] = -0.0
    v[(mask >= 0.08) & (mask < 0.1)] *= 1e-12
    return v


@pytest.mark.parametrize("plant", motion.PLANTS)
@pytest.mark.parametrize("seed", range(6))
def test_rollout_bit_for_bit(monkeypatch, plant, seed):
    rng = np.random.default_rng(seed)
    L = int(rng.integers(1, motion.SMALL + 1))
    pose0 = awkward(rng, (3,), 3.0)
    nus = awkward(rng, (L, 3), 2.0)
    if seed % 2:
        nus[:, 2] = 0.0  # straight lines: the arc's t == 0 branch
    a, b = both(monkeypatch, motion.rollout, pose0, nus, 0.01, plant)
    same(a, b)


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf, 1e308])
@pytest.mark.parametrize("plant", motion.PLANTS)
def test_rollout_non_finite(monkeypatch, plant, bad):
    nus = np.full((5, 3), 0.3)
    nus[2, 2] = bad
    a, b = both(monkeypatch, motion.rollout, np.zeros(3), nus, 0.01, plant)
    same(a, b)


def test_rollout_refused_input_falls_back(monkeypatch):
    nus = np.asfortranarray(np.full((4, 3), 0.2))[:, :]  # not C-contiguous: the Python runs
    nus32 = np.full((4, 3), 0.2, dtype=np.float32)
    for v in (nus, nus32):
        a, b = both(monkeypatch, motion.rollout, np.zeros(3), v, 0.01, "exact")
        same(a, b)


def _step(layout: Path, seed: int, **settings):
    m = load_layout(layout).with_settings(**settings)
    rng = np.random.default_rng(seed)
    nu0 = np.array([0.1, 0.0, 0.0]) + 0.02 * rng.normal(size=3)  # forward: every layout allows it
    pose0 = rng.normal(size=3)
    ref = pose0 + np.cumsum(0.005 * rng.normal(size=(m.K + 1, 3)), axis=0)
    h = horizon_for(m, nu0, pose0, ref)
    s = build_structure(m, h)
    dirs = Planner(m, nu0)._state.directions(None)
    return m, s, build_step(m, s, h, dirs), dirs, rng


@pytest.mark.parametrize("plant", motion.PLANTS)
@pytest.mark.parametrize("layout", LAYOUTS, ids=[p.stem for p in LAYOUTS])
def test_decision_and_relinearise_bit_for_bit(monkeypatch, layout, plant):
    m, s, step, _, rng = _step(layout, 3, prediction="exact", plant=plant)
    for trial in range(4):
        nu = np.tile(step.horizon.nu0, (m.K, 1)) + 0.3 * rng.normal(size=(m.K, 3))
        if trial == 3:
            nu[1, 2] = 0.0
        a, b = both(monkeypatch, decision_vector, m, step, nu)
        same(a, b)
        (A1, b1), (A2, b2) = both(monkeypatch, relinearise, m, s, step, nu)
        same(A1, A2)
        same(b1, b2)


def test_relinearise_non_finite(monkeypatch):
    m, s, step, _, _ = _step(LAYOUTS[0], 1, prediction="exact")
    nu = np.tile(step.horizon.nu0, (m.K, 1))
    nu[0, 2] = np.inf
    (A1, b1), (A2, b2) = both(monkeypatch, relinearise, m, s, step, nu)
    same(A1, A2)
    same(b1, b2)
    same(*both(monkeypatch, decision_vector, m, step, nu))


@pytest.mark.parametrize("layout", LAYOUTS, ids=[p.stem for p in LAYOUTS])
def test_is_feasible_same_verdict(monkeypatch, layout):
    m, _, step, dirs, rng = _step(layout, 5)
    hold = np.tile(step.horizon.nu0, (m.K, 1))
    verdicts = set()
    for scale in (0.0, 1e-3, 1e-2, 0.1, 1.0, 10.0):
        for _ in range(5):
            nu = hold + scale * rng.normal(size=hold.shape)
            a, b = both(monkeypatch, is_feasible, m, step, dirs, nu)
            assert a == b, (scale, nu)
            verdicts.add(a)
    assert verdicts == {True, False}, "the cases should reach both verdicts"
    for bad in (np.nan, np.inf, -np.inf):
        nu = hold.copy()
        nu[-1, 0] = bad
        assert both(monkeypatch, is_feasible, m, step, dirs, nu) == (False, False)
    # numpy's sum overflows to inf for large finite entries: the kernel sums alike
    big = np.full_like(hold, 1e308)
    assert both(monkeypatch, is_feasible, m, step, dirs, big) == (False, False)
    stopped = np.zeros_like(hold)  # every wheel stopped: the stopped-wheel rule
    a, b = both(monkeypatch, is_feasible, m, step, dirs, stopped)
    assert a == b


def test_wheel_speed_and_window_same(monkeypatch):
    from swmr_cli.constraints.wheel_speed import WheelSpeed

    m = load_layout(LAYOUTS[0])
    term = next(t for t in m.constraints if isinstance(t, WheelSpeed))
    rng = np.random.default_rng(7)
    limit = term.options.max
    for scale in (0.1 * limit, 0.5 * limit, 2 * limit):
        nu = scale * rng.normal(size=(m.K, 3))
        traj = Trajectory(nu, nu, nu, m.positions, m.tau)
        assert len(set(both(monkeypatch, term.satisfied, traj, 0.0))) == 1
    nu = np.zeros((m.K, 3))
    nu[2, 1] = np.nan
    traj = Trajectory(nu, nu, nu, m.positions, m.tau)
    assert both(monkeypatch, term.satisfied, traj, 0.0) == (False, False)
    # exactly at the limit: hypot of (limit, 0) is the limit, both keep it
    z = np.zeros((m.K, m.N, 2))
    z[1, 0, 0] = limit
    traj = Trajectory(nu * 0.0, nu, nu, m.positions, m.tau, z=z)
    assert both(monkeypatch, term.satisfied, traj, 0.0) == (True, True)

    ref = np.zeros((m.K + 1, 3))
    for pose in (np.zeros(3), np.array([0.0, np.nan, 0.0]), np.array([1e9, 0.0, 0.0])):

        def window(pose=pose):
            try:
                return check_window(pose, ref, m.K)
            except Exception as err:  # the same error both ways
                return str(err)

        a, b = both(monkeypatch, window)
        if isinstance(a, str):
            assert a == b
        else:
            same(a[0], b[0])
            same(a[1], b[1])


def test_wedge_qp_bit_for_bit(monkeypatch):
    """The wedge QP (the first iterate of a start from rest) from the kernel and from its
    numpy twin: the same minimiser bit for bit, or None from both, on the wedges of every
    shipped layout at random headings, random rows (zero and repeated ones among them, so
    that candidates tie), costs that hardly weigh a direction, and non-finite numbers."""
    from swmr_cli.planner.starts.wedge import wedge, wedge_qp

    rng = np.random.default_rng(23)
    models = [load_layout(p) for p in LAYOUTS]
    answers = {True: 0, False: 0}
    for trial in range(400):
        m = models[trial % len(models)]
        if trial % 4 == 3:  # rows of no layout, some zero, some repeated
            G = awkward(rng, (int(rng.integers(0, 9)), 3), 1.0)
            if G.shape[0] > 1:
                G[-1] = G[0]
        else:
            angles = rng.uniform(-np.pi, np.pi, m.N)
            if trial % 4 == 1:
                angles[:] = angles[0]  # aligned wheels: a wide face
            G = wedge(m, np.column_stack([np.cos(angles), np.sin(angles)]))
        L = rng.normal(size=(3, 3))
        P = L @ L.T + 0.1 * np.eye(3)
        if trial % 5 == 2:  # a cost blind to one direction but for the ridge
            F = rng.normal(size=(5, 3)) @ np.diag([1.0, 1.0, 0.0])
            P = F.T @ F + 1e-6 * np.eye(3)
        q = rng.normal(size=3) * 10.0 ** rng.uniform(-3, 3)
        free = None if trial % 3 == 0 else np.linalg.solve(P, -q)
        a, b = both(monkeypatch, wedge_qp, P, q, G, free)
        assert (a is None) == (b is None), trial
        if a is not None:
            same(a, b)
            answers[bool(np.any(a))] += 1
    assert answers[True] and answers[False]  # the apex and other candidates both won
    G = wedge(models[0], np.tile([1.0, 0.0], (models[0].N, 1)))
    for bad in (np.nan, np.inf):
        for where in ("P", "q", "G"):
            P, q, GG = np.eye(3), -np.ones(3), G.copy()
            {"P": P, "q": q, "G": GG}[where].flat[1] = bad
            assert both(monkeypatch, wedge_qp, P, q, GG, None) == (None, None)


def test_first_changed_same(monkeypatch):
    rng = np.random.default_rng(0)

    def changed(where: str | None, how: str):
        inputs = Inputs()
        arrays = [rng.normal(size=(4, 3)), rng.normal(size=5), np.arange(6.0).reshape(2, 3)]
        given = [inputs.give(f"a{i}", a) for i, a in enumerate(arrays)]
        pristine = np.arange(3.0)
        shared = pristine.copy()
        shared.flags.writeable = False
        inputs.share("s", shared, pristine)
        if where is not None:
            arr = shared if where == "s" else given[int(where[1])]
            arr.flags.writeable = True
            flat = arr.reshape(-1)
            if how == "nan":
                flat[0] = np.nan
            elif how == "negzero":
                arrays[0][...] = 0.0
                given[0].flags.writeable = True
                given[0][...] = -0.0  # equal as numbers, not as bytes: a change
            else:
                flat[-1] += 1e-300
        name = inputs.changed()
        return name, shared.tobytes() == pristine.tobytes()

    for where in (None, "a0", "a1", "a2", "s"):
        for how in ("tiny", "nan", "negzero"):
            state = rng.bit_generator.state
            a = changed(where, how)
            rng.bit_generator.state = state
            with monkeypatch.context() as m:
                m.setattr(kernels, "compiled", None)
                b = changed(where, how)
            assert a == b, (where, how)
            assert a[1], "a shared matrix is always put back"


def test_guarded_trajectory_copies_on_read_and_catches_changes():
    nu = np.ones((3, 3))
    traj = Trajectory(nu, lambda: nu * 2, lambda: nu * 3, np.zeros((2, 2)), 0.01, fixed_rows=1)
    inputs = Inputs()
    mine = traj.guarded(inputs)
    assert inputs.changed() is None  # nothing read, nothing copied
    assert mine.tau == 0.01 and mine.fixed_rows == 1
    assert mine.nu is mine.nu and not mine.nu.flags.writeable
    same(mine.u, nu * 2)
    same(mine.poses, nu * 3)
    mine.nu.flags.writeable = True
    mine.nu[0, 0] = 5.0
    assert inputs.changed() == "traj.nu"
    assert nu[0, 0] == 1.0


def _run(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT), **env},
        timeout=300,
    )


PLAN = """
import sys
import numpy as np
import swmr_cli as swmr
from swmr_cli import kernels
m = swmr.load_layout("layouts/imoro.toml")
print(kernels.available(), kernels.BUILD_ERROR)
p = swmr.Planner(m, np.zeros(3))
ref = np.zeros((m.K + 1, 3)); ref[:, 0] = np.linspace(0, 0.05, m.K + 1)
r = p.step(np.zeros(3), ref)
print(np.asarray(r.nu).tobytes().hex())
"""

BLOCK = """
import importlib.abc, sys
class Block(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name == "swmr_cli._kernels":
            raise ModuleNotFoundError(f"No module named {name!r}")
sys.meta_path.insert(0, Block())
"""


def test_disabled_and_missing_extension_plan_alike():
    """SWMR_KERNELS=0 and a build without the extension run the Python twins, with the
    same plan as the compiled kernels."""
    built = _run(PLAN)
    disabled = _run(PLAN, SWMR_KERNELS="0")
    missing = _run(BLOCK + PLAN)
    for r in (built, disabled, missing):
        assert r.returncode == 0, r.stderr
    assert built.stdout.splitlines()[0] == "True None"
    assert disabled.stdout.splitlines()[0] == "False disabled by SWMR_KERNELS=0"
    assert missing.stdout.splitlines()[0].startswith("False ModuleNotFoundError")
    plans = {r.stdout.splitlines()[1] for r in (built, disabled, missing)}
    assert len(plans) == 1


def test_version_says_whether_the_kernels_are_in_use():
    """``swmr version`` names the kernels in use: compiled, or Python with the reason."""
    cmd = [sys.executable, "-m", "swmr_cli", "version"]
    built = subprocess.run(cmd, capture_output=True, text=True, check=True)
    disabled = subprocess.run(
        cmd, capture_output=True, text=True, check=True, env={**os.environ, "SWMR_KERNELS": "0"}
    )
    assert "kernels: compiled" in built.stdout
    assert "kernels: Python (disabled by SWMR_KERNELS=0)" in disabled.stdout
