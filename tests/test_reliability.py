"""Reliability, round two: a plugin can no longer get an unchecked command executed, ``plan``
never exits 0 on a broken limit, and ``serve`` answers every request line (issue 18's items,
each with a test that failed before its fix)."""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import swmr_cli as swmr
from swmr_cli.errors import PluginError, quoted
from swmr_cli.model.build import Model
from swmr_cli.model.config import parse_config
from swmr_cli.references.generators import generate, to_csv_text
from swmr_cli.references.samples import paper_bezier, resample

from .conftest import LAYOUT, REF, ROOT, run_cli
from .hostile_plugins import TARGETS, hostile_model, install

ENTRY = "import sys; from swmr_cli.cli import main; sys.argv[0] = 'swmr'; main()"


def one_line_error(text: str) -> None:
    assert "Traceback" not in text, text
    # serve's ready line (stderr, before any request) is not an error
    lines = [ln for ln in text.strip().splitlines() if ln.strip() and "serve: ready:" not in ln]
    assert len(lines) == 1 and lines[0].startswith("error:"), text


@pytest.fixture(scope="module")
def circle(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("ref") / "circle.csv"
    path.write_text(to_csv_text(generate("circle")))
    return path


@pytest.fixture
def hostile_site(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """The hostile plugins installed as a third-party distribution on sys.path."""
    site = install(tmp_path / "site")
    monkeypatch.syspath_prepend(str(site))
    yield site
    sys.modules.pop("hostile_plugins", None)


def hostile_layout(folder: Path, table: str, base: Path = LAYOUT) -> Path:
    path = folder / "hostile.toml"
    path.write_text(base.read_text() + '\n[[constraints]]\ntype = "hostile"\n' + table)
    return path


def cli(*args: str, env: dict[str, str] | None = None, **kw: object) -> subprocess.CompletedProcess:
    """``swmr ARGS`` in a process of its own (stderr kept apart)."""
    return subprocess.run(
        [sys.executable, "-c", ENTRY, *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=300,
        **kw,  # type: ignore[arg-type]
    )


# -- 1. a plugin that changes its input in place ---------------------------------------------
CASES = [
    (method, target, how)
    for method, ts in TARGETS.items()
    if method != "constructor"
    for target in ts
    for how in ("inplace", "setflags")
]


@pytest.mark.parametrize("how", ["inplace", "setflags"])
def test_a_constructor_that_changes_its_positions_is_named(
    hostile_site: Path, tmp_path: Path, how: str
) -> None:
    layout = hostile_layout(
        tmp_path, f'method = "constructor"\ntarget = "positions"\nhow = "{how}"\n'
    )
    with pytest.raises(PluginError) as exc:
        swmr.load_layout(layout)
    assert "hostile" in exc.value.message and "constructor" in exc.value.message
    if how == "setflags":
        assert "changed its input positions" in exc.value.message


@pytest.mark.parametrize(("method", "target", "how"), CASES)
def test_a_plugin_that_changes_any_input_is_named_and_nothing_is_committed(
    imoro: Model, method: str, target: str, how: str
) -> None:
    """Every input of every entry point: the plugin sees read-only copies (an in-place write
    fails in its own code), and one it made writable again is caught by the byte-for-byte
    check after the call. Either way a PluginError names it, and no command it saw is used."""
    after = 3
    samples = resample(paper_bezier(), imoro.tau)[:40]
    from swmr_cli.figures.summary import plan_summary

    with pytest.raises(PluginError) as exc:
        model = hostile_model(imoro, method=method, target=target, how=how, after=after)
        sim = swmr.simulate(model, samples, "reference")
        plan_summary(model, sim)  # evaluate() serves the summary and the audit
    message = exc.value.message
    if how == "setflags" and target != "turn_rates":
        assert "changed its input" in message, message
    assert "hostile" in message or "Hostile" in message, message


@pytest.mark.parametrize("misdeed", ["raise", "exit"])
def test_a_plugin_that_changes_a_shared_matrix_then_raises_leaves_it_as_it_was(
    imoro: Model, misdeed: str
) -> None:
    """A plugin makes a handle's shared (cached) matrix writable, changes it, then raises: the
    error names it, and the matrix is put back, so that the next planner in the same process
    (here the built-in terms alone) is not blamed for what it did."""
    samples = resample(paper_bezier(), imoro.tau)[:20]
    model = hostile_model(imoro, method="cones", target="handle", misdeed=misdeed, after=0)
    with pytest.raises(PluginError) as exc:
        swmr.simulate(model, samples, "reference")
    assert "hostile" in exc.value.message or "Hostile" in exc.value.message
    sim = swmr.simulate(imoro, samples, "reference")  # no PluginError for wheel_speed
    assert len(sim.status) == samples.shape[0]


def test_the_planners_own_arrays_are_untouched_by_a_plugin(imoro: Model) -> None:
    """What a plugin holds never aliases the planner's state: its positions are not the
    model's, the Horizon's nu0 not the planner's, the Trajectory's nu read-only."""
    from swmr_cli.terms import ConstraintTerm, Evaluation

    seen: dict[str, np.ndarray] = {}

    class Keeper(ConstraintTerm):
        def cones(self, h):  # type: ignore[no-untyped-def]
            seen["nu0"] = h.nu0
            return []

        def evaluate(self, traj):  # type: ignore[no-untyped-def]
            seen["nu"] = traj.nu
            return [Evaluation("keeper", np.zeros(traj.nu.shape[0]), 1.0)]

    term = Keeper(Keeper.Options(), imoro.positions, imoro.wheel_names)
    model = imoro.with_settings(constraints=(*imoro.constraints, term))
    planner = swmr.Planner(model, np.array([1.0, 0.0, 0.0]))
    ref = np.zeros((model.K + 1, 3))
    ref[:, 0] = np.linspace(0, 0.06, model.K + 1)
    planner.step(np.zeros(3), ref)
    assert not np.shares_memory(seen["nu0"], planner.nu0)
    assert not seen["nu0"].flags.writeable and not seen["nu"].flags.writeable
    assert not np.shares_memory(seen["nu"], planner.previous)


def test_plan_with_a_mutating_plugin_exits_2_and_writes_nothing(
    hostile_site: Path, tmp_path: Path, circle: Path
) -> None:
    """The issue's scenario: ``traj.nu *= 3`` after its 30th call, along ``swmr ref circle``
    on imoro. Before: 158 of 800 rows above 5 m/s and exit 0."""
    layout = hostile_layout(tmp_path, 'method = "evaluate"\ntarget = "nu"\nafter = 30\n')
    out = tmp_path / "plan.csv"
    code, text = run_cli("plan", str(layout), "--ref", str(circle), "-o", str(out), "-q")
    assert code == 2, text
    one_line_error(text)
    assert "hostile" in text and "changed its input traj.nu" in text
    assert not out.exists()


def test_check_with_a_mutating_plugin_exits_2(hostile_site: Path, tmp_path: Path) -> None:
    """The audit hands the plugin copies too: changing traj.nu cannot make a later check pass
    on other numbers."""
    plan = tmp_path / "plan.csv"
    assert run_cli("plan", str(LAYOUT), "--ref", str(REF), "-o", str(plan), "-q")[0] == 0
    layout = hostile_layout(tmp_path, 'method = "evaluate"\ntarget = "nu"\n')
    code, text = run_cli("check", str(layout), str(plan), "--force")
    assert code == 2
    one_line_error(text)
    assert "changed its input traj.nu" in text


# -- 2. plan exits 1 on a plan that breaks a limit --------------------------------------------
def test_plan_exits_1_and_names_a_broken_limit(hostile_site: Path, tmp_path: Path) -> None:
    """A plugin whose satisfied() says yes to anything while evaluate() is honest: the executed
    rows break its limit. The summary calls it BROKEN, the warning never "binding", exit 1."""
    layout = hostile_layout(
        tmp_path, 'method = "satisfied"\nmisdeed = "lie"\nlimit = 1.0\nafter = 0\n'
    )
    out = tmp_path / "plan.csv"
    code, text = run_cli("plan", str(layout), "--ref", str(REF), "-o", str(out), "--max-error", "0")
    assert code == 1, text
    flat = " ".join(text.split())
    assert "BROKEN" in flat and "breaks 1 limit(s): hostile" in flat
    assert "hostile was binding" not in flat
    assert run_cli("check", str(layout), str(out))[0] == 1  # the audit agrees


def test_elmpc_plans_that_break_a_limit_exit_1(tmp_path: Path) -> None:
    """e-LMPC (a baseline) may break limits by design: its plan says so and exits 1."""
    out = tmp_path / "elmpc.csv"
    code, text = run_cli(
        "plan",
        str(LAYOUT),
        "--ref",
        str(REF),
        "-o",
        str(out),
        "--method",
        "elmpc",
        "--start",
        "reference",
    )
    broken = run_cli("check", str(LAYOUT), str(out))[0] == 1
    assert code == (1 if broken else 0), text
    if broken:
        assert "breaks" in " ".join(text.split())


# -- 3. a limit of inf --------------------------------------------------------------------------
@pytest.mark.parametrize("misdeed", ["inf_limit", "nan_limit"])
def test_a_non_finite_limit_is_refused_alike_in_plan_and_check(
    hostile_site: Path, tmp_path: Path, misdeed: str
) -> None:
    plan = tmp_path / "plan.csv"
    assert run_cli("plan", str(LAYOUT), "--ref", str(REF), "-o", str(plan), "-q")[0] == 0
    layout = hostile_layout(tmp_path, f'method = "evaluate"\nmisdeed = "{misdeed}"\n')
    for args in (
        ("plan", str(layout), "--ref", str(REF), "-o", str(tmp_path / "p2.csv"), "-q"),
        ("check", str(layout), str(plan), "--force"),
    ):
        code, text = run_cli(*args)
        assert code == 2, (args[0], text)
        one_line_error(text)
        assert "limit of" in text and "finite limit" in text


# -- 4, 7, 10. bounds on every number a request or a state brings -------------------------------
def _server(model: Model) -> swmr.serve.Server:  # type: ignore[name-defined]
    from swmr_cli.serve import Server

    return Server(model, budget=False)


@pytest.mark.parametrize(
    ("request_", "field"),
    [
        ({"t": 0, "pose": [0, 0, -1e308]}, "pose[2]"),
        ({"t": 0, "pose": [1e100, 0, 0]}, "pose[0]"),
        ({"t": 0, "pose": [0, 0, 0], "velocity": [1e200, 0, 0]}, "velocity[0]"),
        ({"t": 0, "pose": [0, 0, 0], "angles": [1e17, 0, 0, 0]}, "angles[0]"),
    ],
)
def test_serve_refuses_numbers_beyond_the_physical_bounds(
    imoro: Model, request_: dict[str, object], field: str
) -> None:
    server = _server(imoro)
    window = [[0.0, 0.0, 0.0]] * (imoro.K + 1)
    window[0] = [0.0, 0.0, 1e308] if "pose" in field else window[0]
    answer = server.answer(json.dumps({**request_, "reference": window}))
    assert answer is not None and "error" in answer, answer
    assert answer["error"].startswith(field.split("[")[0]), answer


def test_serve_refuses_a_window_far_away(imoro: Model) -> None:
    answer = _server(imoro).answer(
        json.dumps({"t": 0, "pose": [0, 0, 0], "reference": [[1e100, 0, 0]] * (imoro.K + 1)})
    )
    assert answer is not None and answer["error"].startswith("reference[0][0]"), answer


def test_serve_with_a_reference_file_survives_a_huge_heading(imoro: Model) -> None:
    from swmr_cli.serve import Server

    server = Server(imoro, resample(paper_bezier(), imoro.tau), budget=False)
    answer = server.answer(json.dumps({"t": 0.0, "pose": [0, 0, -1e308]}))
    assert answer is not None and answer["error"].startswith("pose[2]")
    assert "command" in server.answer(json.dumps({"t": 0.0, "pose": [0, 0, 0]}))  # type: ignore[operator]


def test_a_400_digit_t_is_cut_in_the_error(imoro: Model) -> None:
    line = '{"t": 1' + "0" * 400 + ', "pose": [0, 0, 0], "reference": []}'
    answer = _server(imoro).answer(line)
    assert answer is not None and len(answer["error"]) < 120, answer


@pytest.mark.parametrize(
    "state",
    [
        {"pose": np.array([0.0, 0.0, 1e308])},
        {"pose": np.array([0.0, 0.0, -1e308])},
        {"measured": swmr.Measured(angles=np.array([1e17, 0.0, 0.0, 0.0]))},
        {"measured": swmr.Measured(velocity=np.array([1e200, 0.0, 0.0]))},
    ],
)
def test_planner_step_raises_state_error_beyond_the_bounds(
    imoro: Model, state: dict[str, object]
) -> None:
    planner = swmr.Planner(imoro, np.array([0.5, 0.0, 0.0]))
    ref = np.zeros((imoro.K + 1, 3))
    ref[:, 0] = np.linspace(0.0, 0.03, imoro.K + 1)
    pose = state.get("pose", np.zeros(3))
    with pytest.raises(swmr.StateError):
        planner.step(pose, ref, state.get("measured"))  # type: ignore[arg-type]


def test_initial_angles_are_bounded_in_the_layout() -> None:
    doc = {
        "robot": {"layout": {"type": "rectangle"}},
        "limits": {"steer_rate": 10.0},
        "initial": {"angles": [1e17, 0.0, 0.0, 0.0]},
    }
    with pytest.raises(swmr.ConfigError) as exc:
        parse_config(doc, "x.toml")
    assert exc.value.field == "initial.angles[0]"


# -- 5. every line that is not JSON whitespace gets one answer ----------------------------------
ODD_BLANKS = ["\x0b", "\x0c", "\x1c", "\x1d", "\x1e", "\x1f", "\u0085", "\u2028", "\u3000"]


def test_serve_answers_every_line_but_json_whitespace(imoro: Model) -> None:
    server = _server(imoro)
    for line in ODD_BLANKS:
        answer = server.answer(line + "\n")
        assert answer is not None and "error" in answer, repr(line)
    for line in ["", " ", "\t", "\r", " \t\r\n"]:
        assert server.answer(line + "\n") is None, repr(line)


def test_serve_process_answers_each_odd_line_once(tmp_path: Path) -> None:
    lines = "".join(c + "\n" for c in ODD_BLANKS) + "\xff\xfe\n" * 0
    proc = cli("serve", str(LAYOUT), input=lines)
    answers = [json.loads(a) for a in proc.stdout.splitlines()]
    assert proc.returncode == 0 and len(answers) == len(ODD_BLANKS), proc.stderr


def test_serve_answers_bytes_that_are_not_utf8() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", ENTRY, "serve", str(LAYOUT)],
        input=b'\xff\xfe\n{"reset": true}\n',
        capture_output=True,
        timeout=300,
    )
    answers = proc.stdout.decode().splitlines()
    assert proc.returncode == 0 and len(answers) == 2 and b"Traceback" not in proc.stderr


# -- 6. standard output that cannot be written ---------------------------------------------------
REQUEST = json.dumps({"t": 0, "pose": [0, 0, 0], "reference": [[0, 0, 0]] * 7}) + "\n"


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
def test_serve_to_a_full_device_says_so_once() -> None:
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [sys.executable, "-c", ENTRY, "serve", str(LAYOUT)],
            input=REQUEST,
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=300,
        )
    assert proc.returncode != 0
    one_line_error(proc.stderr)
    assert "standard output" in proc.stderr and "left as it was" not in proc.stderr


def test_serve_with_stdout_closed_says_so_once() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", ENTRY, "serve", str(LAYOUT)],
        input=REQUEST,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        timeout=300,
        preexec_fn=lambda: os.close(1),
    )
    assert proc.returncode != 0
    one_line_error(proc.stderr)


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full")
@pytest.mark.parametrize(
    "command", [["plan", str(LAYOUT), "--ref", str(REF), "-q"], ["ref", "line"]]
)
def test_writing_to_a_full_standard_output_names_it(command: list[str]) -> None:
    with open("/dev/full", "w") as full:
        proc = subprocess.run(
            [sys.executable, "-c", ENTRY, *command, "-o", "-"],
            stdout=full,
            stderr=subprocess.PIPE,
            text=True,
            timeout=300,
        )
    assert proc.returncode == 2
    one_line_error(proc.stderr)
    assert "standard output" in proc.stderr and "old file" not in proc.stderr


def test_a_broken_pipe_stays_a_quiet_exit() -> None:
    proc = subprocess.run(
        f'{sys.executable} -c "{ENTRY}" serve {LAYOUT} | head -c 1',
        shell=True,
        input=REQUEST * 50,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "Traceback" not in proc.stderr and "error" not in proc.stderr


# -- 8. read-only and hard-linked targets ------------------------------------------------------
def test_a_read_only_target_is_refused_unless_asked(tmp_path: Path) -> None:
    target = tmp_path / "ref.csv"
    target.write_text("old\n")
    target.chmod(0o444)
    code, text = run_cli("ref", "line", "-o", str(target))
    assert code == 2 and "read-only" in text and "--replace-read-only" in text
    assert target.read_text() == "old\n"
    assert run_cli("ref", "line", "-o", str(target), "--replace-read-only")[0] == 0
    assert target.read_text().startswith("t,x,y,psi")
    assert stat.S_IMODE(target.stat().st_mode) == 0o444  # the target keeps its mode


def test_a_target_keeps_its_mode(tmp_path: Path) -> None:
    target = tmp_path / "plan.csv"
    target.write_text("old\n")
    target.chmod(0o600)
    assert run_cli("plan", str(LAYOUT), "--ref", str(REF), "-o", str(target), "-q")[0] == 0
    assert stat.S_IMODE(target.stat().st_mode) == 0o600


def test_a_hard_linked_target_is_written_in_place(tmp_path: Path) -> None:
    target, other = tmp_path / "plan.csv", tmp_path / "same.csv"
    target.write_text("old\n")
    os.link(target, other)
    assert run_cli("plan", str(LAYOUT), "--ref", str(REF), "-o", str(target), "-q")[0] == 0
    assert other.read_text() == target.read_text() and target.read_text().startswith("k,t,")
    assert os.path.samefile(target, other)


# -- 9. a plugin that hangs ---------------------------------------------------------------------
def test_a_hanging_plugin_under_a_budget_gets_the_checked_reserve(imoro: Model) -> None:
    """The watchdog stops the plugin; the command is the last plan's next one (checked when it
    was planned), the status names the plugin, and every later step still answers."""
    model = hostile_model(imoro, method="satisfied", misdeed="hang", after=25)
    model = model.with_settings(time_budget_ms=5.0)
    samples = resample(paper_bezier(), model.tau)[:30]
    sim = swmr.simulate(model, samples, "reference")
    statuses = [swmr.Status.parse(s) for s in sim.status[1:]]
    hung = [s for s in statuses if s.outcome is swmr.Outcome.PLUGIN_TIMEOUT or s.limits]
    assert hung and all(s.detail == "hostile" for s in hung)
    first = next(i for i, s in enumerate(statuses) if s in hung)
    # the reserve is the shifted previous plan: the command is that plan's second velocity
    np.testing.assert_array_equal(sim.nu[first + 1], sim.predictions[first - 1][1])
    assert float(np.max(sim.solve_ms)) < 1000.0  # 30 s of sleep were cut


def test_serve_answers_every_request_with_a_hanging_plugin(
    hostile_site: Path, tmp_path: Path
) -> None:
    layout = hostile_layout(tmp_path, 'method = "satisfied"\nmisdeed = "hang"\nafter = 20\n')
    ref = tmp_path / "line.csv"
    ref.write_text(to_csv_text(generate("line")))
    requests = "".join(
        json.dumps({"t": 0.01 * k, "pose": [0.005 * k, 0.0, 0.0]}) + "\n" for k in range(50)
    )
    proc = cli(
        "serve",
        str(layout),
        "--ref",
        str(ref),
        input=requests,
        env={"PYTHONPATH": str(hostile_site)},
    )
    answers = [json.loads(a) for a in proc.stdout.splitlines()]
    assert proc.returncode == 0 and len(answers) == 50, proc.stderr
    named = [a for a in answers if "plugin_timeout" in a.get("status", "")]
    assert named and all(a["status"].endswith(":hostile") for a in named)


# -- 11. one-line messages whatever the names hold ----------------------------------------------
def test_a_path_with_a_newline_stays_one_line(tmp_path: Path) -> None:
    code, text = run_cli("plan", str(LAYOUT), "--ref", "nope\nsecond.csv", "-q")
    assert code == 2
    one_line_error(text)
    assert quoted("nope\nsecond.csv") in text


def test_a_robot_name_with_a_newline_stays_one_line(tmp_path: Path) -> None:
    plan = tmp_path / "plan.json"
    assert run_cli("plan", str(LAYOUT), "--ref", str(REF), "-o", str(plan), "-q")[0] == 0
    doc = json.loads(plan.read_text())
    doc["header"]["robot"]["name"] = "evil\nrobot"
    doc["header"]["robot"]["wheels"] = doc["header"]["robot"]["wheels"][:3]
    plan.write_text(json.dumps(doc))
    code, text = run_cli("check", str(LAYOUT), str(plan))
    assert code == 2
    one_line_error(text)


# -- 12. numpy stays inside ---------------------------------------------------------------------
def test_check_on_a_plan_with_huge_values_prints_no_numpy_warning(tmp_path: Path) -> None:
    plan = tmp_path / "plan.csv"
    assert run_cli("plan", str(LAYOUT), "--ref", str(REF), "-o", str(plan), "-q")[0] == 0
    lines = plan.read_text().splitlines()
    cells = lines[5].split(",")
    cells[5] = "1e308"
    lines[5] = ",".join(cells)
    plan.write_text("\n".join(lines) + "\n")
    proc = cli("check", str(LAYOUT), str(plan))
    assert proc.returncode == 1 and "RuntimeWarning" not in proc.stderr, proc.stderr


def test_messages_show_plain_numbers(tmp_path: Path) -> None:
    plan = tmp_path / "plan.csv"
    assert run_cli("plan", str(LAYOUT), "--ref", str(REF), "-o", str(plan), "-q")[0] == 0
    lines = plan.read_text().splitlines()
    lines[3] = lines[2]  # the same t twice
    lines[3] = "2" + lines[3][1:]
    plan.write_text("\n".join(lines) + "\n")
    code, text = run_cli("check", str(LAYOUT), str(plan))
    assert code == 2 and "np.float64" not in text and "follows t = " in text


def test_the_fault_table_names_a_test_for_every_item() -> None:
    """docs/guarantees.md's fault table: one line per item of the reliability reviews, each
    naming a test of this suite that exists."""
    text = (ROOT / "docs" / "guarantees.md").read_text()
    names = {
        n
        for line in text.splitlines()
        if line.startswith("|")
        for n in re.findall(r"::(test_[a-z0-9_]+)(?![a-z0-9_*])", line)
    }
    here = {n for n in dir(sys.modules[__name__]) if n.startswith("test_")}
    every = set()
    for f in (ROOT / "tests").glob("test_*.py"):
        every |= set(re.findall(r"^def (test_\w+)", f.read_text(), flags=re.M))
    assert len(names) >= 12 and names <= every, names - every
    assert here & names


def test_the_watchdog_cleans_up_when_its_timer_fires_as_the_call_returns(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """A timer that fires while the plugin call is returning (a loaded machine: seen under a
    CPU quota) must still leave the timer cleared and the previous SIGALRM handler in place:
    a handler left behind raised PluginTimeout outside any plugin, and a timer left running
    killed the process. Here the timer "fires" exactly as the watchdog starts to clear it."""
    import signal

    from swmr_cli.errors import Watchdog

    real_setitimer = signal.setitimer
    fired = []

    def setitimer(which: int, seconds: float, interval: float = 0.0) -> object:
        if seconds == 0.0 and not fired:  # the clean-up: the signal lands right now
            fired.append(True)
            signal.raise_signal(signal.SIGALRM)
        return real_setitimer(which, seconds, interval)

    monkeypatch.setattr(signal, "setitimer", setitimer)
    before = signal.getsignal(signal.SIGALRM)
    dog = Watchdog()
    dog.arm(10.0, 1.0)
    assert dog.run(lambda: 42, "evaluate()") == 42  # the call was in time: its answer
    assert fired
    assert real_setitimer(signal.ITIMER_REAL, 0.0) == (0.0, 0.0)  # no timer left running
    signal.raise_signal(signal.SIGALRM)  # armed, between plugin calls: nothing is raised
    assert dog.run(lambda: 43, "satisfied()") == 43  # the next call is watched as before
    dog.disarm()
    assert signal.getsignal(signal.SIGALRM) is before  # the step's end puts the handler back
    assert real_setitimer(signal.ITIMER_REAL, 0.0) == (0.0, 0.0)
