"""What every figure shares: matplotlib, imported on first use (the plot extra); sizes; formats."""

from __future__ import annotations

from typing import Any

from ..errors import SwmrError

#: How to get matplotlib.
INSTALL = 'pip install "swmr[plot]"'


#: Figure formats, by file extension.
FORMATS = {".png": "png", ".svg": "svg", ".pdf": "pdf"}


#: Plan figure: size [in] and resolution [dots per inch] (1500 x 900 pixels as PNG).
PLAN_SIZE = (15.0, 9.0)


#: Bench figure: size [in] (1200 x 500 pixels as PNG).
BENCH_SIZE = (12.0, 5.0)


#: Sweep figure: size [in] (900 x 650 pixels as PNG).
SWEEP_SIZE = (9.0, 6.5)


DPI = 100


#: Footprints drawn along the path (at most).
FOOTPRINTS = 8


def _pyplot() -> Any:
    """matplotlib.pyplot on the file-only Agg backend, or a one-line install hint."""
    try:
        import matplotlib
    except ImportError:
        raise SwmrError(
            f"matplotlib is not installed; install the plot extra: {INSTALL}", field="swmr plot"
        ) from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt
