"""Faults injected at the solver boundary and in plugin numbers, driven through the closed loop:
every emitted command passes the audit and every status says what happened."""

from __future__ import annotations

import math
import re
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import swmr_cli as swmr
from swmr_cli.backends import default_backend
from swmr_cli.backends.faults import Fault, FaultBackend
from swmr_cli.errors import PluginError
from swmr_cli.expressions import Horizon, nonneg, soc
from swmr_cli.model.build import Model
from swmr_cli.references.samples import paper_bezier
from swmr_cli.terms import ConstraintTerm, Evaluation, Trajectory

from .conftest import check_simulation, imoro_variant, patch_planner

ROOT = Path(__file__).resolve().parents[1]


def _run(model: Model, backend: FaultBackend, start: str = "reference") -> swmr.Simulation:
    ref = swmr.resample(paper_bezier(), model.tau)

    def make(m: Model, nu0: np.ndarray, angles: np.ndarray | None) -> swmr.Planner:
        return swmr.Planner(m, nu0, angles, backend=backend)

    return swmr.simulate(model, ref, start, make_planner=make)


EXPECTED = {
    Fault.RAISE: "raised",
    Fault.PANIC: "raised",
    Fault.NAN: "bad_answer",
    Fault.WRONG_LENGTH: "bad_answer",
}


@pytest.mark.parametrize("fault", list(Fault))
@pytest.mark.parametrize("start", ["reference", "rest"])
def test_every_fault_gives_audited_commands_and_honest_statuses(
    imoro: Model, fault: Fault, start: str, tmp_path: Path
) -> None:
    every_third = FaultBackend(
        default_backend(), lambda call: fault if call % 3 == 0 else None, delay=2e-3
    )
    model = imoro.with_settings(time_budget_ms=5.0) if fault is Fault.SLOW else imoro
    sim = _run(model, every_third, start)
    assert every_third.injected  # faults did happen
    check_simulation(model, sim, tmp_path / "plan.csv")  # every command within every limit
    parsed = [swmr.Status.parse(s) for s in sim.status[1:]]
    assert all(s.feasible_command for s in parsed)
    failed = [s for s in parsed if s.outcome is swmr.Outcome.SOLVER_FAILED]
    if fault in EXPECTED:
        assert failed and {s.detail for s in failed} == {EXPECTED[fault]}
    else:  # the answer is checked exactly: garbage is rejected, a cut answer may be used
        assert not failed
    # the robot still follows the reference
    err = np.hypot(*(sim.poses[:, :2] - sim.reference[:, :2]).T)
    assert err.max() < 0.5


def test_garbage_answers_are_rejected_by_the_exact_check(imoro: Model) -> None:
    backend = FaultBackend(default_backend(), lambda call: Fault.GARBAGE, seed=1)
    sim = _run(imoro, backend)
    parsed = [swmr.Status.parse(s) for s in sim.status[1:]]
    kinds = Counter(s.outcome for s in parsed)
    # no garbage answer of Algorithm 1 is ever accepted: the warm start stands until standing
    # still is cheaper; at rest a small problem's garbage is refused unless it happens to be
    # a feasible point of its problem (then the robot turns toward it or stays: still safe)
    accepted = {swmr.Outcome.CONVERGED, swmr.Outcome.MAX_ITERATIONS, swmr.Outcome.BACKOFF}
    assert not set(kinds) & accepted, kinds
    assert {s.detail for s in parsed if s.outcome is swmr.Outcome.SOLVER_FAILED} <= {"bad_answer"}
    assert kinds[swmr.Outcome.KEPT] > 0


def test_a_blocking_solver_overruns_the_budget_and_says_so(imoro: Model) -> None:
    model = imoro.with_settings(time_budget_ms=2.0, max_iterations=3)
    blocking = FaultBackend(
        default_backend(), lambda call: Fault.SLOW, delay=6e-3, honour_limit=False
    )
    ref = swmr.resample(paper_bezier(), model.tau)
    nu0 = (ref[1, 1:4] - ref[0, 1:4]) / model.tau
    planner = swmr.Planner(model, nu0, backend=blocking)
    pose = ref[0, 1:4].copy()
    for k in range(5):
        res = planner.step(pose, swmr.window(ref, k, model.K))
        assert res.over_budget and res.solve_ms > 2.0
        parsed = swmr.Status.parse(res.status)
        # the overrun is named, unless the period ended in a stop (a stop's status wins)
        assert parsed.detail == "overrun" or parsed.outcome is swmr.Outcome.STOP, res.status
        assert res.iterations <= 1  # no second subproblem starts after the deadline
        pose = swmr.integrate(pose, res.nu[0], model.tau)


def test_a_solver_that_always_raises_is_named_in_every_period(imoro: Model, tmp_path: Path) -> None:
    backend = FaultBackend(default_backend(), lambda call: Fault.RAISE)
    sim = _run(imoro, backend, start="rest")
    check_simulation(imoro, sim, tmp_path / "plan.csv")
    parsed = [swmr.Status.parse(s) for s in sim.status[1:]]
    optimised = {swmr.Outcome.CONVERGED, swmr.Outcome.MAX_ITERATIONS, swmr.Outcome.BACKOFF}
    assert not {s.outcome for s in parsed} & optimised  # nothing claims a solve it never had
    failed = [s for s in parsed if s.outcome is swmr.Outcome.SOLVER_FAILED]
    assert len(failed) > len(parsed) // 2 and {s.detail for s in failed} == {"raised"}
    # at rest, a held velocity that needs the solver (a tight wheel limit) is named too
    tight = imoro_variant([{"type": "wheel_speed", "max": 0.3}])
    sim = _run(tight, FaultBackend(default_backend(), lambda call: Fault.RAISE), start="rest")
    assert str(swmr.Status.parse(sim.status[1])) == "rest:solver_failed:raised"


# -- plugin numbers ----------------------------------------------------------------------------
class _Bad(ConstraintTerm):
    """A keep-in y <= 1 whose numbers can be spoiled in chosen ways."""

    mode = "ok"
    time_varying = True

    def cones(self, h: Horizon) -> list[Any]:
        expr = 1.0 - h.poses()[1::3]
        if self.mode == "nan_c":
            expr = expr + np.full(expr.size, math.nan)
        if self.mode == "inf_m":
            expr = math.inf * expr
        if self.mode == "narrow":
            from swmr_cli.expressions import Affine

            expr = Affine(expr.M[:, :-1], expr.c)
        if self.mode == "soc_nan":
            return [soc(0.0 * h.nu(1)[0:1] + math.nan, h.nu(1)[1:3])]
        return [nonneg(expr)]

    def evaluate(self, traj: Trajectory) -> list[Evaluation]:
        used = traj.poses[:, 1].copy()
        if self.mode == "eval_nan":
            used[:] = math.nan
        if self.mode == "eval_shape":
            used = used[:-1]
        return [Evaluation("bad", used, 1.0, "m")]


def _with_bad(imoro: Model, mode: str, varying: bool = True) -> Model:
    cls = type(f"Bad_{mode}", (_Bad,), {"mode": mode, "time_varying": varying})
    term = cls(cls.Options(), imoro.positions, imoro.wheel_names)
    return imoro.with_settings(
        constraints=(*imoro.constraints, term),
        constraint_refs=(*imoro.constraint_refs, ("constraints[1]", "plugin 'bad' from fake 1")),
    )


@pytest.mark.parametrize(
    ("mode", "says"),
    [
        ("nan_c", "NaN or infinite entry in its c"),
        ("inf_m", "NaN or infinite entry in its M"),
        ("narrow", "columns"),
        ("soc_nan", "NaN or infinite"),
    ],
)
@pytest.mark.parametrize("varying", [True, False])
def test_plugin_cones_with_bad_numbers_are_refused(
    imoro: Model, mode: str, says: str, varying: bool
) -> None:
    model = _with_bad(imoro, mode, varying)
    with pytest.raises(PluginError, match=says) as err:
        swmr.Planner(model)
    assert "plugin 'bad' from fake 1" in err.value.message
    assert err.value.field == "constraints[1]"


@pytest.mark.parametrize("mode", ["eval_nan", "eval_shape"])
def test_plugin_evaluations_get_one_verdict_from_plan_and_check(
    imoro: Model, mode: str, tmp_path: Path
) -> None:
    from swmr_cli.audit.checks import audit as run_audit
    from swmr_cli.audit.planfile import load_plan
    from swmr_cli.outputs import atomic_write
    from swmr_cli.plans.writer import plan_csv

    model = _with_bad(imoro, mode)
    ref = swmr.resample(paper_bezier(), model.tau)
    with pytest.raises(PluginError, match="evaluate") as planned:
        swmr.simulate(model, ref, "reference")
    good = swmr.simulate(imoro, ref, "reference")
    path = tmp_path / "plan.csv"
    atomic_write(path, plan_csv(good, imoro.wheel_names))
    with pytest.raises(PluginError, match="evaluate") as checked:
        run_audit(model, load_plan(path))
    assert planned.value.field == checked.value.field == "constraints[1]"


def test_plugin_calling_sys_exit_is_a_plugin_error(imoro: Model) -> None:
    class Exiting(_Bad):
        def cones(self, h: Horizon) -> list[Any]:
            raise SystemExit(0)

    term = Exiting(Exiting.Options(), imoro.positions, imoro.wheel_names)
    model = imoro.with_settings(constraints=(*imoro.constraints, term))
    with pytest.raises(PluginError, match="SystemExit"):
        swmr.Planner(model)


@pytest.mark.parametrize("where", ["cones", "satisfied"])
def test_sigterm_inside_plugin_code_unwinds_and_blames_no_plugin(imoro: Model, where: str) -> None:
    """SIGTERM becomes errors.Terminated (cli's handler); arriving while a plugin runs, it goes
    through the plugin wrappers (building the program, the exact check) instead of becoming
    a PluginError, so the process exits 143 and removes its temporary files."""
    from swmr_cli.errors import Terminated

    class Stopped(_Bad):
        def cones(self, h: Horizon) -> list[Any]:
            if where == "cones":
                raise Terminated(143)
            return []

        def satisfied(self, traj: Any, margin: float) -> bool:
            raise Terminated(143)

    term = Stopped(Stopped.Options(), imoro.positions, imoro.wheel_names)
    model = imoro.with_settings(constraints=(*imoro.constraints, term))
    ref = swmr.resample(paper_bezier(), model.tau)
    with pytest.raises(Terminated):
        swmr.simulate(model, ref, "reference")


def test_plan_mostly_failed_warns_and_exits_1(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    from typer.testing import CliRunner

    import swmr_cli.planner.stateful
    from swmr_cli.cli import app

    def raising() -> FaultBackend:
        return FaultBackend(default_backend(), lambda call: Fault.RAISE)

    monkeypatch.setattr(swmr_cli.planner.stateful, "default_backend", raising)
    out = tmp_path / "plan.csv"
    args = [
        "plan",
        str(ROOT / "layouts" / "imoro.toml"),
        "--ref",
        str(ROOT / "examples" / "paper_bezier.csv"),
    ]
    res = CliRunner().invoke(app, [*args, "-o", str(out), "-q"])
    assert res.exit_code == 1, res.output
    found = re.search(r"solver failed in (\d+) of 100 periods", " ".join(res.output.split()))
    assert found and int(found.group(1)) > 50, res.output
    assert out.exists()  # the plan is written (every command is feasible), and checks
    res = CliRunner().invoke(app, ["check", str(ROOT / "layouts" / "imoro.toml"), str(out)])
    assert res.exit_code == 0, res.output


def test_standing_outside_a_keep_in_at_rest_is_infeasible(imoro: Model) -> None:
    """At rest, staying put is a command like any other: when it breaks a term the period is
    infeasible, not a solver failure or an idle rest."""
    model = _with_bad(imoro, "ok")  # keep-in y <= 1
    ref = np.zeros((model.K + 1, 3))
    ref[:, 1] = 1.5  # the reference stands outside too
    res = swmr.Planner(model).step(np.array([0.0, 1.5, 0.0]), ref)
    assert res.status.startswith("infeasible:stop"), res.status


def test_turning_because_the_drive_problem_failed_says_why(
    imoro: Model, monkeypatch: pytest.MonkeyPatch
) -> None:
    # wheels parked in an X: the drive problem (wheels within delta/2 of their angles) is
    # solved exactly without a solver, so turning takes no conic problem at all ...
    angles = np.arctan2(imoro.positions[:, 1], imoro.positions[:, 0])
    ref = np.zeros((imoro.K + 1, 3))
    ref[:, 0] = np.linspace(0.0, 0.06, imoro.K + 1)
    backend = FaultBackend(default_backend(), lambda call: Fault.RAISE)
    res = swmr.Planner(imoro, np.zeros(3), angles, backend=backend).step(np.zeros(3), ref)
    assert res.status == "turn:turning" and backend.calls == 0, res.status
    # ... unless its answer breaks a term: then it is a conic problem; make every solve raise
    patch_planner(monkeypatch, "wedge_qp", lambda *args: None)
    backend = FaultBackend(default_backend(), lambda call: Fault.RAISE)
    res = swmr.Planner(imoro, np.zeros(3), angles, backend=backend).step(np.zeros(3), ref)
    assert res.status == "turn:turning:raised", res.status
