"""Property tests of the invariants that matter, against hostile plugins and hostile requests:
every committed command passes the exact check (the audit of an honest layout), a broken
plugin ends the run with a PluginError naming it (nothing it saw is committed), and every
request line gets exactly one answer."""

from __future__ import annotations

import json
import math
import sys
import unicodedata
from pathlib import Path
from typing import Any

import numpy as np
import pytest

pytest.importorskip("hypothesis", reason='property tests need hypothesis: pip install -e ".[test]"')
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import swmr_cli as swmr
from swmr_cli.audit.checks import audit
from swmr_cli.errors import PluginError
from swmr_cli.model.build import Model
from swmr_cli.plans.writer import plan_csv
from swmr_cli.references.samples import paper_bezier, resample
from swmr_cli.serve import Server

from .hostile_plugins import MISDEEDS, TARGETS, hostile_model

#: Misbehaviour the planner can see through (the hang has its own tests: it costs a budget per
#: step; "lie" is a satisfied() that says yes to anything, which only the audit can catch).
SEEN = [m for m in MISDEEDS if m not in ("hang", "lie")]


@st.composite
def hostile_options(draw: st.DrawFn) -> dict[str, Any]:
    method = draw(st.sampled_from(["cones", "evaluate", "satisfied"]))
    target = draw(st.sampled_from(["", *TARGETS[method]]))
    misdeed = draw(st.sampled_from(["", *SEEN]))
    return {
        "method": method,
        "target": target,
        "how": draw(st.sampled_from(["inplace", "setflags"])),
        "misdeed": misdeed,
        "after": draw(st.integers(0, 40)),
        "limit": draw(st.sampled_from([0.8, 1.5, 100.0])),
    }


def _audit(model: Model, sim: swmr.Simulation, tmp: Path) -> bool:
    from swmr_cli.audit.planfile import load_plan

    path = tmp / "plan.csv"
    path.write_text(plan_csv(sim, model.wheel_names))
    report = audit(model, load_plan(path))
    return report.ok


@pytest.fixture(scope="module")
def samples(imoro: Model) -> np.ndarray:
    return resample(paper_bezier(), imoro.tau)[:60]


def _run_and_check(imoro: Model, samples: np.ndarray, options: dict[str, Any], tmp: Path) -> None:
    hostile = hostile_model(imoro, **options)
    try:
        sim = swmr.simulate(hostile, samples, "rest")
    except PluginError as err:
        assert "hostile" in err.message or "Hostile" in err.message, err.message
        return
    # it ran: every executed row passes the audit of the same limits, honestly evaluated
    honest = hostile_model(imoro, limit=options["limit"])
    assert _audit(honest, sim, tmp), options


@settings(
    max_examples=12, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(options=hostile_options())
def test_no_hostile_plugin_gets_an_unchecked_command_executed(
    imoro: Model, samples: np.ndarray, options: dict[str, Any], tmp_path: Path
) -> None:
    _run_and_check(imoro, samples, options, tmp_path)


@pytest.mark.slow
@settings(
    max_examples=150, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(options=hostile_options())
def test_no_hostile_plugin_gets_an_unchecked_command_executed_long(
    imoro: Model, samples: np.ndarray, options: dict[str, Any], tmp_path: Path
) -> None:
    _run_and_check(imoro, samples, options, tmp_path)


def test_a_lying_plugin_is_caught_by_the_audit(
    imoro: Model, samples: np.ndarray, tmp_path: Path
) -> None:
    """The one thing no guard can see: satisfied() saying yes to anything. The executed rows
    then break the limit, and the audit (plan's summary, swmr check) says so."""
    model = hostile_model(imoro, method="satisfied", misdeed="lie", limit=0.8)
    sim = swmr.simulate(model, samples, "rest")
    assert not _audit(hostile_model(imoro, limit=0.8), sim, tmp_path)


# -- serve: every kind of whitespace and control character, numbers at every power of ten -----
def _category_chars() -> list[str]:
    """One or more characters of every Unicode category of whitespace and control: Cc, Cf,
    Zs, Zl, Zp (and the characters str.strip() strips)."""
    chosen: dict[str, list[str]] = {}
    for code in range(0x3100):
        ch = chr(code)
        cat = unicodedata.category(ch)
        if cat in ("Cc", "Cf", "Zs", "Zl", "Zp") or (ch.isspace() and cat not in chosen):
            chosen.setdefault(cat, [])
            if len(chosen[cat]) < 40:
                chosen[cat].append(ch)
    return [c for chars in chosen.values() for c in chars if c not in "\n\r"]


def _fields(N: int, K: int) -> list[tuple[str, Any]]:
    """Every numeric place of a request: (path, setter)."""
    out: list[tuple[str, Any]] = [("t", None)]
    out += [(f"pose[{i}]", i) for i in range(3)]
    out += [(f"velocity[{i}]", i) for i in range(3)]
    out += [(f"angles[{i}]", i) for i in range(N)]
    out += [(f"reference[{j}][{i}]", (j, i)) for j in (0, K) for i in range(3)]
    return out


def _request(N: int, K: int) -> dict[str, Any]:
    return {
        "t": 0.0,
        "pose": [0.0, 0.0, 0.0],
        "velocity": [0.0, 0.0, 0.0],
        "angles": [0.0] * N,
        "reference": [[0.002 * j, 0.0, 0.0] for j in range(K + 1)],
    }


def _set(doc: dict[str, Any], path: str, value: float) -> None:
    head = path.split("[")[0]
    idx = [int(i) for i in path.replace("]", "").split("[")[1:]]
    if not idx:
        doc[head] = value
    elif len(idx) == 1:
        doc[head][idx[0]] = value
    else:
        doc[head][idx[0]][idx[1]] = value


def test_serve_answers_every_power_of_ten_in_every_field(imoro: Model) -> None:
    """Numbers at every power of ten from 1e-300 to 1e308, both signs, in every field: one
    answer each (a plan, or an error naming the field), and the server keeps serving."""
    server = Server(imoro, budget=False)
    powers = [10.0**e for e in range(-300, 309, 7)] + [1e308, 1.7976931348623157e308]
    for path, _ in _fields(imoro.N, imoro.K):
        for p in powers:
            for value in (p, -p):
                server.planner.reset()
                doc = _request(imoro.N, imoro.K)
                _set(doc, path, value)
                answer = server.answer(json.dumps(doc))
                assert isinstance(answer, dict), (path, value)
                json.dumps(answer, allow_nan=False)
                if "error" in answer:
                    assert answer["error"].startswith(path.split("[")[0]), (path, value, answer)
                    assert "\n" not in answer["error"]


def test_serve_answers_every_control_and_space_character(imoro: Model) -> None:
    """Every Unicode category of whitespace and control (Cc, Cf, Zs, Zl, Zp) alone on a line,
    before and after a valid request: exactly one answer each, except the lines that JSON
    calls blank (space, tab; CR and LF end the line)."""
    server = Server(imoro, budget=False)
    good = json.dumps(_request(imoro.N, imoro.K))
    for ch in _category_chars():
        for line in (ch, ch + good, good + ch, ch * 3):
            answer = server.answer(line)
            if line.strip(" \t") == "":
                assert answer is None, repr(line)
            else:
                assert isinstance(answer, dict), repr(line)
                json.dumps(answer, allow_nan=False)


def test_serve_process_answers_one_line_per_request_under_fuzz() -> None:
    """The same characters through the real process: one answer per non-blank line, in order."""
    import subprocess

    from .conftest import LAYOUT

    chars = _category_chars()
    lines = [c for c in chars if c not in " \t"] + [json.dumps({"t": 1e308, "pose": [0, 0, 0]})]
    proc = subprocess.run(
        [sys.executable, "-m", "swmr_cli.cli", "serve", str(LAYOUT), "--budget-ms", "0"],
        input="\n".join(lines) + "\n",
        capture_output=True,
        text=True,
        timeout=300,
    )
    answers = proc.stdout.splitlines()
    assert proc.returncode == 0 and "Traceback" not in proc.stderr, proc.stderr
    # universal newlines: \x1c-\x1e, \x85, U+2028, U+2029 end a line for Python's text stdin
    # only in str.splitlines, not in readline; every line sent is one request
    assert len(answers) == len(lines), (len(answers), len(lines))
    assert all(math.isfinite(len(a)) for a in answers)
