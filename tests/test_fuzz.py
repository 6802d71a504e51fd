"""Property-based fuzzing of layouts, references and ``swmr serve`` requests (hypothesis).

Every generated case must end in one of three ways: a plan that ``swmr check`` accepts (exit 0);
exit 1 with a warning (the input was valid but no feasible command existed somewhere); or exit
2 with one ``error:`` line and no traceback (and no output file). Every Python warning is an
error while the CLI runs, so a raw numpy warning fails the case. Profiles (tests/conftest.py):
``ci`` (derandomized, few examples) by default, ``SWMR_FUZZ=long`` for a longer search.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import pytest

hypothesis = pytest.importorskip("hypothesis", reason="fuzzing needs hypothesis (test extra)")
from hypothesis import event, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

from swmr_cli.cli import app  # noqa: E402
from swmr_cli.model.build import build_model  # noqa: E402
from swmr_cli.model.config import load_config  # noqa: E402
from swmr_cli.serve import Server  # noqa: E402

from .conftest import LAYOUT, ROOT  # noqa: E402


def examples(n: int) -> int:
    """``n`` examples in CI, 20 times as many with SWMR_FUZZ=long (a test's own max_examples
    overrides its profile's, so it is scaled here)."""
    return 20 * n if os.environ.get("SWMR_FUZZ") == "long" else n


ENTRY = "import sys; from swmr_cli.cli import main; sys.argv[0] = 'swmr'; main()"
NUMBER_WORDS = ("nan", "inf", "-inf")


def invoke(*args: str) -> Any:
    """``swmr ARGS`` through CliRunner, every warning an error."""
    from typer.testing import CliRunner

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return CliRunner().invoke(app, list(args))


def assert_outcome(res: Any, layout: Path, out: Path) -> int:
    """One of the three allowed endings (see the module docstring); the exit code."""
    text = res.stderr
    assert "Traceback" not in res.output, res.output
    assert res.exception is None or isinstance(res.exception, SystemExit), (
        repr(res.exception),
        text,
    )
    assert "Warning:" not in text, text  # a raw Python warning line
    code = res.exit_code
    event(f"exit {code}")  # pytest --hypothesis-show-statistics shows how the cases ended
    assert code in (0, 1, 2), (code, text)
    if code == 2:
        line = text.strip()
        assert line.startswith("error:") and "\n" not in line, text
        assert not out.exists(), "an output file after exit 2"
    elif code == 1:
        assert "warning:" in text, text
    else:
        check = invoke("check", str(layout), str(out))
        assert check.exit_code == 0, check.output
    return code


# --------------------------------------------------------------------------------------------
# Layouts
# --------------------------------------------------------------------------------------------

LAYOUT_BREAKAGES = ("one wheel", "huge", "duplicate name", "empty name", "bad name",
                    "one point", "steer_rate", "speed max", "no wheels", "no limits",
                    "no steer_rate", "position type", "position nan", "position length", "tau",
                    "unknown key", "unknown term", "no max")  # fmt: skip
BAD_NUMBERS = [math.nan, math.inf, -math.inf, 0.0, -1.0, "fast", True, [1.0], 1e308]


def _toml(value: Any) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return json.dumps(value)
    return "[" + ", ".join(_toml(v) for v in value) + "]"


def layout_text(doc: dict[str, Any]) -> str:
    """The layout TOML (written by hand: tomli_w refuses some of the broken values)."""
    lines = []
    robot = doc.get("robot", {})
    lines.append("[robot]")
    if "name" in robot:
        lines.append(f"name = {_toml(robot['name'])}")
    for w in robot.get("wheels", []):
        lines.append("[[robot.wheels]]")
        lines += [f"{k} = {_toml(v)}" for k, v in w.items()]
    for table in ("limits", "planner"):
        if table in doc:
            lines.append(f"[{table}]")
            lines += [f"{k} = {_toml(v)}" for k, v in doc[table].items()]
    for c in doc.get("constraints", []):
        lines.append("[[constraints]]")
        lines += [f"{k} = {_toml(v)}" for k, v in c.items()]
    return "\n".join(lines) + "\n"


@st.composite
def layouts(draw: st.DrawFn) -> dict[str, Any]:
    """Layouts, mostly valid, with every kind of breakage of the issue."""
    n = draw(st.integers(2, 16))
    scale = draw(st.sampled_from([0.3, 1e-3, 0.05, 1.0, 3.0, 1e-9, 1e3]))
    shape = draw(st.sampled_from(["polygon", "polygon", "random", "colinear", "origin"]))
    if shape == "polygon":
        a = 2 * np.pi * np.arange(n) / n + draw(st.floats(0, 1))
        pos = scale * np.column_stack([np.cos(a), np.sin(a)])
    elif shape == "random":
        seed = draw(st.integers(0, 2**16))
        pos = scale * np.random.default_rng(seed).uniform(-1, 1, (n, 2))
    elif shape == "colinear":
        pos = scale * np.column_stack([np.linspace(-1, 1, n), np.zeros(n)])
    else:  # one wheel at the origin, the others around it
        a = 2 * np.pi * np.arange(n) / max(n - 1, 1)
        pos = scale * np.column_stack([np.cos(a), np.sin(a)])
        pos[0] = 0.0
    wheels: list[dict[str, Any]] = [
        {"name": f"w{i}", "position": [float(x), float(y)]} for i, (x, y) in enumerate(pos)
    ]
    doc: dict[str, Any] = {
        "robot": {"name": "fuzz", "wheels": wheels},
        "limits": {"steer_rate": draw(st.floats(0.5, 40))},
        "planner": {"tau": 0.01, "horizon": draw(st.sampled_from([2, 4, 6]))},
        "constraints": [{"type": "wheel_speed", "max": draw(st.floats(0.05, 10))}],
    }
    breakage = draw(st.sampled_from(["none"] * len(LAYOUT_BREAKAGES) + list(LAYOUT_BREAKAGES)))
    if breakage == "duplicate name":
        wheels[-1]["name"] = wheels[0]["name"]
    elif breakage == "empty name":
        wheels[0]["name"] = ""
    elif breakage == "bad name":
        wheels[0]["name"] = "1 wheel"
    elif breakage == "one wheel":
        del wheels[1:]
    elif breakage == "huge":
        wheels[-1]["position"] = [1e7, 0.0]
    elif breakage == "one point":
        for w in wheels:
            w["position"] = [scale, -scale]
    elif breakage == "steer_rate":
        doc["limits"]["steer_rate"] = draw(st.sampled_from(BAD_NUMBERS))
    elif breakage == "speed max":
        doc["constraints"][0]["max"] = draw(st.sampled_from(BAD_NUMBERS))
    elif breakage == "no wheels":
        del doc["robot"]["wheels"]
    elif breakage == "no limits":
        del doc["limits"]
    elif breakage == "no steer_rate":
        doc["limits"] = {}
    elif breakage == "position type":
        wheels[0]["position"] = "front"
    elif breakage == "position nan":
        wheels[-1]["position"] = [math.nan, 0.1]
    elif breakage == "position length":
        wheels[0]["position"] = [0.1]
    elif breakage == "tau":
        doc["planner"]["tau"] = draw(st.sampled_from(BAD_NUMBERS))
    elif breakage == "unknown key":
        doc["limits"]["stear_rate"] = 3.0
    elif breakage == "unknown term":
        doc["constraints"][0]["type"] = "wheel_sped"
    elif breakage == "no max":
        del doc["constraints"][0]["max"]
    return doc


@pytest.fixture(scope="module")
def fuzz_ref(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A short slow line with a quarter turn (20 periods)."""
    path = tmp_path_factory.mktemp("fuzzref") / "ref.csv"
    t = np.linspace(0, 0.2, 21).tolist()
    rows = "".join(f"{v!r},{0.1 * v!r},{0.05 * v!r},{0.5 * v!r}\n" for v in t)
    path.write_text("t,x,y,psi\n" + rows)
    return path


@pytest.mark.slow
@settings(max_examples=examples(20))
@given(doc=layouts(), start=st.sampled_from(["rest", "reference"]))
def test_fuzz_layouts(
    doc: dict[str, Any], start: str, fuzz_ref: Path, tmp_path_factory: pytest.TempPathFactory
) -> None:
    folder = tmp_path_factory.mktemp("layout")
    layout = folder / "fuzz.toml"
    layout.write_text(layout_text(doc))
    out = folder / "plan.csv"
    res = invoke("plan", str(layout), "--ref", str(fuzz_ref), "-q", "-o", str(out), "--start",
                 start)  # fmt: skip
    assert_outcome(res, layout, out)


# --------------------------------------------------------------------------------------------
# References
# --------------------------------------------------------------------------------------------


@st.composite
def references(draw: st.DrawFn) -> bytes:
    """Reference files, mostly valid, with every kind of breakage of the issue."""
    n = draw(st.integers(2, 30))
    dt = draw(st.sampled_from([0.01, 0.02, 0.005, 0.1]))
    speed = draw(st.floats(0.0, 1.0))
    spin = draw(st.floats(-3.0, 3.0))
    t = dt * np.arange(n)
    x = speed * t
    y = draw(st.floats(-1e5, 1e5)) + 0.2 * speed * t
    psi = draw(st.floats(-10, 10)) + spin * t
    cols = [t, x, y, psi]
    breakage = draw(
        st.sampled_from(
            ["none"] * 5
            + ["wrapped", "wrapped", "non-monotonic", "duplicate", "nan", "jump", "one row"]
            + ["empty", "garbage", "huge", "semicolon", "header only", "missing column"]
            + ["text cell", "extra columns", "bom", "blank lines"]
        )
    )
    at = draw(st.integers(1, n - 1))
    if breakage == "wrapped":
        cols[3] = np.angle(np.exp(1j * psi))
    elif breakage == "non-monotonic":
        t[at] = t[at - 1] - dt
    elif breakage == "duplicate":
        for c in cols:
            c[at] = c[at - 1]
    elif breakage == "nan":
        cols[draw(st.integers(0, 3))][at] = draw(st.sampled_from([math.nan, math.inf]))
    elif breakage == "jump":
        cols[draw(st.integers(1, 3))][at:] += draw(st.sampled_from([0.5, 5.0, 100.0, 7.0]))
    elif breakage == "huge":
        cols[draw(st.integers(0, 3))][at] = draw(st.sampled_from([1e300, -1e300, 1e7, 2e6]))
    if breakage == "one row":
        cols = [c[:1] for c in cols]
    header = "t,x,y,psi"
    sep = ";" if breakage == "semicolon" else ","
    lines = [header.replace(",", sep)]
    lines += [sep.join(repr(float(c[i])) for c in cols) for i in range(cols[0].size)]
    if breakage == "missing column":
        lines = [ln.rsplit(sep, 1)[0] for ln in lines]
    elif breakage == "text cell":
        lines[at] = lines[at].replace(lines[at].split(sep)[1], "north", 1)
    elif breakage == "extra columns":
        lines = [ln + sep + ("speed" if i == 0 else "1.0") for i, ln in enumerate(lines)]
    elif breakage == "blank lines":
        lines.insert(at, "")
    text = "\n".join(lines) + "\n"
    if breakage == "header only":
        text = header + "\n"
    if breakage == "empty":
        return b""
    if breakage == "garbage":
        return draw(st.binary(min_size=1, max_size=200))
    data = text.encode()
    return b"\xef\xbb\xbf" + data if breakage == "bom" else data


@pytest.mark.slow
@settings(max_examples=examples(30))
@given(
    data=references(),
    start=st.sampled_from(["rest", "reference"]),
    fmt=st.sampled_from(["csv", "json"]),
)
def test_fuzz_references(
    data: bytes, start: str, fmt: str, tmp_path_factory: pytest.TempPathFactory
) -> None:
    folder = tmp_path_factory.mktemp("ref")
    ref = folder / "ref.csv"
    ref.write_bytes(data)
    out = folder / f"plan.{fmt}"
    res = invoke("plan", str(LAYOUT), "--ref", str(ref), "-q", "-o", str(out), "--start", start)
    code = assert_outcome(res, LAYOUT, out)
    if code == 0 and fmt == "json":  # JSON never holds a non-finite number
        json.loads(out.read_text(), parse_constant=lambda c: pytest.fail(f"{c} in {out}"))


# --------------------------------------------------------------------------------------------
# swmr serve requests
# --------------------------------------------------------------------------------------------

SERVE_LAYOUT = ROOT / "layouts" / "tri.toml"


@pytest.fixture(scope="module")
def server_model() -> Any:
    return build_model(load_config(SERVE_LAYOUT))


def valid_request(N: int, K: int) -> dict[str, Any]:
    return {
        "t": 0.0,
        "pose": [0.0, 0.0, 0.0],
        "reference": [[0.002 * j, 0.0, 0.0] for j in range(K + 1)],
    }


JSON_SCALARS = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(10**30), 10**30),
    st.floats(allow_nan=False, allow_infinity=False),
    st.text(max_size=5),
)
JSON_VALUES = st.recursive(
    JSON_SCALARS,
    lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=5), inner),
    max_leaves=12,
)


REQUEST_CHANGES = ("valid", "missing", "value", "length", "extra", "nan", "huge", "text",
                   "json", "velocity", "angles", "reset")  # fmt: skip


@st.composite
def requests(draw: st.DrawFn, N: int, K: int) -> str:
    """A request line: a valid one changed in one way, or raw garbage."""
    doc: dict[str, Any] = valid_request(N, K)
    how = draw(st.sampled_from(REQUEST_CHANGES))
    field = draw(st.sampled_from(["t", "pose", "reference"]))
    if how == "missing":
        del doc[field]
    elif how == "value":
        doc[field] = draw(JSON_VALUES)
    elif how == "length":
        doc[field] = [0.0] * draw(st.integers(0, 9)) if field != "reference" else doc[field][:-1]
    elif how == "extra":
        doc[draw(st.text(min_size=1, max_size=6))] = draw(JSON_VALUES)
    elif how == "velocity":
        doc["velocity"] = draw(st.lists(st.floats(-5, 5), min_size=0, max_size=4))
    elif how == "angles":
        doc["angles"] = draw(st.lists(st.floats(-4, 4), min_size=N - 1, max_size=N + 1))
    elif how == "reset":
        doc = {"reset": draw(st.sampled_from([True, False, 1, "yes"]))}
    line = json.dumps(doc)
    if how == "nan":
        line = line.replace("0.0", draw(st.sampled_from(["NaN", "Infinity", "-Infinity"])), 1)
    elif how == "huge":
        line = line.replace("0.0", draw(st.sampled_from(["1e400", "1e300", "-1e308", "1e7"])), 1)
    elif how == "text":
        line = line[: draw(st.integers(0, max(len(line) - 1, 0)))]
    elif how == "json":
        line = draw(st.text(max_size=40).filter(lambda s: "\n" not in s and "\r" not in s))
    return line


@pytest.mark.slow
@settings(max_examples=examples(100))
@given(data=st.data())
def test_fuzz_serve_requests(server_model: Any, data: st.DataObject) -> None:
    m = server_model
    server = Server(m)
    good = json.dumps(valid_request(m.N, m.K))
    for _ in range(3):
        line = data.draw(requests(m.N, m.K))
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            ans = server.answer(line)
            if ans is None:
                assert not line.strip(" \t\r\n")
                continue
            text = json.dumps(ans, allow_nan=False)  # always a finite JSON object
            assert isinstance(ans, dict)
            if "error" in ans:
                assert isinstance(ans["error"], str) and ans["error"] and "\n" not in ans["error"]
            else:
                assert set(ans) in ({"reset"}, {"t", "command", "wheels", "status", "solve_ms",
                                                "iterations", "over_budget"}), text  # fmt: skip
            after = server.answer(good)  # and the server keeps serving
        assert after is not None and "command" in after, after


def test_serve_process_survives_a_fuzzed_batch(server_model: Any) -> None:
    """A batch of fuzzed lines through the real process: one answer per request line, in
    order, the process still serving at the end and exiting 0 at end of input."""
    m = server_model
    good = json.dumps(valid_request(m.N, m.K))
    rng = np.random.default_rng(8)
    pieces = ['{"t": NaN, "pose": [0, 0, 0]}', "[1, 2", '{"t": 0, "pose": [0, 0]}', "null",
              '{"t": 0, "pose": [0, 0, 1e400], "reference": []}', '"\\ud800"', "{}" * 3,
              '{"reset": true}', "[" * 100000 + "]" * 100000, "\x00\x01", good]  # fmt: skip
    batch = [pieces[i] for i in rng.integers(0, len(pieces), 60)] + [good]
    proc = subprocess.run(
        [sys.executable, "-c", ENTRY, "serve", str(SERVE_LAYOUT)],
        input="\n".join(batch) + "\n",
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
    )
    assert proc.returncode == 0, proc.stderr
    assert "Traceback" not in proc.stderr and "Warning" not in proc.stderr, proc.stderr
    answers = [json.loads(ln) for ln in proc.stdout.splitlines()]
    assert len(answers) == len(batch)
    for line, ans in zip(batch, answers, strict=True):
        assert ("error" in ans) != (line == good or line == '{"reset": true}'), (line[:80], ans)
    assert "command" in answers[-1]


def test_serve_error_for_a_field_name_with_a_newline_is_one_line() -> None:
    """Found by the fuzzing: an unknown (or repeated) field named "\\n" gave a two-line error."""
    from swmr_cli.serve import parse_request

    for line in ('{"t": 0, "a\\nb": 1}', '{"\\n": 1, "\\n": 2}'):
        ans = parse_request(line, 3, 8, False)
        assert isinstance(ans, dict) and "\n" not in ans["error"], ans
        assert '"a\\nb"' in ans["error"] or '"\\n"' in ans["error"]
    assert parse_request('{"t": 0, "speed": 1}', 3, 8, False) == {
        "error": "speed: unknown field; use t, pose, velocity, angles, reference, reset"
    }
