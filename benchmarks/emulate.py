"""Emulate the robot's computer: a busy core, or a reduced CPU share (used by the benchmarks).

Two conditions besides ``quiet`` (nothing done):

- ``contend``: this process is pinned to one core (``os.sched_setaffinity``, as
  ``taskset -c CPU`` does) and ``--busy N`` processes spinning in pure Python are pinned to the
  same core at the same priority; the kernel's scheduler then shares the core between them,
  as on a robot computer whose other programs are busy. The planner gets about 1 / (N + 1) of
  the core, in the scheduler's time slices.
- ``share:F``: this process (and its children) run in a cgroup whose CPU bandwidth is
  limited to the fraction F of one core (the kernel's CFS bandwidth control:
  ``cpu.cfs_quota_us`` / ``cpu.cfs_period_us`` on cgroup v1, ``cpu.max`` on v2; period
  :data:`SHARE_PERIOD_US`), as ``systemd-run -p CPUQuota=`` or a container's ``--cpus`` set it.
  Needs root and a writable cgroup file system; without one it says so and stops.

Usage from a benchmark: ``with condition("contend", busy=1): ...``.

Nothing the emulator starts outlives the benchmark: a busy process asks the kernel to kill
it when its parent dies (``prctl(PR_SET_PDEATHSIG)``, Linux; elsewhere it watches its parent
once a second), and while a condition is on, SIGTERM ends the benchmark through its clean-up
(the busy processes killed, the cgroup's tasks moved back) instead of killing it outright.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

#: The CFS bandwidth period of ``share:F`` [us]: the quota F * period is granted per period.
SHARE_PERIOD_US = 10_000

#: The busy process: pure Python spinning, until its parent (the benchmark, pid argv[1]) is
#: gone. PR_SET_PDEATHSIG (1) makes the kernel send SIGKILL at the parent's death (even a
#: SIGKILL of the parent); the parent may have died before it was set, hence the first check;
#: without prctl (not Linux), the parent is polled about once a second.
_SPIN = """
import ctypes, os, signal, sys, time
parent = int(sys.argv[1])
try:
    ctypes.CDLL(None, use_errno=True).prctl(1, int(signal.SIGKILL))
    watch = False
except (AttributeError, OSError):
    watch = True
if os.getppid() != parent:
    sys.exit(0)
last = time.monotonic()
while True:
    if watch and time.monotonic() - last > 1.0:
        if os.getppid() != parent:
            sys.exit(0)
        last = time.monotonic()
"""


def describe(name: str, busy: int) -> str:
    """One line saying what the condition is and how it is made."""
    if name == "quiet":
        return "quiet: nothing else started by the benchmark (the machine's own load only)"
    if name == "contend":
        return (
            f"contend: pinned to one core with {busy} busy process(es) on the same core "
            "(os.sched_setaffinity, same priority)"
        )
    fraction = float(name.split(":", 1)[1])
    return (
        f"share: {100 * fraction:g} % of one core (cgroup CPU bandwidth, quota "
        f"{fraction * SHARE_PERIOD_US:.0f} us per {SHARE_PERIOD_US} us period), pinned to one core"
    )


def _cpu() -> int:
    """The core this process is pinned to: the first it may run on."""
    return min(os.sched_getaffinity(0))


@contextlib.contextmanager
def condition(name: str, busy: int = 1) -> Iterator[None]:
    """Run the body under the named condition (see the module), undoing it afterwards."""
    if name == "quiet":
        yield
        return
    before = os.sched_getaffinity(0)
    cpu = _cpu()
    os.sched_setaffinity(0, {cpu})
    terminate = signal.signal(signal.SIGTERM, _terminated)  # the clean-up below runs
    try:
        if name == "contend":
            with _busy(cpu, busy):
                yield
        elif name.startswith("share:"):
            with _share(float(name.split(":", 1)[1])):
                yield
        else:
            raise SystemExit(f"unknown condition {name!r}: quiet, contend or share:F")
    finally:
        os.sched_setaffinity(0, before)
        signal.signal(signal.SIGTERM, terminate)


def _terminated(signum: int, frame: object) -> None:
    """SIGTERM while a condition is on: leave through the clean-up (exit status 143, as the
    signal's own would be)."""
    raise SystemExit(128 + signum)


@contextlib.contextmanager
def _busy(cpu: int, count: int) -> Iterator[None]:
    procs = [
        subprocess.Popen(["taskset", "-c", str(cpu), sys.executable, "-c", _SPIN, str(os.getpid())])
        for _ in range(count)
    ]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
        for p in procs:
            p.wait()


def _cgroup_dirs() -> tuple[Path, str] | None:
    """(the cpu controller's root, its version) or None."""
    v1 = Path("/sys/fs/cgroup/cpu")
    if (v1 / "cpu.cfs_quota_us").exists():
        return v1, "v1"
    v2 = Path("/sys/fs/cgroup")
    if (v2 / "cgroup.controllers").exists() and "cpu" in (v2 / "cgroup.controllers").read_text():
        return v2, "v2"
    return None


@contextlib.contextmanager
def _share(fraction: float) -> Iterator[None]:
    if not 0.0 < fraction <= 1.0:
        raise SystemExit(f"share:F needs 0 < F <= 1, got {fraction}")
    found = _cgroup_dirs()
    if found is None:
        raise SystemExit("share:F needs the cgroup cpu controller (not found)")
    root, version = found
    group = root / f"swmr-bench-{os.getpid()}"
    quota = max(1000, round(fraction * SHARE_PERIOD_US))
    try:
        group.mkdir()
        if version == "v1":
            (group / "cpu.cfs_period_us").write_text(str(SHARE_PERIOD_US))
            (group / "cpu.cfs_quota_us").write_text(str(quota))
            tasks = group / "tasks"
        else:
            (group / "cpu.max").write_text(f"{quota} {SHARE_PERIOD_US}")
            tasks = group / "cgroup.procs"
        procs = group / "cgroup.procs"
        procs.write_text(str(os.getpid()))
    except OSError as err:
        raise SystemExit(f"share:F could not set up a cgroup at {group}: {err}") from None
    try:
        yield
    finally:
        back = root / ("tasks" if version == "v1" else "cgroup.procs")
        for line in tasks.read_text().split():  # every thread and child back to the root
            with contextlib.suppress(OSError):
                back.write_text(line)
        with contextlib.suppress(OSError):
            group.rmdir()
