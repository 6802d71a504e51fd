"""The compiled kernels of the planner's step outside the solver (optional).

``swmr_cli._kernels`` is a C extension built from ``_kernels.c`` at install time when a
compiler is present (``setup.py``; the install succeeds without one). Each kernel is the
compiled twin of Python code that stays in place as the reference and the fallback:

======================  =================================================================
kernel                  Python twin (used when the kernel is missing or refuses its input)
======================  =================================================================
``rollout``             :func:`swmr_cli.motion.rollout` up to :data:`~swmr_cli.motion.SMALL`
                        periods (``_rollout_small``)
``decision``            :func:`swmr_cli.program.iteration.decision_vector`, exact prediction
``relinearise``         :func:`swmr_cli.program.iteration.relinearise`
``finite_sum``,         :func:`swmr_cli.planner.feasibility.is_feasible`'s finiteness test and
``steer_ok``            steering cones (eq. 12)
``max_hypot``           the wheel-speed term's check (``constraints/wheel_speed.py``)
``within``              :func:`swmr_cli.planner.states.check_window`'s physical bounds
``first_changed``       :meth:`swmr_cli.errors.Inputs.changed` (the plugin guard's comparison)
``wedge_qp``            :func:`swmr_cli.planner.starts.wedge.wedge_qp`'s candidates
                        (``_wedge_qp``: the first iterate of a start from rest)
======================  =================================================================

The kernels evaluate every formula in the Python's order with IEEE double operations and the
same libm, compiled without fused multiply-adds (``-ffp-contract=off``): ``rollout``,
``decision``, ``relinearise``, ``finite_sum``, ``max_hypot``, ``within`` and ``wedge_qp`` (whose
twin writes every product element-wise, never as a matmul) give the Python's results bit for
bit (so plans do not change with the build). ``steer_ok`` forms the cone
products with one rounding per operation where numpy's matmul (BLAS) may fuse a multiply-add:
the products agree to about 1e-16 relative, and a verdict can differ only for a product within
rounding of zero (of the cone tightened by ``CHECK_TIGHTEN``, which the true cone contains).

``SWMR_KERNELS=0`` in the environment (read at import) runs the Python twins, as a build
without a compiler does (for comparisons).
"""

from __future__ import annotations

import importlib
import os
from types import ModuleType

#: The compiled module, or None (not built, or disabled): callers read it at every call, so
#: that setting it to None (the tests do) switches every kernel to its Python twin.
compiled: ModuleType | None
try:  # by name: a missing module then says so (not "partially initialized module")
    compiled = importlib.import_module(f"{__package__}._kernels")
    BUILD_ERROR: str | None = None
except ImportError as _err:  # no compiler at install time (setup.py builds it optionally)
    compiled = None
    BUILD_ERROR = f"{type(_err).__name__}: {_err}"

if compiled is not None and os.environ.get("SWMR_KERNELS", "").strip() == "0":
    compiled = None
    BUILD_ERROR = "disabled by SWMR_KERNELS=0"

#: What a kernel raises for an input it does not take (not float64, not C-contiguous, a
#: wrong size): the caller then runs the Python twin.
REFUSED = (ValueError, TypeError, BufferError)


def available() -> bool:
    """The compiled kernels are built, import and are in use."""
    return compiled is not None
