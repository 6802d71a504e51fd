"""``module_force``'s inner set about a feasible iterate (``ModuleForce.about``, docs/theory.md
"Module forces"): the iterate is in it, and every point of it (the anchor's segments to it,
points on its boundary found by bisection along random directions) has a split within the
limit, by the proof's own split and by the audit's smallest max module force.

The wrenches are computed here from the documented discretisation (tests/test_module_force.py's
``own_wrenches``), the force test is the audit's (``swmr_cli/audit/forces.py``).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest

from swmr_cli.audit.forces import smallest_max_force
from swmr_cli.constraints.module_force import SET_TIGHTEN, ModuleForce, ModuleForceOptions
from swmr_cli.expressions import Cone, Horizon
from swmr_cli.planner.forces import force_model

from .test_module_force import TAU, own_wrenches, random_positions

K = 6


def all_wrenches(nu0: np.ndarray, nu: np.ndarray, mass: float, moi: float, J: int) -> np.ndarray:
    """The K steps' wrenches, then the braking profile's A and A + C from nu^K (J steps)."""
    end = nu[-1]
    A = -np.array([mass * end[0], mass * end[1], moi * end[2]]) / (J * TAU)
    C = mass * end[2] * np.array([-end[1], end[0], 0.0])
    return np.vstack([own_wrenches(nu0, nu, mass, moi), A, A + C])


def inside(cones: list[Cone], x: np.ndarray, tol: float = 0.0) -> bool:
    """x meets every second-order cone of the blocks (t >= ||rest|| - tol)."""
    for cone in cones:
        v = cone.expr.value(x).reshape(-1, cone.dim)
        if not np.all(v[:, 0] - np.linalg.norm(v[:, 1:], axis=1) >= -tol):
            return False
    return True


def setting(seed: int) -> tuple[ModuleForce, Horizon, np.ndarray, float]:
    """A random layout and robot, a turning iterate and a limit just above its need (so that
    some wrenches have little slack): the term, the horizon, the iterate, the limit [N]."""
    rng = np.random.default_rng(seed)
    pos = random_positions(rng)
    mass, moi = rng.uniform(20.0, 60.0), rng.uniform(0.5, 5.0)
    nu0 = np.array([rng.uniform(-2, 2), rng.uniform(-2, 2), rng.uniform(-4, 4)])
    nu = nu0 + np.cumsum(rng.normal(scale=[0.03, 0.03, 0.08], size=(K, 3)), axis=0)
    options = ModuleForceOptions(mass=mass, moi=moi, max_force=1.0)
    probe = ModuleForce(options, pos, [f"w{i}" for i in range(len(pos))])
    J = probe.brake_steps(TAU)
    need = smallest_max_force(pos, all_wrenches(nu0, nu, mass, moi, J)).value.max()
    cap = float(need * rng.uniform(1.001, 1.2))
    term = ModuleForce(options.model_copy(update={"max_force": cap}), pos, probe.wheel_names)
    return term, Horizon(K, TAU, pos, nu0, np.zeros(3), np.zeros((K + 1, 3))), nu, cap


def assert_has_split(term: ModuleForce, h: Horizon, nu_hat: np.ndarray, nu: np.ndarray) -> None:
    """The proof's split F-hat + S (w - w-hat) makes nu's wrenches within the set's limit, and
    the audit's smallest max force is within it too."""
    o = term.options
    J = term.brake_steps(TAU)
    w = all_wrenches(h.nu0, nu, o.mass, o.moi, J)
    w_hat = all_wrenches(h.nu0, nu_hat, o.mass, o.moi, J)
    limit = term.max_force * (1.0 - SET_TIGHTEN)
    F_hat = term.forces.optimal_split(w_hat).forces
    assert np.all(np.hypot(F_hat[..., 0], F_hat[..., 1]) <= limit)  # the anchor's own
    audit = smallest_max_force(h.positions, w).value
    assert np.all(audit <= limit * (1 + 1e-9)), (audit.max(), limit)


@pytest.mark.parametrize("seed", range(8))
def test_the_iterate_is_in_its_set_and_every_point_of_the_set_has_a_split(seed: int) -> None:
    term, h, nu_hat, _cap = setting(seed)
    cones = list(term.about(h, nu_hat) or [])
    assert [c.kind for c in cones] == ["soc", "soc"]
    x_hat = np.concatenate([nu_hat.ravel(), np.zeros(3 * K)])
    assert inside(cones, x_hat)
    rng = np.random.default_rng(100 + seed)
    hit_boundary = 0
    for _ in range(12):
        d = rng.normal(size=3 * K) * np.tile([1.0, 1.0, 3.0], K)
        d = np.concatenate([d, np.zeros(3 * K)])
        hi = 1e-3
        while inside(cones, x_hat + hi * d) and hi < 1e6:
            hi *= 2.0
        lo = 0.0
        for _ in range(60):  # the boundary along d, from inside
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if inside(cones, x_hat + mid * d) else (lo, mid)
        hit_boundary += hi < 1e6
        for s in (lo, 0.5 * lo, rng.uniform(0.0, lo)):
            nu = (x_hat + s * d)[: 3 * K].reshape(K, 3)
            assert_has_split(term, h, nu_hat, nu)
    assert hit_boundary == 12  # the set is bounded along every direction tried


@pytest.mark.parametrize("seed", range(4))
def test_the_proofs_split_makes_the_wrench_within_the_limit(seed: int) -> None:
    """At a boundary point the cones' forces plus S_i R (R the bilinear rest) are a split of
    the exact wrench (M F = w) with every module within the limit: the proof, numerically."""
    term, h, nu_hat, _cap = setting(seed)
    cones = list(term.about(h, nu_hat) or [])
    o = term.options
    J = term.brake_steps(TAU)
    fm = force_model(h.positions)
    x_hat = np.concatenate([nu_hat.ravel(), np.zeros(3 * K)])
    rng = np.random.default_rng(7 + seed)
    limit = term.max_force * (1.0 - SET_TIGHTEN)
    for _ in range(8):
        d = np.concatenate([rng.normal(size=3 * K), np.zeros(3 * K)])
        lo, hi = 0.0, 1.0
        while inside(cones, x_hat + hi * d):
            hi *= 2.0
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if inside(cones, x_hat + mid * d) else (lo, mid)
        x = x_hat + lo * d
        nu = x[: 3 * K].reshape(K, 3)
        F_lin = cones[0].expr.value(x).reshape(-1, 3)[:, 1:].reshape(K + 2, -1)  # o + S lin
        w = all_wrenches(h.nu0, nu, o.mass, o.moi, J)
        # the rest R = w - lin: m d-omega J d-v at each wrench's linearisation point
        F = F_lin + (w - fm.wrench(F_lin.reshape(K + 2, -1, 2))) @ fm.lstsq.T
        np.testing.assert_allclose(fm.wrench(F.reshape(K + 2, -1, 2)), w, atol=1e-9 * o.mass)
        size = np.hypot(F.reshape(-1, 2)[:, 0], F.reshape(-1, 2)[:, 1])
        assert size.max() <= limit * (1 + 1e-12), (size.max(), limit)
        assert math.isfinite(size.max())


def test_a_hook_that_returns_none_gets_its_periods_blocks_back(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Algorithm 1 writes the hook's blocks over the period's every iteration; in an iteration
    whose hook returns None the subproblem has the period's blocks (cones(h)), not the last
    iteration's set."""
    from swmr_cli.model.build import build_model
    from swmr_cli.model.config import parse_config
    from swmr_cli.planner import algorithm1
    from swmr_cli.planner.stateful import Planner

    from .test_module_force import GOOD, SQUARE, layout, reference

    inner = ModuleForce.about
    said: list[bool] = []

    def sometimes(self: ModuleForce, h: Horizon, nu_hat: np.ndarray) -> list[Cone] | None:
        said.append(len(said) % 2 == 1)  # every second call: None
        return None if said[-1] else list(inner(self, h, nu_hat) or [])

    seen: list[tuple[bool, bool]] = []
    about = algorithm1._Subproblems.about

    def recorded(self: algorithm1._Subproblems, nu_hat: np.ndarray) -> Any:
        out = about(self, nu_hat)
        A_data, b, _q = out
        ((_t, metas),) = self.hooks
        same = all(
            np.array_equal(A_data[m.positions], self.step.A_data[m.positions])
            and np.array_equal(
                b[m.row0 : m.row0 + m.b_size], self.step.b[m.row0 : m.row0 + m.b_size]
            )
            for m in metas
        )
        seen.append((said[-1], same))
        return out

    monkeypatch.setattr(ModuleForce, "about", sometimes)
    monkeypatch.setattr(algorithm1._Subproblems, "about", recorded)
    # first_order: A is sent once per period (an exact prediction rebuilds it every iteration)
    config = layout(SQUARE, GOOD, max_iterations=4, prediction="first_order")
    model = build_model(parse_config(config, "t"))
    planner = Planner(model)
    ref = reference(np.random.default_rng(3), 30)
    pose = np.zeros(3)
    for k in range(12):
        planner.step(pose, ref[k : k + model.K + 1])
    assert any(none for none, _ in seen) and any(not none for none, _ in seen)
    assert all(same for none, same in seen if none)
    assert not any(same for none, same in seen if not none)
