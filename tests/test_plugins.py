"""Plugin discovery and the plugin contract, with fake distributions and the real swmr-keepout.

Fake distributions are ``*.dist-info`` folders (METADATA + entry_points.txt) and small modules in
``tmp_path``, put on ``sys.path``: importlib.metadata finds them exactly as it finds installed
wheels, so ``registry.find`` / ``load`` / ``describe`` see them like third-party packages.
"""

from __future__ import annotations

import csv
import importlib
import importlib.metadata
import json
import math
import subprocess
import sys
import textwrap
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from typer.testing import CliRunner

from swmr_cli.cli import app
from swmr_cli.closed_loop import simulate
from swmr_cli.errors import PluginError
from swmr_cli.model.build import build_model
from swmr_cli.model.config import load_config
from swmr_cli.model.registry import describe, describe_all, find, load, resolve
from swmr_cli.references.samples import paper_bezier, resample
from swmr_cli.status import Status
from swmr_cli.terms import ConstraintTerm, LayoutTerm

from .conftest import ROOT, read_plan

runner = CliRunner()
WIDE = {"COLUMNS": "200"}
LAYOUT = ROOT / "layouts" / "imoro.toml"
REF = ROOT / "examples" / "paper_bezier.csv"
BUILTIN_CONSTRAINTS = ["acceleration", "chassis_velocity", "velocity_direction", "wheel_speed"]

# --------------------------------------------------------------------------------------------
# Fake distributions
# --------------------------------------------------------------------------------------------

GOOD_MODULE = '''
"""A well-behaved third-party plugin module (fake)."""
import numpy as np
from pydantic import PositiveFloat

from swmr_cli.expressions import Affine, soc, soc_batch
from swmr_cli.terms import ConstraintTerm, Evaluation, LayoutTerm, TermOptions


class LinearSpeedOptions(TermOptions):
    limit: PositiveFloat


class LinearSpeed(ConstraintTerm):
    """Fake: cap the chassis linear speed ||(vx, vy)|| at every step."""

    Options = LinearSpeedOptions
    time_varying = False

    def cones(self, h):
        t = Affine.constant(np.array([self.options.limit]), h.n)
        return [soc_batch([soc(t, h.nu(k)[0:2]) for k in range(1, h.K + 1)])]

    def evaluate(self, traj):
        used = np.hypot(traj.nu[:, 0], traj.nu[:, 1])
        return [Evaluation("fake_speed", used, self.options.limit, "m/s")]


class TriangleOptions(TermOptions):
    radius: PositiveFloat = 0.3


class Triangle(LayoutTerm):
    """Fake: three wheels on a circle."""

    Options = TriangleOptions

    def wheels(self):
        r = self.options.radius
        return [(f"w{i}", (r * np.cos(2 * np.pi * i / 3), r * np.sin(2 * np.pi * i / 3)))
                for i in range(3)]
'''

BROKEN_MODULE = """
raise RuntimeError("fake plugin exploded on import")
"""

CONTRACT_MODULE = '''
"""Plugins that import fine but break the contract (fake)."""
import numpy as np

from swmr_cli.expressions import Affine, soc
from swmr_cli.terms import ConstraintTerm, Evaluation, TermOptions


class NotATerm:
    """Has the right methods but is no ConstraintTerm."""

    Options = TermOptions

    def __init__(self, options, positions, wheel_names):
        pass

    def cones(self, h):
        return []

    def evaluate(self, traj):
        return []


class BadCones(ConstraintTerm):
    """cones() returns a bare Affine, not a Cone."""

    def cones(self, h):
        return [h.nu(1)]

    def evaluate(self, traj):
        return []


class Liar(ConstraintTerm):
    """Claims time_varying = False but bounds u^1 = nu^1 - nu^0 (depends on h.nu0)."""

    time_varying = False

    def cones(self, h):
        return [soc(Affine.constant(np.array([100.0]), h.n), h.u(1))]

    def evaluate(self, traj):
        return [Evaluation("liar", np.zeros(traj.nu.shape[0]), 1.0)]


class Explodes(ConstraintTerm):
    """Valid cones; evaluate() raises on every trajectory."""

    time_varying = False

    def cones(self, h):
        return [soc(Affine.constant(np.array([100.0]), h.n), h.nu(1))]

    def evaluate(self, traj):
        raise ZeroDivisionError("fake evaluate divided by zero")


class BadAbout(ConstraintTerm):
    """Valid period cones on nu^1; about() (the set about the iterate) writes on nu^2."""

    def cones(self, h):
        return [soc(Affine.constant(np.array([100.0]), h.n), h.nu(1))]

    def about(self, h, nu_hat):
        return [soc(Affine.constant(np.array([100.0]), h.n), h.nu(2))]

    def evaluate(self, traj):
        return []


class WritesItsIterate(BadAbout):
    """about() writes into the iterate it was given (a read-only copy)."""

    def about(self, h, nu_hat):
        nu_hat[0, 0] = 1e9
        return self.cones(h)


class ExplodesLater(Explodes):
    """evaluate() passes the one-row start check and raises on a planned horizon."""

    def evaluate(self, traj):
        if traj.nu.shape[0] > 1:
            raise ZeroDivisionError("fake evaluate divided by zero")
        return [Evaluation("explodes_later", np.zeros(1), 1.0)]
'''

TWIN = "[swmr.constraints]\ntwin = fake_good_mod:LinearSpeed\n"

#: distribution dir name -> (Name, Version, entry_points.txt text)
FAKE_DISTS: dict[str, tuple[str, str, str]] = {
    "swmr_fakespeed-1.2.3": (
        "swmr-fakespeed",
        "1.2.3",
        """
        [swmr.constraints]
        fake_speed = fake_good_mod:LinearSpeed

        [swmr.layouts]
        fake_triangle = fake_good_mod:Triangle
        """,
    ),
    # entry name sorts first although the distribution name sorts last
    "zzz_swmr_first-0.9": (
        "zzz-swmr-first",
        "0.9",
        "[swmr.constraints]\naaa_first = fake_good_mod:LinearSpeed\n",
    ),
    # the same entry name from two distributions: ordered by distribution name
    "swmr_twin_b-2.0": ("swmr-twin-b", "2.0", TWIN),
    "swmr_twin_a-1.0": ("swmr-twin-a", "1.0", TWIN),
    "swmr_broken-0.0.1": (
        "swmr-broken",
        "0.0.1",
        "[swmr.constraints]\nbroken_import = fake_broken_mod:Whatever\n",
    ),
    "swmr_contract-0.3.0": (
        "swmr-contract",
        "0.3.0",
        """
        [swmr.constraints]
        not_a_term = fake_contract_mod:NotATerm
        bad_cones = fake_contract_mod:BadCones
        liar = fake_contract_mod:Liar
        explodes = fake_contract_mod:Explodes
        explodes_later = fake_contract_mod:ExplodesLater
        bad_about = fake_contract_mod:BadAbout
        writes_its_iterate = fake_contract_mod:WritesItsIterate
        """,
    ),
}
FAKE_MODULES = {
    "fake_good_mod": GOOD_MODULE,
    "fake_broken_mod": BROKEN_MODULE,
    "fake_contract_mod": CONTRACT_MODULE,
}
FAKE_CONSTRAINTS = [
    "aaa_first",
    "bad_about",
    "bad_cones",
    "broken_import",
    "explodes",
    "explodes_later",
    "fake_speed",
    "liar",
    "not_a_term",
    "writes_its_iterate",
]


@pytest.fixture
def fakes(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """Install the fake distributions into a folder on sys.path; forget their modules after."""
    site = tmp_path / "site"
    site.mkdir()
    for folder, (name, version, eps) in FAKE_DISTS.items():
        info = site / f"{folder}.dist-info"
        info.mkdir()
        (info / "METADATA").write_text(f"Metadata-Version: 2.1\nName: {name}\nVersion: {version}\n")
        (info / "entry_points.txt").write_text(textwrap.dedent(eps).lstrip())
    for mod, text in FAKE_MODULES.items():
        (site / f"{mod}.py").write_text(text)
    monkeypatch.syspath_prepend(str(site))  # also invalidates import caches
    yield site
    for mod in FAKE_MODULES:
        sys.modules.pop(mod, None)
    importlib.invalidate_caches()


def _layout(tmp_path: Path, extra: str, name: str = "layout.toml") -> Path:
    p = tmp_path / name
    p.write_text(LAYOUT.read_text() + "\n" + textwrap.dedent(extra))
    return p


def _short_samples(tau: float = 0.01, steps: int = 12) -> np.ndarray:
    return resample(paper_bezier(), tau)[: steps + 1]


# --------------------------------------------------------------------------------------------
# Phase 1 and 2: find / load / describe
# --------------------------------------------------------------------------------------------


def test_find_sorted_deterministic_alongside_builtins(fakes: Path) -> None:
    found = find("swmr.constraints")
    keys = [(f.name, f.distribution) for f in found]
    assert keys == sorted(keys)
    names = [f.name for f in found]
    for n in BUILTIN_CONSTRAINTS + FAKE_CONSTRAINTS:
        assert n in names
    assert names[0] == "aaa_first"  # by entry name, not by distribution ("zzz-swmr-first")
    twins = [(f.distribution, f.version) for f in found if f.name == "twin"]
    assert twins == [("swmr-twin-a", "1.0"), ("swmr-twin-b", "2.0")]
    by_name = {f.name: f for f in found}
    assert (by_name["fake_speed"].distribution, by_name["fake_speed"].version) == (
        "swmr-fakespeed",
        "1.2.3",
    )
    assert by_name["wheel_speed"].distribution == "swmr"
    assert by_name["fake_speed"].value == "fake_good_mod:LinearSpeed"
    assert found == find("swmr.constraints") == find("swmr.constraints")
    # groups are separate
    layouts = [f.name for f in find("swmr.layouts")]
    assert "fake_triangle" in layouts and "explicit" in layouts
    assert "fake_speed" not in layouts
    assert "fake_triangle" not in names


def test_find_without_fakes_has_only_installed() -> None:
    names = [f.name for f in find("swmr.constraints")]
    assert set(BUILTIN_CONSTRAINTS) <= set(names)
    assert not set(FAKE_CONSTRAINTS) & set(names)


def test_broken_import_is_named_and_does_not_block_others(fakes: Path) -> None:
    found = {(f.name, f.distribution): f for f in find("swmr.constraints")}
    broken = found[("broken_import", "swmr-broken")]
    with pytest.raises(PluginError) as exc:
        load(broken)
    msg = exc.value.message
    assert "broken_import" in msg and "swmr-broken 0.0.1" in msg
    assert "RuntimeError: fake plugin exploded on import" in msg
    assert exc.value.field == "swmr.constraints"

    info = describe(broken, ConstraintTerm)
    assert info.error is not None
    assert "swmr-broken 0.0.1" in info.error
    assert "RuntimeError: fake plugin exploded on import" in info.error
    assert info.options == ()

    # every other plugin still loads, built-ins and the good fake
    for (name, _), f in found.items():
        if name == "broken_import":
            continue
        assert load(f) is not None
    good = describe(found[("fake_speed", "swmr-fakespeed")], ConstraintTerm)
    assert good.error is None
    assert good.doc == "Fake: cap the chassis linear speed ||(vx, vy)|| at every step."
    assert [(o.name, o.type, o.default) for o in good.options] == [("limit", "float", "required")]
    assert describe(found[("wheel_speed", "swmr")], ConstraintTerm).error is None

    infos = {(i.found.group, i.found.name, i.found.distribution): i for i in describe_all()}
    assert infos[("swmr.constraints", "broken_import", "swmr-broken")].error
    assert "not a ConstraintTerm subclass" in (
        infos[("swmr.constraints", "not_a_term", "swmr-contract")].error or ""
    )
    for key in [
        ("swmr.constraints", "fake_speed", "swmr-fakespeed"),
        ("swmr.layouts", "fake_triangle", "swmr-fakespeed"),
        ("swmr.constraints", "wheel_speed", "swmr"),
        ("swmr.costs", "tracking", "swmr"),
    ]:
        assert infos[key].error is None, key
    # a layout plugin described against the wrong base is rejected, not crashed on
    tri = next(f for f in find("swmr.layouts") if f.name == "fake_triangle")
    assert describe(tri, LayoutTerm).error is None
    assert "not a ConstraintTerm subclass" in (describe(tri, ConstraintTerm).error or "")


def test_resolve_unknown_lists_known(fakes: Path) -> None:
    with pytest.raises(PluginError) as exc:
        resolve("swmr.constraints", "no_such_term")
    assert "no_such_term" in exc.value.message
    assert "fake_speed" in exc.value.message and "wheel_speed" in exc.value.message
    # two distributions claim "twin": refusing beats silently picking one (a third-party package
    # could otherwise shadow a built-in)
    with pytest.raises(PluginError, match="swmr-twin-a and swmr-twin-b"):
        resolve("swmr.constraints", "twin")
    found, cls = resolve("swmr.constraints", "fake_speed")
    assert found.distribution == "swmr-fakespeed"
    assert issubclass(cls, ConstraintTerm)


# --------------------------------------------------------------------------------------------
# Contract violations through build_model / planning
# --------------------------------------------------------------------------------------------


def test_not_a_subclass_rejected_by_build_model(fakes: Path, tmp_path: Path) -> None:
    path = _layout(tmp_path, '[[constraints]]\ntype = "not_a_term"\n')
    with pytest.raises(PluginError) as exc:
        build_model(load_config(path), str(path))
    err = exc.value
    assert err.source == str(path)
    assert err.field == "constraints[1].type"
    assert "not_a_term" in err.message and "swmr-contract 0.3.0" in err.message
    assert "not a ConstraintTerm subclass" in err.message


def test_broken_import_rejected_by_build_model(fakes: Path, tmp_path: Path) -> None:
    path = _layout(tmp_path, '[[constraints]]\ntype = "broken_import"\n')
    with pytest.raises(PluginError) as exc:
        build_model(load_config(path), str(path))
    err = exc.value
    assert err.source == str(path) and err.field == "constraints[1].type"
    assert "swmr-broken 0.0.1" in err.message
    assert "RuntimeError: fake plugin exploded on import" in err.message


@pytest.mark.parametrize(
    ("entry", "cls", "needle"),
    [
        ("bad_cones", "BadCones", "not a Cone"),
        ("liar", "Liar", "time_varying = False"),
        # raised by the start check, then by the planner's exact check of a horizon
        ("explodes", "Explodes", "failed in evaluate(): ZeroDivisionError"),
        ("explodes_later", "ExplodesLater", "failed in evaluate(): ZeroDivisionError"),
        # the set about the iterate is held to the period's pattern, and to its inputs
        ("bad_about", "BadAbout", "changed its sparsity"),
        ("writes_its_iterate", "WritesItsIterate", "failed in about(): ValueError: assignment"),
    ],
)
def test_contract_breach_rejected_when_planning(
    fakes: Path, tmp_path: Path, entry: str, cls: str, needle: str
) -> None:
    path = _layout(tmp_path, f'[[constraints]]\ntype = "{entry}"\n')
    model = build_model(load_config(path), str(path))  # imports and validates fine
    with pytest.raises(PluginError) as exc:
        simulate(model, _short_samples(model.tau), "reference")
    # the error names the entry point and its distribution (the class name means little to
    # the user who wrote the TOML)
    assert f"plugin {entry!r} from swmr-contract 0.3.0" in exc.value.message, cls
    assert needle in exc.value.message


def test_contract_breach_cli_exit_2_one_line(fakes: Path, tmp_path: Path) -> None:
    path = _layout(tmp_path, '[[constraints]]\ntype = "liar"\n')
    out = tmp_path / "plan.csv"
    res = runner.invoke(app, ["plan", str(path), "--ref", str(REF), "-o", str(out)], env=WIDE)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    line = res.output.strip()
    assert "\n" not in line, line
    assert "'liar'" in line and "time_varying" in line
    assert not out.exists()


@pytest.mark.parametrize("command", ["plan", "check"])
def test_failing_evaluate_cli_exit_2_one_line(fakes: Path, tmp_path: Path, command: str) -> None:
    plan = tmp_path / "plan.csv"
    res = runner.invoke(app, ["plan", str(LAYOUT), "--ref", str(REF), "-o", str(plan)], env=WIDE)
    assert res.exit_code == 0, res.output
    assert runner.invoke(app, ["check", str(LAYOUT), str(plan)], env=WIDE).exit_code == 0
    path = _layout(tmp_path, '[[constraints]]\ntype = "explodes_later"\n')
    out = tmp_path / "again.csv"
    args = (
        ["plan", str(path), "--ref", str(REF), "-o", str(out)]
        if command == "plan"
        else ["check", str(path), str(plan)]
    )
    res = runner.invoke(app, args, env=WIDE)
    assert res.exit_code == 2, res.output
    assert "Traceback" not in res.output
    line = res.output.strip()
    assert "\n" not in line, line
    assert str(path) in line and "constraints[1]" in line
    assert "'explodes_later' from swmr-contract 0.3.0 failed in evaluate()" in line
    assert not out.exists()


def test_contract_breach_cli_names_file_and_field(fakes: Path, tmp_path: Path) -> None:
    path = _layout(tmp_path, '[[constraints]]\ntype = "liar"\n')
    res = runner.invoke(
        app, ["plan", str(path), "--ref", str(REF), "-o", str(tmp_path / "p.csv")], env=WIDE
    )
    assert res.exit_code == 2
    line = res.output.strip().replace("\n", "")
    assert str(path) in line
    assert "constraints[1]" in line
    assert "swmr-contract 0.3.0" in line


# --------------------------------------------------------------------------------------------
# swmr plugins / bad TOML
# --------------------------------------------------------------------------------------------


def _row(output: str, name: str) -> str:
    """A plugin's block of the plain listing: its line (group, name, source, description, tab
    separated, never wrapped) and its option lines (indented by a tab)."""
    lines = output.splitlines()
    at = [i for i, ln in enumerate(lines) if not ln.startswith("\t") and ln.split("\t")[1] == name]
    assert len(at) == 1, (name, output)
    end = next((j for j in range(at[0] + 1, len(lines)) if not lines[j].startswith("\t")), None)
    return "\n".join(lines[at[0] : end])


def test_plugins_command_lists_fakes_and_marks_broken(fakes: Path) -> None:
    res = runner.invoke(app, ["plugins"], env=WIDE)
    assert res.exit_code == 0, res.output
    good = _row(res.output, "fake_speed")
    assert "swmr-fakespeed 1.2.3" in good and "constraints" in good
    assert "Fake: cap the chassis linear speed" in good
    assert "limit: float = required" in good
    assert "broken" not in good
    tri = _row(res.output, "fake_triangle")
    assert "layouts" in tri and "swmr-fakespeed 1.2.3" in tri
    bad = _row(res.output, "broken_import")
    assert "swmr-broken 0.0.1" in bad and "broken:" in bad
    assert "fake plugin exploded on import" in res.output
    assert "broken:" in _row(res.output, "not_a_term")
    assert "broken:" not in _row(res.output, "wheel_speed")
    # the table keeps the sorted order of discovery
    order = [n for n in ("aaa_first", "acceleration", "fake_speed", "wheel_speed")]
    pos = [res.output.index(f"\t{n}\t") for n in order]
    assert pos == sorted(pos)


def test_unknown_type_exit_2(fakes: Path, tmp_path: Path) -> None:
    text = LAYOUT.read_text().replace('type = "wheel_speed"', 'type = "fake_sped"')
    path = tmp_path / "unknown.toml"
    path.write_text(text)
    out = tmp_path / "plan.csv"
    res = runner.invoke(app, ["plan", str(path), "--ref", str(REF), "-o", str(out)], env=WIDE)
    assert res.exit_code == 2, res.output
    line = res.output.strip()
    assert "\n" not in line, line
    assert str(path) in line
    assert "constraints[0].type" in line
    assert "fake_sped" in line
    assert "fake_speed" in line  # the known names include the installed fake
    assert not out.exists()


def test_plugin_option_typo_exit_2(fakes: Path, tmp_path: Path) -> None:
    text = LAYOUT.read_text().replace(
        'type = "wheel_speed"\nmax = 5.0', 'type = "fake_speed"\nlimt = 1.0'
    )
    assert "limt" in text
    path = tmp_path / "typo.toml"
    path.write_text(text)
    for cmd in (
        ["plan", str(path), "--ref", str(REF), "-o", str(tmp_path / "p.csv")],
        ["check", str(path), str(tmp_path / "p.csv")],
    ):
        res = runner.invoke(app, cmd, env=WIDE)
        assert res.exit_code == 2, res.output
        line = res.output.strip()
        assert "\n" not in line, line
        assert str(path) in line
        assert "constraints[0].limt" in line


# --------------------------------------------------------------------------------------------
# A good fake constraint plans and is audited
# --------------------------------------------------------------------------------------------

SPEED_LIMIT = 1.0  # m/s; the paper reference needs up to ~3.9 m/s


def _write_plan(path: Path, cols: dict[str, list[str]], header: list[str]) -> None:
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for i in range(len(cols[header[0]])):
            w.writerow([cols[h][i] for h in header])


def _read_raw(path: Path) -> tuple[list[str], dict[str, list[str]]]:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    return header, {h: [r[j] for r in rows[1:]] for j, h in enumerate(header)}


def _check_json(layout: Path, plan: Path) -> tuple[int, dict[str, Any]]:
    res = runner.invoke(app, ["check", str(layout), str(plan), "--json"], env=WIDE)
    return res.exit_code, json.loads(res.output)


def test_good_fake_constraint_constrains_plan_and_is_audited(fakes: Path, tmp_path: Path) -> None:
    ref_speed = np.hypot(*np.diff(resample(paper_bezier(), 0.01)[:, 1:3], axis=0).T) / 0.01
    assert ref_speed.max() > 3 * SPEED_LIMIT  # the limit binds

    path = _layout(tmp_path, f'[[constraints]]\ntype = "fake_speed"\nlimit = {SPEED_LIMIT}\n')
    out = tmp_path / "plan.csv"
    res = runner.invoke(app, ["plan", str(path), "--ref", str(REF), "-o", str(out)], env=WIDE)
    assert res.exit_code == 0, res.output
    assert "worst fake_speed" in res.output  # the summary reports the plugin's own figure
    cols = read_plan(out)
    speed = np.hypot(cols["vx"], cols["vy"])
    assert speed.max() <= SPEED_LIMIT
    assert speed.max() > 0.99 * SPEED_LIMIT  # it is active, not trivially far away

    code, report = _check_json(path, out)
    assert code == 0, report
    fake = [c for c in report["checks"] if c["check"] == "fake_speed"]
    assert len(fake) == 1 and fake[0]["ok"] and fake[0]["rows"] == cols["k"].size

    # Edit one row: scale its velocity and wheel speeds by s (same headings, so alignment and
    # steering rates still hold) and re-integrate the poses after it (forward Euler, as the
    # audit does). Wheel speeds stay within wheel_speed, so only fake_speed may fail.
    header, raw = _read_raw(out)
    speed_rows = np.flatnonzero(speed >= 0.5 * SPEED_LIMIT)
    i = int(speed_rows[0])
    s = 1.5 * SPEED_LIMIT / float(speed[i])
    wheel_max = max(abs(float(raw[f"{n}_speed"][i])) for n in ("fl", "rl", "fr", "rr"))
    assert s * wheel_max < 5.0
    for c in ["vx", "vy", "omega", "fl_speed", "rl_speed", "fr_speed", "rr_speed"]:
        raw[c][i] = repr(s * float(raw[c][i]))
    x, y, psi = (float(raw[c][i]) for c in ("x", "y", "psi"))
    for j in range(i, len(raw["k"]) - 1):
        dt = float(raw["t"][j + 1]) - float(raw["t"][j])
        vx, vy, om = (float(raw[c][j]) for c in ("vx", "vy", "omega"))
        cs, sn = math.cos(psi), math.sin(psi)
        x, y, psi = x + dt * (cs * vx - sn * vy), y + dt * (sn * vx + cs * vy), psi + dt * om
        raw["x"][j + 1], raw["y"][j + 1], raw["psi"][j + 1] = repr(x), repr(y), repr(psi)
    bad = tmp_path / "edited.csv"
    _write_plan(bad, raw, header)
    code, report = _check_json(path, bad)
    assert code == 1
    failed = [c["check"] for c in report["checks"] if not c["ok"]]
    assert failed == ["fake_speed"]
    res = runner.invoke(app, ["check", str(path), str(bad)], env=WIDE)
    assert res.exit_code == 1
    assert res.output.startswith("FAIL: 1 of ") and "fake_speed" in res.output.splitlines()[0]


# --------------------------------------------------------------------------------------------
# The real third-party package: plugins/swmr-keepout
# --------------------------------------------------------------------------------------------

KEEPOUT_Y = 0.15  # y <= 0.15; the paper Bezier reaches y = 0.2257


def _installed(dist: str) -> bool:
    try:
        importlib.metadata.distribution(dist)
    except importlib.metadata.PackageNotFoundError:
        return False
    return True


@pytest.fixture(scope="module")
def keepout() -> Iterator[None]:
    """pip-install plugins/swmr-keepout into this interpreter; restore the previous state after.

    If it was already installed before the fixture ran (a shared virtualenv), it is reinstalled
    from the checkout and left installed; otherwise it is uninstalled at teardown.
    """
    was_installed = _installed("swmr-keepout")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--no-deps",
            "--quiet",
            str(ROOT / "plugins" / "swmr-keepout"),
        ],
        check=True,
    )
    importlib.invalidate_caches()
    yield
    if not was_installed:
        subprocess.run(
            [sys.executable, "-m", "pip", "uninstall", "-y", "--quiet", "swmr-keepout"],
            check=True,
        )
    sys.modules.pop("swmr_keepout", None)
    importlib.invalidate_caches()


def test_keepout_listed(keepout: None) -> None:
    found = [f for f in find("swmr.constraints") if f.name == "keepout"]
    assert [(f.distribution, f.version, f.value) for f in found] == [
        ("swmr-keepout", "0.1.0", "swmr_keepout:KeepIn")
    ]
    res = runner.invoke(app, ["plugins"], env=WIDE)
    assert res.exit_code == 0, res.output
    row = _row(res.output, "keepout")
    assert "swmr-keepout 0.1.0" in row and "constraints" in row
    assert "broken" not in row
    assert "half_planes" in res.output


def test_keepout_plans_and_is_audited(keepout: None, tmp_path: Path) -> None:
    path = _layout(
        tmp_path, f'[[constraints]]\ntype = "keepout"\nhalf_planes = [[0.0, 1.0, {KEEPOUT_Y}]]\n'
    )
    out = tmp_path / "plan.csv"
    res = runner.invoke(app, ["plan", str(path), "--ref", str(REF), "-o", str(out)], env=WIDE)
    assert res.exit_code == 0, res.output
    cols = read_plan(out)
    assert cols["ref_y"].max() > KEEPOUT_Y + 0.05  # the reference crosses the line
    # on the line, never over it
    assert cols["y"].max() <= KEEPOUT_Y
    assert cols["y"].max() > KEEPOUT_Y - 1e-3  # the constraint is active

    res = runner.invoke(app, ["check", str(path), str(out), "--all"], env=WIDE)
    assert res.exit_code == 0, res.output
    assert "keepout[0]" in res.output and res.output.startswith("OK: ")

    # Shift the whole path up by 0.1 m: poses still follow from the velocities (translation),
    # wheels untouched, so only keepout can fail.
    header, raw = _read_raw(out)
    raw["y"] = [repr(float(v) + 0.1) for v in raw["y"]]
    bad = tmp_path / "crossing.csv"
    _write_plan(bad, raw, header)
    res = runner.invoke(app, ["check", str(path), str(bad)], env=WIDE)
    assert res.exit_code == 1, res.output
    assert res.output.startswith("FAIL: ") and "keepout[0]" in res.output.splitlines()[0]
    code, report = _check_json(path, bad)
    assert code == 1
    failed = [c["check"] for c in report["checks"] if not c["ok"]]
    assert failed == ["keepout[0]"]


@pytest.mark.parametrize("c", [0.1, 0.05])
def test_keepout_tight_line_holds_on_the_executed_path(
    keepout: None, tmp_path: Path, c: float
) -> None:
    """A tighter line while spinning: the executed path must still pass ``swmr check``.

    With the heading frozen at psi_0 for every predicted pose (eq. 19) the executed path,
    which turns with omega, crossed y <= 0.1 by 0.4 mm in 11 rows; the pose handles now turn
    with the known omega^0 for the next period, so the next executed pose is predicted exactly.
    """
    path = _layout(
        tmp_path, f'[[constraints]]\ntype = "keepout"\nhalf_planes = [[0.0, 1.0, {c}]]\n'
    )
    out = tmp_path / "plan.csv"
    res = runner.invoke(app, ["plan", str(path), "--ref", str(REF), "-o", str(out), "-q"])
    assert res.exit_code == 0, res.output
    cols = read_plan(out)
    assert c - 1e-3 < cols["y"].max() <= c
    assert "infeasible" not in {s.split(":")[0] for s in cols["status"]}
    res = runner.invoke(app, ["check", str(path), str(out)], env=WIDE)
    assert res.exit_code == 0, res.output


def test_sliding_along_a_keepout_under_an_acceleration_limit_stays_feasible(
    keepout: None, tmp_path: Path
) -> None:
    """Held against a keep-out, the robot drifted into it by solver noise (1e-8 m) faster than
    its acceleration limit could brake along the current velocity, and the planner had to
    command an emergency stop (8 times on this path). Steering the wheels by a hair is the way
    out: the fallback holds the nearest velocity within delta/2 of the wheel headings."""
    ref = tmp_path / "poly.csv"
    args = ["ref", "polyline", "--waypoints", "0,0;1,0;0,0.2;1,0.4;1,-0.4", "--speed", "0.8"]
    res = runner.invoke(app, [*args, "--heading", "fixed", "-o", str(ref)])
    assert res.exit_code == 0, res.output
    path = _layout(
        tmp_path,
        '[[constraints]]\ntype = "keepout"\nhalf_planes = [[1.0, 0.0, 0.35]]\n'
        '[[constraints]]\ntype = "acceleration"\nmax = 50.0\n',
    )
    out = tmp_path / "plan.csv"
    res = runner.invoke(app, ["plan", str(path), "--ref", str(ref), "-o", str(out), "-q"], env=WIDE)
    assert res.exit_code == 0, res.output
    statuses = read_plan(out)["status"]
    assert "infeasible" not in {s.split(":")[0] for s in statuses}
    res = runner.invoke(app, ["check", str(path), str(out)], env=WIDE)
    assert res.exit_code == 0, res.output


def test_plan_without_feasible_command_warns_and_exits_1(keepout: None, tmp_path: Path) -> None:
    """A slow-braking rover spinning toward a wall: some periods have no feasible command."""
    ref = tmp_path / "circle.csv"
    res = runner.invoke(
        app,
        [
            "ref",
            "circle",
            "--radius",
            "0.3",
            "--duration",
            "4",
            "--heading",
            "spinning",
            "--spin-rate",
            "3",
            "-o",
            str(ref),
        ],
    )
    assert res.exit_code == 0, res.output
    layout = tmp_path / "rover.toml"
    layout.write_text(
        (ROOT / "layouts" / "rover6.toml").read_text()
        + '\n[[constraints]]\ntype = "keepout"\nhalf_planes = [[0.0, 1.0, 0.1]]\n'
    )
    out = tmp_path / "plan.csv"
    res = runner.invoke(
        app, ["plan", str(layout), "--ref", str(ref), "-o", str(out), "-q"], env=WIDE
    )
    assert res.exit_code == 1
    assert "no feasible command" in res.output and "swmr check" in res.output
    status = read_plan(out)["status"]
    assert "infeasible" in {s.split(":")[0] for s in status}
    # each such period names what made it so: holding on runs into the wall, stopping at once
    # breaks the rover's acceleration limit
    named = [Status.parse(s).limits for s in status if s.startswith("infeasible")]
    assert named and all(set(n) == {"keepout", "acceleration"} for n in named), named
    flat = " ".join(res.output.split())
    assert f"made infeasible by acceleration in {len(named)}, keepout in {len(named)}" in flat
    res = runner.invoke(app, ["check", str(layout), str(out)], env=WIDE)
    assert res.exit_code == 1  # the stop it had to command breaks the acceleration limit


def test_a_keepout_wall_binds_where_the_reference_runs_into_it(
    keepout: None, tmp_path: Path
) -> None:
    """A 0.5 m/s line along x toward a wall at x = 0.6 m: the reference reaches the wall at
    t = 1.2 s, and the robot is held against it from then to the end (2 s): 40 % of periods.
    The plugin has no relaxed(): --explain says it cannot relax it, and measures the rest."""
    ref = tmp_path / "line.csv"
    res = runner.invoke(app, ["ref", "line", "--length", "1", "--duration", "2", "-o", str(ref)])
    assert res.exit_code == 0, res.output
    path = _layout(tmp_path, '[[constraints]]\ntype = "keepout"\nhalf_planes = [[1.0, 0.0, 0.6]]\n')
    out = tmp_path / "plan.json"
    args = ["plan", str(path), "--ref", str(ref), "-o", str(out), "--explain"]
    res = runner.invoke(app, args, env=WIDE)
    assert res.exit_code == 0, res.output
    table = json.loads(out.read_text())["header"]["summary"]["binding"]
    wall = table["terms"][0]
    assert wall["term"] == "keepout" and wall["constraint"] == 1
    assert [e["label"] for e in wall["limits"]] == ["0"] and wall["limits"][0]["wheel"] is None
    assert wall["share"] == pytest.approx(0.4, abs=0.03)
    assert wall["mostly"][0] == pytest.approx(1.2, abs=0.03) and wall["mostly"][1] == 2.0
    assert wall["relaxed"]["relaxable"] is False
    flat = " ".join(res.output.split())
    assert "keepout binds in 40 % of periods, mostly 1.2" in flat
    assert "it cannot be relaxed: the term defines no relaxed()" in flat
    res = runner.invoke(app, ["check", str(path), str(out)], env=WIDE)
    assert res.exit_code == 0, res.output


def test_units_come_from_the_field_not_the_description() -> None:
    """wheel_acceleration's description ends with "[s]" (a reversal's duration); its unit is
    the one its field declares."""
    code, text = run_plugins_json()
    assert code == 0
    units = {(p["name"], o["name"]): o["unit"] for p in json.loads(text) for o in p["options"]}
    assert units[("wheel_acceleration", "max")] == "m/s^2"
    assert units[("wheel_speed", "max")] == "m/s"
    assert units[("rectangle", "length")] == "m"
    assert units[("tracking", "r")] is None  # a weight: no unit declared


def run_plugins_json() -> tuple[int, str]:
    res = runner.invoke(app, ["plugins", "--json"])
    return res.exit_code, res.output
