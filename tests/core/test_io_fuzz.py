"""Property tests: truncated and byte-flipped copies of real files raise CoreError and nothing else."""

from __future__ import annotations

import time
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from core.errors import CoreError
from core.io.c3d import read_c3d

DATA = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "c3d"
SMALL = ["PiGKad_Calibration.c3d", "type-2a.c3d", "PiGKad_Motion.c3d"]  # small files keep the test short
BYTES = {name: (DATA / name).read_bytes() for name in SMALL}
TIME_LIMIT_S = 5.0


def _read(data: bytes) -> None:
    t0 = time.perf_counter()
    try:
        read_c3d(data)
    except CoreError:
        pass
    elapsed = time.perf_counter() - t0
    assert elapsed < TIME_LIMIT_S, f"read took {elapsed:.1f} s"


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(name=st.sampled_from(SMALL), fraction=st.floats(0.0, 0.999))
def test_truncated_copies_raise_core_error(name, fraction):
    data = BYTES[name]
    cut = data[: int(len(data) * fraction)]
    t0 = time.perf_counter()
    with pytest.raises(CoreError):
        read_c3d(cut)
    assert time.perf_counter() - t0 < TIME_LIMIT_S


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    name=st.sampled_from(SMALL),
    flips=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=1, max_size=6),
    in_header=st.booleans(),
)
def test_byte_flipped_copies_raise_only_core_error(name, flips, in_header):
    """Flips in the header/parameter section (where ezc3d is fragile) or anywhere in the file."""
    data = bytearray(BYTES[name])
    limit = (data[0] - 1 + data[(data[0] - 1) * 512 + 2]) * 512 if in_header else len(data)
    for where, value in flips:
        data[min(int(where * limit), len(data) - 1)] = value
    _read(bytes(data))  # either a Trial or a CoreError; any other exception fails the test
