"""The paper's scenario (Section IV-A): figures of Table II and zero violations."""

from __future__ import annotations

import numpy as np
import pytest

from swmr_cli.closed_loop import Simulation, simulate
from swmr_cli.model.build import Model
from swmr_cli.references.samples import paper_bezier, resample

Q = np.array([30.0, 30.0, 1.0])
R = np.array([0.3, 0.3, 0.3])


@pytest.fixture(scope="module")
def runs(imoro: Model) -> dict[int, Simulation]:
    samples = resample(paper_bezier(), imoro.tau)
    return {
        it: simulate(imoro.with_settings(max_iterations=it), samples, "reference") for it in (1, 3)
    }


def test_hundred_steps(runs: dict[int, Simulation]) -> None:
    assert runs[1].t.size == 101
    assert np.isclose(runs[1].t[-1], 1.0)


@pytest.mark.parametrize("it", [1, 3])
def test_no_violation(runs: dict[int, Simulation], imoro: Model, it: int) -> None:
    sim = runs[it]
    assert np.max(np.abs(sim.rates)) <= imoro.steer_rate
    d = imoro.positions
    zx = sim.nu[:, 0:1] - sim.nu[:, 2:3] * d[:, 1]
    zy = sim.nu[:, 1:2] + sim.nu[:, 2:3] * d[:, 0]
    assert np.max(np.hypot(zx, zy)) <= 5.0


def test_metric_one_iteration(runs: dict[int, Simulation]) -> None:
    assert runs[1].metric(Q, R) <= 25.16  # the paper's figure for 1 iteration


def test_metric_three_iterations(runs: dict[int, Simulation]) -> None:
    m1, m3 = runs[1].metric(Q, R), runs[3].metric(Q, R)
    assert m3 <= 13.36  # the paper's figure after two refinements
    assert m3 < m1  # refinement helps (Theorem 2 in closed loop)


def test_metric_definition(runs: dict[int, Simulation]) -> None:
    sim = runs[1]
    e = sim.poses[1:] - sim.reference[1:]
    u = np.diff(sim.nu, axis=0)
    by_hand = sum(e[k] @ np.diag(Q) @ e[k] + u[k] @ np.diag(R) @ u[k] for k in range(100))
    assert np.isclose(sim.metric(Q, R), by_hand)


def test_tracks_reference(runs: dict[int, Simulation]) -> None:
    err = np.hypot(*(runs[3].poses[:, :2] - runs[3].reference[:, :2]).T)
    assert np.mean(err) < 0.05
