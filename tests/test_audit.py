"""``swmr check``'s engine: a planner's plan passes, every kind of fault is caught and located."""

from __future__ import annotations

import ast
import csv
import json
import math
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from swmr_cli.audit.checks import audit
from swmr_cli.audit.planfile import PlanData, load_plan
from swmr_cli.audit.report import TABLE_COLUMNS, CheckResult, Report
from swmr_cli.closed_loop import simulate
from swmr_cli.errors import PlanError
from swmr_cli.model.build import Model
from swmr_cli.plans.writer import write_plan_csv
from swmr_cli.references.samples import paper_bezier, resample
from swmr_cli.terms import ConstraintTerm, Evaluation, Trajectory

Cols = dict[str, np.ndarray]


# ---------------------------------------------------------------------------------------------
# helpers (the tests' own formulas)
# ---------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def plan_file(imoro: Model, tmp_path_factory: pytest.TempPathFactory) -> Path:
    sim = simulate(imoro, resample(paper_bezier(), imoro.tau), "reference")
    path = tmp_path_factory.mktemp("audit") / "plan.csv"
    write_plan_csv(path, sim, imoro.wheel_names)
    return path


@pytest.fixture(scope="module")
def planned(plan_file: Path) -> PlanData:
    return load_plan(plan_file)


def cols_of(plan: PlanData) -> Cols:
    return {k: v.copy() for k, v in plan.columns.items()}


def with_cols(cols: Cols, path: str = "mutated.csv") -> PlanData:
    return PlanData(path=path, columns=cols)


def find(report: Report, check: str, wheel: str | None = None) -> CheckResult:
    hits = [c for c in report.checks if c.check == check and c.wheel == wheel]
    assert len(hits) == 1, (check, wheel, [(c.check, c.wheel) for c in report.checks])
    return hits[0]


def failing(report: Report) -> set[tuple[str, str | None]]:
    return {(c.check, c.wheel) for c in report.checks if c.violations}


def rebuild(cols: Cols, model: Model) -> Cols:
    """Make speed, rate and pose columns consistent again with nu, the angles and t."""
    out = dict(cols)
    t = cols["t"]
    vx, vy, om = cols["vx"], cols["vy"], cols["omega"]
    for name, (dx, dy) in zip(model.wheel_names, model.positions, strict=True):
        a = cols[f"{name}_angle"]
        out[f"{name}_speed"] = (vx - om * dy) * np.cos(a) + (vy + om * dx) * np.sin(a)
        out[f"{name}_rate"] = np.concatenate([[0.0], np.diff(a) / np.diff(t)])
    x, y, psi = [cols["x"][0]], [cols["y"][0]], [cols["psi"][0]]
    for i in range(t.size - 1):
        h = t[i + 1] - t[i]
        c, s = math.cos(psi[-1]), math.sin(psi[-1])
        x.append(x[-1] + h * (c * vx[i] - s * vy[i]))
        y.append(y[-1] + h * (s * vx[i] + c * vy[i]))
        psi.append(psi[-1] + h * om[i])
    out["x"], out["y"], out["psi"] = np.array(x), np.array(y), np.array(psi)
    return out


def minimal(vel: Sequence[tuple[float, float, float]], tau: float = 0.01) -> PlanData:
    """A plan with only k,t,vx,vy,omega."""
    v = np.array(vel, dtype=float)
    n = v.shape[0]
    cols = {"k": np.arange(n, dtype=float), "t": tau * np.arange(n)}
    cols |= {"vx": v[:, 0], "vy": v[:, 1], "omega": v[:, 2]}
    return with_cols(cols, "minimal.csv")


def write_csv(path: Path, header: Sequence[str], rows: Sequence[Sequence[object]]) -> Path:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)
    return path


MINI_HEADER = ["k", "t", "vx", "vy", "omega"]
MINI_ROWS = [[0, 0.0, 1.0, 0.0, 0.0], [1, 0.01, 1.0, 0.0, 0.0], [2, 0.02, 1.0, 0.0, 0.0]]


# ---------------------------------------------------------------------------------------------
# a planner's plan passes
# ---------------------------------------------------------------------------------------------


def test_planner_plan_passes(imoro: Model, planned: PlanData) -> None:
    report = audit(imoro, planned)
    assert report.ok, report.rows()
    # one note, naming the integrator of the planner's plant (the default: exact)
    assert report.integrator == "exact"
    assert [n.split(":")[0] for n in report.notes] == [
        "poses follow the SE(2) exponential (plant exact)"
    ]
    kinds = {c.check for c in report.checks}
    assert kinds == {"alignment", "rate_column", "steering_rate", "wheel_speed", "pose"}
    for check in ("alignment", "rate_column", "steering_rate", "wheel_speed"):
        for name in imoro.wheel_names:
            res = find(report, check, name)
            assert res.first_violation is None and not res.derived
    assert find(report, "alignment", "fl").rows == planned.n_rows == 101
    assert find(report, "steering_rate", "fl").rows == 100
    assert find(report, "pose").rows == 100
    # the planner does use the limits (the checks are not vacuous)
    assert find(report, "steering_rate", "fr").worst_percent == pytest.approx(100, abs=0.01)
    assert find(report, "wheel_speed", "fl").worst_percent == pytest.approx(100, abs=0.01)
    assert planned.text["status"][0] == "start:given"


def test_report_forms(imoro: Model, planned: PlanData) -> None:
    report = audit(imoro, planned)
    data = json.loads(json.dumps(report.to_dict(), allow_nan=False))
    assert data["ok"] is True and data["plan"] == planned.path
    assert len(data["checks"]) == len(report.checks)
    first = data["checks"][0]
    assert set(first) >= {"check", "wheel", "rows", "violations", "worst_percent"}
    assert set(first) >= {"first_violation"}
    rows = report.rows()
    assert len(rows) == len(report.checks)
    assert all(len(r) == len(TABLE_COLUMNS) and all(isinstance(c, str) for c in r) for r in rows)


def test_the_audit_imports_only_its_allow_list() -> None:
    """The wall between planner and audit: every file of swmr_cli/audit/ imports, of the
    package, only errors, terms, planformat and the audit's own files (an audit that reused
    the planner's formulas could not catch their mistakes); a type-checking import of the
    model's class, for annotations, is allowed."""
    allowed = {"errors", "terms", "planformat"}
    folder = Path(__file__).resolve().parents[1] / "swmr_cli" / "audit"
    files = sorted(folder.glob("*.py"))
    assert len(files) >= 5
    for path in files:
        tree = ast.parse(path.read_text())
        checked = [n for n in tree.body if not _type_checking(n)]
        for node in (sub for top in checked for sub in ast.walk(top)):
            if isinstance(node, ast.ImportFrom) and node.level == 1:  # the audit's own
                continue
            if isinstance(node, ast.ImportFrom) and node.level == 2:
                assert (node.module or "").split(".")[0] in allowed, (path.name, node.module)
            elif isinstance(node, ast.ImportFrom):
                assert not (node.module or "").startswith("swmr_cli"), (path.name, node.module)
            elif isinstance(node, ast.Import):
                assert not any(a.name.startswith("swmr_cli") for a in node.names), path.name


def _type_checking(node: ast.stmt) -> bool:
    return isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test)


# ---------------------------------------------------------------------------------------------
# each check catches its fault
# ---------------------------------------------------------------------------------------------


def test_angle_bump_beyond_steering_limit(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    cols["fl_angle"][40] += 1.2 * imoro.steer_rate * imoro.tau
    report = audit(imoro, with_cols(rebuild(cols, imoro)))
    # the wheel no longer points along its velocity either
    assert failing(report) == {("steering_rate", "fl"), ("alignment", "fl")}
    assert find(report, "alignment", "fl").first_violation == 40
    res = find(report, "steering_rate", "fl")
    assert res.first_violation == 40
    assert res.worst_percent is not None and res.worst_percent > 100
    assert not report.ok


def test_angle_flipped_by_pi_is_steering_when_columns_say_so(
    imoro: Model, planned: PlanData
) -> None:
    # the angle column is taken literally: a wheel turned by pi in one step did steer
    cols = cols_of(planned)
    cols["rr_angle"][30:] += math.pi
    report = audit(imoro, with_cols(rebuild(cols, imoro)))
    assert failing(report) == {("steering_rate", "rr")}
    assert find(report, "steering_rate", "rr").violations == 1
    assert find(report, "steering_rate", "rr").first_violation == 30


def test_speed_over_limit(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    for c in ("vx", "vy", "omega"):
        cols[c][60] *= 1.5  # same wheel directions, so alignment still holds
    report = audit(imoro, with_cols(rebuild(cols, imoro)))
    bad = failing(report)
    assert bad and all(check == "wheel_speed" for check, _ in bad)
    res = find(report, "wheel_speed", "fl")
    assert res.first_violation == 60 and res.violations == 1
    assert res.worst is not None and res.worst > 5.0 and res.unit == "m/s"


def test_wrong_rate_column(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    cols["fr_rate"][25] += 1e-6
    report = audit(imoro, with_cols(cols))
    assert failing(report) == {("rate_column", "fr")}
    assert find(report, "rate_column", "fr").first_violation == 25


def test_rate_column_row_zero_is_free(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    cols["fr_rate"][0] = 123.0
    assert audit(imoro, with_cols(cols)).ok


def test_pose_off_by_a_micrometre(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    cols["y"][70] += 1e-6
    report = audit(imoro, with_cols(cols))
    assert failing(report) == {("pose", None)}
    res = find(report, "pose")
    assert res.first_violation == 70 and res.violations == 2  # 69 -> 70 and 70 -> 71


def test_heading_compared_modulo_two_pi(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    cols["psi"] = np.mod(cols["psi"] + math.pi, 2 * math.pi) - math.pi
    assert np.ptp(cols["psi"]) > 6  # the paper's heading makes a whole turn, so it wraps
    assert audit(imoro, with_cols(cols)).ok
    cols["psi"][50] += 1e-6
    assert find(audit(imoro, with_cols(cols)), "pose").first_violation == 50


@pytest.mark.parametrize(
    ("column", "change"),
    [("rl_speed", lambda v: v * 1.001), ("rl_angle", lambda v: v + 1e-6)],
)
def test_misaligned_wheel_column(
    imoro: Model, planned: PlanData, column: str, change: object
) -> None:
    cols = cols_of(planned)
    assert callable(change)
    cols[column][10] = change(cols[column][10])
    report = audit(imoro, with_cols(cols))
    assert ("alignment", "rl") in failing(report)
    assert find(report, "alignment", "rl").first_violation == 10


def test_swapped_wheel_columns_misalign(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    for s in ("angle", "speed", "rate"):
        cols[f"fl_{s}"], cols[f"rr_{s}"] = cols[f"rr_{s}"], cols[f"fl_{s}"]
    report = audit(imoro, with_cols(cols))
    assert {("alignment", "fl"), ("alignment", "rr")} <= failing(report)
    assert find(report, "alignment", "fl").first_violation == 0


def test_alignment_with_only_angle_or_only_speed(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    del cols["fl_speed"], cols["rl_angle"]
    report = audit(imoro, with_cols(cols))
    assert report.ok, report.rows()
    assert find(report, "alignment", "fl").derived and find(report, "alignment", "rl").derived
    cols["fl_angle"][5] += 1e-5  # the velocity now has a component across the wheel
    cols["rl_speed"][6] *= 1.01
    report = audit(imoro, with_cols(cols))
    assert find(report, "alignment", "fl").first_violation == 5
    assert find(report, "alignment", "rl").first_violation == 6


# ---------------------------------------------------------------------------------------------
# derived angles on a minimal plan
# ---------------------------------------------------------------------------------------------


def test_minimal_planner_plan_passes_on_derived_angles(imoro: Model, planned: PlanData) -> None:
    cols = {c: planned.columns[c] for c in ("k", "t", "vx", "vy", "omega")}
    report = audit(imoro, with_cols(cols))
    assert report.ok, report.rows()
    assert {c.check for c in report.checks} == {"steering_rate", "wheel_speed"}
    assert all(c.derived for c in report.checks if c.check == "steering_rate")
    assert len(report.notes) == imoro.N  # each wheel's angle was derived


def test_minimal_heading_jump_of_90_degrees_is_flagged(imoro: Model) -> None:
    plan = minimal([(1.0, 0.0, 0.0)] * 5 + [(0.0, 1.0, 0.0)] * 5)
    report = audit(imoro, plan)
    assert not report.ok
    for name in imoro.wheel_names:
        res = find(report, "steering_rate", name)
        assert res.derived and res.first_violation == 5 and res.violations == 1
        assert res.worst == pytest.approx(math.pi / 2 / 0.01)


def test_minimal_stop_and_restart_same_heading_is_fine(imoro: Model) -> None:
    v = [(1.0, 0.5, 0.0)] * 4 + [(0.0, 0.0, 0.0)] * 4 + [(2.0, 1.0, 0.0)] * 4
    assert audit(imoro, minimal(v)).ok


def test_minimal_stop_and_restart_new_heading_is_flagged(imoro: Model) -> None:
    v = [(1.0, 0.0, 0.0)] * 4 + [(0.0, 0.0, 0.0)] * 4 + [(1.0, 1.0, 0.0)] * 4
    res = find(audit(imoro, minimal(v)), "steering_rate", "fl")
    assert res.first_violation == 8  # held while stopped, so the turn shows on restart


@pytest.mark.parametrize("stop", [False, True])
def test_reversing_at_speed_is_not_steering(imoro: Model, stop: bool) -> None:
    # z -> -z: the wheel rolls backward instead of turning by pi (headings modulo pi)
    v = [(1.0, 0.3, 0.2)] * 4 + [(0.0, 0.0, 0.0)] * stop + [(-1.0, -0.3, -0.2)] * 4
    report = audit(imoro, minimal(v))
    assert report.ok, report.rows()


def test_reversing_with_angle_columns_is_not_steering(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    for c in ("vx", "vy", "omega"):
        cols[c][50:] *= -1.0  # speeds change sign, angles stay
    report = audit(imoro, with_cols(rebuild(cols, imoro)))
    assert report.ok, report.rows()
    assert find(report, "alignment", "fl").rows == 101


def test_minimal_starts_with_angle_of_first_velocity(imoro: Model) -> None:
    # first row moving sideways: the wheels start aligned with it, so no steering at row 1
    assert audit(imoro, minimal([(0.0, 1.0, 0.0)] * 3)).ok
    # a single row is audited too (no steps to check)
    report = audit(imoro, minimal([(0.0, 1.0, 0.0)]))
    assert report.ok and find(report, "steering_rate", "fl").rows == 0


# ---------------------------------------------------------------------------------------------
# tolerance and constraint terms
# ---------------------------------------------------------------------------------------------


def test_tolerance_relaxes_limits(imoro: Model) -> None:
    fast = minimal([(5.1, 0.0, 0.0)] * 3)  # 2 % over the wheel speed limit
    assert find(audit(imoro, fast), "wheel_speed", "fl").violations == 3
    assert audit(imoro, fast, tolerance=0.01).ok is False
    assert audit(imoro, fast, tolerance=0.03).ok
    res = find(audit(imoro, fast, tolerance=0.03), "wheel_speed", "fl")
    assert res.worst_percent == pytest.approx(102.0)
    # steering: a step of 1.05 * delta per row
    d = 1.05 * imoro.steer_rate * 0.01
    steer = minimal([(math.cos(i * d), math.sin(i * d), 0.0) for i in range(5)])
    assert find(audit(imoro, steer), "steering_rate", "fl").violations == 4
    assert audit(imoro, steer, tolerance=0.06).ok


def test_tolerance_does_not_relax_exact_checks(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    cols["x"][3] += 1e-6
    assert not audit(imoro, with_cols(cols), tolerance=0.5).ok
    with pytest.raises(ValueError):
        audit(imoro, planned, tolerance=-0.1)


class _Zero(ConstraintTerm):
    """A test term with limit 0 on |omega|, seeing what the audit hands to terms."""

    seen: list[Trajectory] = []  # noqa: RUF012

    def cones(self, h: object) -> list[object]:  # type: ignore[override]
        return []

    def evaluate(self, traj: Trajectory) -> list[Evaluation]:
        _Zero.seen.append(traj)
        return [Evaluation("no_turn", np.abs(traj.nu[:, 2]), 0.0, "rad/s")]


def test_zero_limit_term_and_trajectory_handed_to_terms(imoro: Model) -> None:
    term = _Zero(imoro.cost.options, imoro.positions, imoro.wheel_names)
    model = replace(imoro, constraints=(term,))
    plan = minimal([(1.0, 0.0, 0.0), (1.0, 0.0, 0.001), (1.0, 0.0, 0.0)])
    res = find(audit(model, plan), "no_turn")
    assert res.violations == 1 and res.first_violation == 1 and res.worst_percent is None
    assert audit(model, plan, tolerance=0.01).ok
    traj = _Zero.seen[-1]
    assert traj.u[0].tolist() == [0.0, 0.0, 0.0]
    assert traj.u[1].tolist() == [0.0, 0.0, 0.001]
    # poses integrated from 0 when the plan has none
    assert traj.poses[:, 0] == pytest.approx([0.0, 0.01, 0.02])
    assert traj.tau == pytest.approx(0.01)


# ---------------------------------------------------------------------------------------------
# loading
# ---------------------------------------------------------------------------------------------


def test_columns_by_name_with_extras(imoro: Model, plan_file: Path, tmp_path: Path) -> None:
    with open(plan_file, newline="") as fh:
        rows = list(csv.reader(fh))
    header, body = rows[0], rows[1:]
    order = list(reversed(range(len(header))))
    out = write_csv(
        tmp_path / "shuffled.csv",
        [*(header[j] for j in order), "note"],
        [[*(r[j] for j in order), "hello"] for r in body],
    )
    plan = load_plan(out)
    assert plan.text["note"][0] == "hello"
    base = audit(imoro, load_plan(plan_file))
    assert audit(imoro, plan).to_dict()["checks"] == base.to_dict()["checks"]


def test_json_plan(imoro: Model, planned: PlanData, tmp_path: Path) -> None:
    names = [*planned.columns, *planned.text]
    n = planned.n_rows
    rows = [
        [
            planned.columns[c][i].item() if c in planned.columns else planned.text[c][i]
            for c in names
        ]
        for i in range(n)
    ]
    for r in rows:
        r[0] = int(r[0])  # k as a JSON integer
    doc = {"swmr_plan": 1, "header": {"robot": "imoro"}, "columns": names, "rows": rows}
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(doc))
    plan = load_plan(path)
    assert plan.header == {"robot": "imoro"}
    assert plan.text["status"] == planned.text["status"]
    for c, v in planned.columns.items():
        assert np.array_equal(plan.columns[c], v), c
    assert audit(imoro, plan).ok


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        ({"swmr_plan": 2, "columns": MINI_HEADER, "rows": MINI_ROWS}, "swmr_plan"),
        ({"columns": MINI_HEADER, "rows": MINI_ROWS}, "swmr_plan"),
        ({"swmr_plan": 1, "columns": ["k", "t", "vx"], "rows": []}, "columns"),
        ({"swmr_plan": 1, "columns": MINI_HEADER, "rows": [[0, 0.0, 1.0]]}, "rows[0]"),
        (
            {"swmr_plan": 1, "columns": MINI_HEADER, "rows": [[0, 0.0, None, 0.0, 0.0]]},
            "rows[0], column vx",
        ),
        (
            {"swmr_plan": 1, "columns": MINI_HEADER, "rows": [[0, 0.0, "fast", 0.0, 0.0]]},
            "rows[0], column vx",
        ),
        (
            {"swmr_plan": 1, "columns": MINI_HEADER, "rows": [MINI_ROWS[0], MINI_ROWS[0]]},
            "rows[1], column k",
        ),
    ],
)
def test_bad_json(tmp_path: Path, doc: dict[str, object], field: str) -> None:
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(PlanError) as info:
        load_plan(path)
    assert info.value.source == str(path)
    assert info.value.field == field


def test_json_nan_and_malformed(tmp_path: Path) -> None:
    path = tmp_path / "nan.json"
    path.write_text(
        '{"swmr_plan": 1, "columns": ["k","t","vx","vy","omega"], "rows": [[0,0,NaN,0,0]]}'
    )
    with pytest.raises(PlanError, match="not finite") as info:
        load_plan(path)
    assert info.value.field == "rows[0], column vx"
    path.write_text('{"swmr_plan": 1,\n "columns": [')
    with pytest.raises(PlanError, match="malformed JSON") as info:
        load_plan(path)
    assert info.value.field == "line 2"


def _bad_rows(change: str) -> tuple[list[str], list[list[object]]]:
    header: list[str] = list(MINI_HEADER)
    rows: list[list[object]] = [list(r) for r in MINI_ROWS]
    if change == "missing":
        header.remove("omega")
        rows = [r[:-1] for r in rows]
    elif change == "text":
        rows[1][2] = "fast"
    elif change == "nan":
        rows[1][3] = "nan"
    elif change == "time":
        rows[2][1] = 0.01
    elif change == "k":
        rows[2][0] = 3
    elif change == "k_float":
        rows[1][0] = 1.5
    elif change == "fields":
        rows[1] = rows[1][:-1]
    elif change == "angle_text":
        header.append("fl_angle")
        rows = [[*r, 0.0] for r in rows]
        rows[2][-1] = "?"
    elif change == "duplicate":
        header.append("vx")
        rows = [[*r, 1.0] for r in rows]
    return header, rows


@pytest.mark.parametrize(
    ("change", "field", "words"),
    [
        ("missing", "header", "omega"),
        ("text", "line 3, column vx", "not a number"),
        ("nan", "line 3, column vy", "not finite"),
        ("time", "line 4, column t", "increase strictly"),
        ("k", "line 4, column k", "count up by 1"),
        ("k_float", "line 3, column k", "integer"),
        ("fields", "line 3", "fields"),
        ("angle_text", "line 4, column fl_angle", "not a number"),
        ("duplicate", "header", "duplicate"),
    ],
)
def test_bad_csv(tmp_path: Path, change: str, field: str, words: str) -> None:
    header, rows = _bad_rows(change)
    path = write_csv(tmp_path / "bad.csv", header, rows)
    with pytest.raises(PlanError, match=words) as info:
        load_plan(path)
    assert info.value.source == str(path)
    assert info.value.field == field
    assert info.value.one_line().startswith(f"{path}: {field}: ")


def test_unusable_files(tmp_path: Path) -> None:
    with pytest.raises(PlanError, match="not found") as info:
        load_plan(tmp_path / "nope.csv")
    assert info.value.source == str(tmp_path / "nope.csv")
    empty = tmp_path / "empty.csv"
    empty.write_text("")
    with pytest.raises(PlanError, match="empty"):
        load_plan(empty)
    header_only = write_csv(tmp_path / "header.csv", MINI_HEADER, [])
    with pytest.raises(PlanError, match="no rows"):
        load_plan(header_only)


def test_minimal_csv_loads_and_text_columns_are_kept(tmp_path: Path) -> None:
    path = write_csv(
        tmp_path / "ok.csv",
        [*MINI_HEADER, "status", "cost"],
        [[*r, "ok", "nan"] for r in MINI_ROWS],
    )
    plan = load_plan(path)
    assert plan.n_rows == 3 and plan.columns["vx"].tolist() == [1.0, 1.0, 1.0]
    assert plan.text["status"] == ("ok", "ok", "ok")
    assert plan.text["cost"] == ("nan",) * 3  # not audited, so NaN there is no error


def test_single_row_plan_with_every_column(imoro: Model, planned: PlanData) -> None:
    cols = {c: v[:1] for c, v in planned.columns.items()}
    report = audit(imoro, with_cols(cols))
    assert report.ok
    assert find(report, "pose").rows == 0 and find(report, "pose").worst_percent is None
    assert find(report, "wheel_speed", "fl").rows == 1


def test_wheel_columns_of_another_layout_are_noted(imoro: Model, planned: PlanData) -> None:
    cols = cols_of(planned)
    cols["xx_angle"] = cols["fl_angle"]
    report = audit(imoro, with_cols(cols))
    assert report.ok
    assert any("xx" in note for note in report.notes)


def test_huge_json_integer_is_not_finite(tmp_path: Path) -> None:
    path = tmp_path / "big.json"
    rows = [[0, 0.0, 10**400, 0.0, 0.0]]
    path.write_text(json.dumps({"swmr_plan": 1, "columns": MINI_HEADER, "rows": rows}))
    with pytest.raises(PlanError, match="not finite"):
        load_plan(path)
