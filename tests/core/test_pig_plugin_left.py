"""PlugInC3D.c3d: why our left hip and knee differ from Plug-in Gait's (docs/validation.md 2.2).

PiG differentiated this file's left leg with a wider band than its right leg: the difference lies
entirely above 6 Hz, and a ~20 Hz quintic spline fits the left leg while central differences fit the
right one. Body mass 66.6 kg, derived in MANIFEST.md (the file stores none).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.signal import butter, filtfilt

from core.analysis import PIG_PLANE_SIGN, AnalysisOptions, Result, analyze
from core.filtering import FilterSpec
from core.io.c3d import read_c3d
from core.trial import Subject

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"
NONE = FilterSpec(method="none")


def _analyze(filt: FilterSpec) -> Result:
    trial = read_c3d(DATA / "PlugInC3D.c3d", plate_filter=NONE)
    return analyze(trial, subject=Subject(mass_kg=66.6), options=AnalysisOptions(frames="file", filter=filt))


@pytest.fixture(scope="module")
def central() -> Result:
    return _analyze(NONE)


def _sagittal(res: Result, side: str, joint: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(ours, PiG, stance) sagittal, N·m/kg, over the longest run where both are finite."""
    ours = res.sides[side].moments_nm_per_kg[joint][:, 0]
    assert res.reference is not None
    pig = np.asarray(res.reference["sides"][side]["moments_nm_per_kg"][joint])[:, 0] * PIG_PLANE_SIGN[0]
    stance = np.asarray(res.ground_reaction[side]["force_n"])[:, 2] > 20.0
    ok = np.r_[0, (np.isfinite(ours) & np.isfinite(pig)).astype(np.int8), 0]
    edges = np.flatnonzero(np.diff(ok))
    k = int(np.argmax(edges[1::2] - edges[::2]))
    idx = np.arange(edges[2 * k], edges[2 * k + 1])
    return ours[idx], pig[idx], stance[idx]


def _agree(a: np.ndarray, b: np.ndarray, sel: np.ndarray) -> tuple[float, float]:
    return float(np.corrcoef(a[sel], b[sel])[0, 1]), float(np.sqrt(np.mean((a[sel] - b[sel]) ** 2)))


@pytest.mark.parametrize("joint", ["hip", "knee"])
def test_left_difference_lies_above_6_hz(central, joint):
    """Central differences: the left stance RMSE is large, but below 6 Hz ours and PiG agree."""
    b, a = butter(4, 6.0 / 30.0)  # 60 Hz file
    ours, pig, st = _sagittal(central, "left", joint)
    _, rmse = _agree(ours, pig, st)
    r_low, rmse_low = _agree(filtfilt(b, a, ours), filtfilt(b, a, pig), st)
    assert rmse > 0.10, rmse
    assert r_low > 0.99 and rmse_low < 0.02, (r_low, rmse_low)
    assert rmse > 5.0 * rmse_low, (rmse, rmse_low)


def test_a_20_hz_spline_fits_the_left_leg_and_central_differences_the_right(central):
    """The two legs of this file were differentiated with different bands by PiG."""
    wide = _analyze(FilterSpec(method="spline", cutoff_hz=20.0))
    for joint in ("hip", "knee"):
        r, rmse = _agree(*_sagittal(wide, "left", joint))
        assert r >= 0.95 and rmse <= 0.10, ("left, 20 Hz", joint, r, rmse)
        r, rmse = _agree(*_sagittal(central, "right", joint))
        assert r >= 0.95 and rmse <= 0.10, ("right, central", joint, r, rmse)
    _, left_central = _agree(*_sagittal(central, "left", "hip"))
    _, right_wide = _agree(*_sagittal(wide, "right", "hip"))
    assert left_central > 0.2 and right_wide > 0.15, (left_central, right_wide)
