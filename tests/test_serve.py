"""``swmr serve``: request parsing, and the protocol driven from a real subprocess."""

from __future__ import annotations

import json
import math
import os
import select
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swmr_cli.motion import integrate
from swmr_cli.references.samples import read_reference, resample, window
from swmr_cli.serve import Request, Reset, parse_request, window_index

from .conftest import LAYOUT, REF, read_plan
from .conftest import run_cli as run

N, K = 4, 6
POSE = [0.1, -0.2, 0.3]
WINDOW = [[0.01 * i, 0.0, 0.0] for i in range(K + 1)]


def parse(doc: Any, with_reference: bool = False) -> Any:
    line = doc if isinstance(doc, str) else json.dumps(doc)
    return parse_request(line, N, K, with_reference)


def error_of(doc: Any, with_reference: bool = False) -> str:
    res = parse(doc, with_reference)
    assert isinstance(res, dict) and set(res) == {"error"}, res
    return str(res["error"])


def test_parses_a_full_request() -> None:
    req = parse(
        {
            "t": 0.12,
            "pose": POSE,
            "velocity": [0.5, 0, -1],
            "angles": [0.1, 0.2, 0.3, 0.4],
            "reference": WINDOW,
        }
    )
    assert isinstance(req, Request)
    assert req.t == 0.12 and req.pose.tolist() == POSE
    assert req.velocity is not None and req.velocity.tolist() == [0.5, 0.0, -1.0]
    assert req.angles is not None and req.angles.tolist() == [0.1, 0.2, 0.3, 0.4]
    assert req.reference is not None and req.reference.shape == (K + 1, 3)
    assert req.reference[3, 0] == pytest.approx(0.03)


def test_measured_state_is_optional_and_ref_mode_takes_no_window() -> None:
    req = parse({"t": 1, "pose": POSE, "velocity": None}, with_reference=True)
    assert isinstance(req, Request)
    assert req.velocity is None and req.angles is None and req.reference is None
    assert isinstance(req.t, float)


@pytest.mark.parametrize(
    ("doc", "field"),
    [
        ({"pose": POSE, "reference": WINDOW}, "t"),
        ({"t": 0, "reference": WINDOW}, "pose"),
        ({"t": 0, "pose": POSE}, "reference"),
        ({"t": "0", "pose": POSE, "reference": WINDOW}, "t"),
        ({"t": True, "pose": POSE, "reference": WINDOW}, "t"),
        ({"t": 0, "pose": [0, 0], "reference": WINDOW}, "pose"),
        ({"t": 0, "pose": {"x": 0}, "reference": WINDOW}, "pose"),
        ({"t": 0, "pose": [0, "a", 0], "reference": WINDOW}, "pose[1]"),
        ({"t": 0, "pose": POSE, "velocity": [1, 2], "reference": WINDOW}, "velocity"),
        ({"t": 0, "pose": POSE, "angles": [0, 0, 0], "reference": WINDOW}, "angles"),
        ({"t": 0, "pose": POSE, "angles": [0, 0, 0, [0]], "reference": WINDOW}, "angles[3]"),
        ({"t": 0, "pose": POSE, "reference": WINDOW[:-1]}, "reference"),
        ({"t": 0, "pose": POSE, "reference": [*WINDOW[:-1], [0, 0]]}, f"reference[{K}]"),
        ({"t": 0, "pose": POSE, "reference": WINDOW, "speed": 1}, "speed"),
        ({"reset": False}, "reset"),
        ({"reset": True, "t": 0}, "reset"),
        ([1, 2], "request"),
        ("{'t': 0}", "request"),
        ('{"t": 0, "pose": [0, 0, 0], "reference": [', "request"),
        ('{"t": 0, "t": 1, "pose": [0, 0, 0]}', "t"),
    ],
)
def test_malformed_requests_name_the_field(doc: Any, field: str) -> None:
    assert error_of(doc).startswith(f"{field}: ")


@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity", "1e400", "-1e999"])
@pytest.mark.parametrize("where", ["t", "pose[2]", "velocity[0]", "angles[1]", "reference[4][1]"])
def test_non_finite_numbers_are_malformed(bad: str, where: str) -> None:
    doc: dict[str, Any] = {
        "t": 0.5,
        "pose": [0, 0, 0],
        "velocity": [0, 0, 0],
        "angles": [0, 0, 0, 0],
        "reference": [[0, 0, 0] for _ in range(K + 1)],
    }
    name, *index = where.replace("]", "").split("[")
    if index:
        target = doc[name]
        for i in index[:-1]:
            target = target[int(i)]
        target[int(index[-1])] = "BAD"
    else:
        doc[name] = "BAD"
    line = json.dumps(doc).replace('"BAD"', bad)
    assert error_of(line).startswith(f"{where}: ")


def test_reference_with_ref_file_is_refused() -> None:
    assert error_of({"t": 0, "pose": POSE, "reference": WINDOW}, True).startswith("reference: ")


def test_reset() -> None:
    assert isinstance(parse({"reset": True}), Reset)
    assert isinstance(parse({"reset": True}, True), Reset)


def test_window_index_known_answers() -> None:
    assert window_index(0.5, 0.5, 0.01, 100) == 0
    assert window_index(0.514, 0.5, 0.01, 100) == 1
    assert window_index(0.516, 0.5, 0.01, 100) == 2
    assert window_index(-3.0, 0.5, 0.01, 100) == 0
    assert window_index(7.0, 0.5, 0.01, 100) == 100
    assert window_index(1e308, 0.0, 1e-3, 100) == 100  # (t - t0) / tau overflows
    assert window_index(-1e308, 0.0, 1e-3, 100) == 0


def test_window_index_rounds_to_the_nearest_period() -> None:
    rng = np.random.default_rng(7)
    for _ in range(500):
        t0, tau = rng.uniform(-5, 5), rng.uniform(1e-3, 0.1)
        k = int(rng.integers(0, 1000))
        t = t0 + (k + rng.uniform(-0.49, 0.49)) * tau
        assert window_index(t, t0, tau, 2000) == k
        assert window_index(t, t0, tau, k // 2) == k // 2  # clamped to the reference's end


# -- the process ---------------------------------------------------------------------------
class Server:
    """``swmr serve`` in a subprocess, one request and one answer at a time."""

    def __init__(self, *args: str):
        env = dict(os.environ)
        env.pop("PYTHONUNBUFFERED", None)  # the server must flush by itself
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "swmr_cli.cli", "serve", *args],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=env,
        )

    def ask(self, line: str) -> dict[str, Any]:
        """Send one line; the answer must arrive without closing stdin (it is flushed)."""
        assert self.proc.stdin is not None and self.proc.stdout is not None
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()
        ready, _, _ = select.select([self.proc.stdout], [], [], 60.0)
        assert ready, "no answer within 60 s: not flushed?"
        answer = self.proc.stdout.readline()
        assert answer.endswith("\n")
        doc = json.loads(answer)  # strict JSON only: no NaN in an answer
        assert isinstance(doc, dict)
        return doc

    def close(self) -> tuple[int, str, str]:
        """Close stdin (EOF): exit code, remaining stdout and stderr."""
        out, err = self.proc.communicate(timeout=60)
        return self.proc.returncode, out, err


def _wrap(psi: float) -> float:
    """Yaw into (-pi, pi], as odometry reports it."""
    return psi - 2 * math.pi * math.ceil((psi - math.pi) / (2 * math.pi))


@pytest.fixture(scope="module")
def paper_plan(tmp_path_factory: pytest.TempPathFactory) -> dict[str, np.ndarray]:
    path = tmp_path_factory.mktemp("serve") / "plan.csv"
    code, text = run("plan", str(LAYOUT), "--ref", str(REF), "-o", str(path), "-q", "--start",
                     "reference")  # fmt: skip
    assert code == 0, text
    code, text = run("check", str(LAYOUT), str(path))
    assert code == 0, text
    return read_plan(path)


def _drive(server: Server, plan: dict[str, np.ndarray], with_windows: bool) -> list[dict[str, Any]]:
    """The closed loop of ``swmr plan --start reference`` through the server: the test
    integrates the poses and feeds the last command back as the measured velocity."""
    from swmr_cli.model.build import build_model
    from swmr_cli.model.config import load_config

    model = build_model(load_config(LAYOUT))
    samples = resample(read_reference(REF), model.tau)
    names = model.wheel_names
    pose = samples[0, 1:4].copy()
    nu = np.array([plan["vx"][0], plan["vy"][0], plan["omega"][0]])  # the reference's start
    assert np.linalg.norm(nu) > 1.0
    answers = []
    for k in range(samples.shape[0] - 1):
        req: dict[str, Any] = {"t": float(samples[k, 0]), "velocity": nu.tolist()}
        if k == 0:  # wheels aligned with the start velocity, as --start reference
            req["angles"] = [float(plan[f"{n}_angle"][0]) for n in names]
        if with_windows:
            req["pose"] = [float(pose[0]), float(pose[1]), _wrap(float(pose[2]))]
            req["reference"] = window(samples, k, model.K).tolist()
        else:
            req["pose"] = pose.tolist()
        ans = server.ask(json.dumps(req))
        assert "error" not in ans, ans
        assert ans["t"] == req["t"]
        pose = integrate(pose, nu, model.tau)  # nu^k is held over [t_k, t_k+1)
        assert np.allclose(pose, [plan["x"][k + 1], plan["y"][k + 1], plan["psi"][k + 1]],
                           rtol=0, atol=1e-9)  # fmt: skip
        nu = np.array(ans["command"])
        answers.append(ans)
    return answers


def _compare(answers: list[dict[str, Any]], plan: dict[str, np.ndarray]) -> None:
    assert len(answers) == plan["k"].size - 1 == 100
    cmd = np.array([a["command"] for a in answers])
    want = np.column_stack([plan["vx"], plan["vy"], plan["omega"]])[1:]
    assert np.max(np.abs(cmd - want)) <= 1e-9
    for key in ("angle", "speed", "rate"):
        names = [w["name"] for w in answers[0]["wheels"]]
        got = np.array([[w[key] for w in a["wheels"]] for a in answers])
        exp = np.column_stack([plan[f"{n}_{key}"] for n in names])[1:]
        assert np.max(np.abs(got - exp)) <= 1e-9, key
    assert [a["status"] for a in answers] == list(plan["status"][1:])
    assert [a["iterations"] for a in answers] == plan["iterations"][1:].astype(int).tolist()
    assert all(a["solve_ms"] > 0 for a in answers)


@pytest.mark.parametrize("with_windows", [False, True], ids=["--ref", "windows+wrapped-yaw"])
def test_paper_scenario_through_serve_matches_plan(
    paper_plan: dict[str, np.ndarray], with_windows: bool
) -> None:
    # no budget: the commands must be plan's, bit for bit, whatever the machine's speed
    free = ("--budget-ms", "0")
    server = (
        Server(str(LAYOUT), *free)
        if with_windows
        else Server(str(LAYOUT), "--ref", str(REF), *free)
    )
    answers = _drive(server, paper_plan, with_windows)
    code, rest, err = server.close()
    assert code == 0 and rest == "", err
    _compare(answers, paper_plan)


def test_malformed_requests_keep_the_server_serving() -> None:
    server = Server(str(LAYOUT), "--ref", str(REF), "--budget-ms", "0")
    good = json.dumps({"t": 0.0, "pose": [0, 0, 0]})
    first = server.ask(good)
    keys = {"t", "command", "wheels", "status", "solve_ms", "iterations", "over_budget"}
    assert set(first) == keys
    assert [w["name"] for w in first["wheels"]] == ["fl", "rl", "fr", "rr"]
    for line, field in [
        ('{"t": NaN, "pose": [0, 0, 0]}', "t"),
        ('{"t": 0.01, "pose": [0, 0, Infinity]}', "pose[2]"),
        ("not json", "request"),
        ('{"t": 0.01, "pose": [0, 0, 0], "reference": []}', "reference"),
        ('{"t": 0.01, "pose": [0, 0, 0], "angles": [0]}', "angles"),
        ("[]", "request"),
    ]:
        ans = server.ask(line)
        assert set(ans) == {"error"} and ans["error"].startswith(f"{field}: "), ans
    second = server.ask(json.dumps({"t": 0.01, "pose": [0, 0, 0]}))
    assert "command" in second
    assert server.ask('{"reset": true}') == {"reset": True}
    again = server.ask(good)  # after a reset the planner starts over: the first answer again
    assert again["command"] == first["command"] and again["status"] == first["status"]
    code, rest, err = server.close()
    assert code == 0 and rest == "" and "Traceback" not in err


def test_blank_lines_get_no_answer_and_eof_exits_0() -> None:
    proc = subprocess.run(
        [sys.executable, "-m", "swmr_cli.cli", "serve", str(LAYOUT), "--ref", str(REF)],
        input='\n{"t": 0, "pose": [0, 0, 0]}\n\n   \n{"reset": true}\n',
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert len(lines) == 2 and "command" in json.loads(lines[0])
    assert json.loads(lines[1]) == {"reset": True}


def test_serve_plans_on_a_budget_by_default() -> None:
    """Without time_budget_ms in the layout, serve plans on half of tau (5 ms at 100 Hz), and
    every reply says whether it overran it; --budget-ms sets another, 0 none."""
    import swmr_cli as swmr
    from swmr_cli.serve import Server as InProcess

    model = swmr.load_layout(LAYOUT)
    assert InProcess(model).model.time_budget_ms == pytest.approx(0.5 * model.tau * 1e3)
    assert InProcess(model, budget=False).model.time_budget_ms is None
    answer = InProcess(model).answer(
        json.dumps({"t": 0, "pose": [0, 0, 0], "reference": [[0.001 * k, 0, 0] for k in range(7)]})
    )
    assert answer is not None and isinstance(answer["over_budget"], bool)


def test_bad_layout_or_reference_exit_2_with_one_line(tmp_path: Path) -> None:
    code, text = run("serve", str(tmp_path / "missing.toml"))
    assert code == 2 and "missing.toml" in text and "Traceback" not in text
    bad = tmp_path / "ref.csv"
    bad.write_text("t,x,y,psi\n0,0,0,nan\n1,1,0,0\n")
    code, text = run("serve", str(LAYOUT), "--ref", str(bad))
    assert code == 2 and "ref.csv" in text and "Traceback" not in text


def test_wrapped_reference_windows_are_continued() -> None:
    """A client that sends its reference windows (and poses) with yaw wrapped to (-pi, pi],
    as odometry does, gets the commands of one that sends them unwrapped: the paper reference
    spins through several turns."""
    import math

    import swmr_cli as swmr
    from swmr_cli.serve import Server as InProcess

    model = swmr.load_layout(LAYOUT)
    ref = swmr.resample(swmr.read_reference(REF), model.tau)
    plain, wrapped = InProcess(model, budget=False), InProcess(model, budget=False)
    pose = ref[0, 1:4].copy()
    nu0 = (ref[1, 1:4] - ref[0, 1:4]) / model.tau
    c, s = math.cos(pose[2]), math.sin(pose[2])
    velocity = [c * nu0[0] + s * nu0[1], -s * nu0[0] + c * nu0[1], nu0[2]]
    wraps = 0
    for k in range(ref.shape[0] - 1):  # psi passes pi at about k = 70
        win = swmr.window(ref, k, model.K)
        wrapped_win = win.copy()
        wrapped_win[:, 2] = [math.remainder(p, 2 * math.pi) for p in win[:, 2]]
        wraps += int(np.any(np.abs(np.diff(wrapped_win[:, 2])) > math.pi))
        wrapped_pose = [pose[0], pose[1], math.remainder(pose[2], 2 * math.pi)]
        a = plain.plan(_request(k, list(pose), velocity, win))
        b = wrapped.plan(_request(k, wrapped_pose, velocity, wrapped_win))
        np.testing.assert_allclose(a["command"], b["command"], rtol=0, atol=1e-6)
        velocity = a["command"]
        pose = swmr.integrate(pose, np.array(velocity), model.tau)
    assert wraps > 0  # some windows did straddle the wrap


def _request(k: int, pose: list[float], velocity: list[float], win: np.ndarray) -> Any:
    from swmr_cli.serve import Request

    return Request(
        t=0.01 * k,
        pose=np.array(pose),
        velocity=np.array(velocity),
        angles=None,
        reference=np.array(win),
    )
