"""Tests for core.filtering: transfer functions, null space, derivatives, gaps, shapes, errors."""

import numpy as np
import pytest

from core.errors import ParameterError
from core.filtering import FilterSpec, lowpass, smooth_derivatives, valid_mask


def test_butterworth_lowpass_shape_and_passband() -> None:
    fs = 100.0
    t = np.arange(1000) / fs
    x = np.stack([np.sin(2 * np.pi * 1.0 * t), np.sin(2 * np.pi * 30.0 * t)], axis=1)
    y = lowpass(x, fs, FilterSpec(method="butterworth"))
    assert y.shape == x.shape
    mid = slice(200, 800)
    assert np.abs(y[mid, 0] - x[mid, 0]).max() < 1e-3
    assert np.abs(y[mid, 1]).max() < 1e-3
