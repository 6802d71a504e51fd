"""Reference generation, reading, resampling and the horizon window."""

from __future__ import annotations

import numpy as np
import pytest

from swmr_cli.references.samples import paper_bezier, resample, window

from .conftest import SHARED_REF


@pytest.mark.skipif(not SHARED_REF.exists(), reason="shared reference not beside the checkout")
def test_paper_bezier_matches_shared_reference() -> None:
    ref = np.loadtxt(SHARED_REF, delimiter=",", skiprows=1)
    ours = paper_bezier()
    assert ours.shape == ref.shape == (101, 4)
    # positions and times agree to the file's 9 decimals; the heading uses an arc length
    # integrated to 1e-12 here, the shared file's differs by ~1.6e-8 rad at most
    assert np.max(np.abs(ours[:, :3] - ref[:, :3])) < 1e-9
    assert np.max(np.abs(ours[:, 3] - ref[:, 3])) < 5e-8


def test_paper_bezier_shape() -> None:
    r = paper_bezier()
    assert r[0, 1:].tolist() == [0.0, 0.0, 0.0]
    assert np.allclose(r[-1, 1:3], [1.0, 0.0])
    assert np.isclose(r[-1, 3], 2 * np.pi)
    assert np.all(np.diff(r[:, 3]) > 0)  # heading rises monotonically


def test_resample_grid_and_interpolation() -> None:
    data = np.array([[0.0, 0.0, 0.0, 0.0], [0.3, 3.0, -3.0, 0.3], [1.0, 3.0, -3.0, 1.0]])
    s = resample(data, 0.1)
    assert s.shape == (11, 4)
    assert np.allclose(s[:, 0], np.arange(11) * 0.1)
    assert np.allclose(s[2, 1:], [2.0, -2.0, 0.2])
    assert np.allclose(s[-1, 1:], [3.0, -3.0, 1.0])


def test_window_holds_last_pose() -> None:
    s = np.column_stack([np.arange(5.0), np.arange(5.0), -np.arange(5.0), np.zeros(5)])
    w = window(s, 3, 4)
    assert w.shape == (5, 3)
    assert w[:, 0].tolist() == [3.0, 4.0, 4.0, 4.0, 4.0]
