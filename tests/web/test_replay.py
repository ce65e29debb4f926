"""app.replay: a `.viser` recording from plain arrays (synthetic walk, no core needed)."""

from collections import Counter

import numpy as np
import pytest

from app.replay import decode_recording, make_recording
from core.errors import ParameterError

RATE = 100.0
N = 150


def _rot_z(theta: np.ndarray) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    r = np.zeros((len(theta), 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 1, 0], r[:, 1, 1], r[:, 2, 2] = c, -s, s, c, 1.0
    return r


def _walk():
    t = np.arange(N) / RATE
    x = 1.2 * t  # 1.2 m/s forward
    markers = np.zeros((N, 4, 3))
    for j, (dy, z) in enumerate([(0.12, 1.0), (-0.12, 1.0), (0.1, 0.5), (-0.1, 0.5)]):
        markers[:, j] = np.c_[x, np.full(N, dy), np.full(N, z)]
    markers[10:20, 2] = np.nan  # a gap: not drawn for those frames
    pelvis_origin = np.c_[x, np.zeros(N), np.full(N, 0.95)]
    pelvis_rot = _rot_z(0.1 * np.sin(2 * np.pi * t))
    shank_origin = pelvis_origin - [0, -0.1, 0.45]
    shank_rot = pelvis_rot.copy()
    shank_origin[100:] = np.nan  # pose lost at the end: frame hidden
    force = np.zeros((N, 3))
    force[20:80] = [30.0, 5.0, 700.0]
    cop = np.c_[x, np.full(N, 0.1), np.zeros(N)]
    return markers, pelvis_origin, pelvis_rot, shank_origin, shank_rot, force, cop


def _msgs(rec, name, kind):
    return [(t, m) for t, m in rec["messages"] if m.get("name") == name and m["type"] == kind]


NODES = ("/ground", "/markers", "/segments/pelvis", "/segments/left_shank", "/grf/left", "/grf/right")


def test_recording_has_markers_segments_and_grf():
    markers, po, pr, so, sr, force, cop = _walk()
    data = make_recording(
        markers,
        ["LASI", "RASI", "LKNE", "RKNE"],
        {"pelvis": (po, pr), "left_shank": (so, sr)},
        {"left": (force, cop), "right": (np.full((N, 3), np.nan), np.full((N, 3), np.nan))},
        RATE,
    )
    assert isinstance(data, bytes) and len(data) > 1000
    rec = decode_recording(data)
    names = Counter(m.get("name") for _, m in rec["messages"])
    for node in NODES:
        assert node in names, node
    # real-time playback: duration = n_frames / rate, decimated to <= 50 Hz (step 2)
    assert rec["durationSeconds"] == pytest.approx(N / RATE, abs=0.021)
    times = [t for t, _ in rec["messages"]]
    assert times == sorted(times)
    assert len(_msgs(rec, "/markers", "SceneNodeUpdateMessage")) == N // 2
    pelvis_moves = _msgs(rec, "/segments/pelvis", "SetPositionMessage")
    assert len(pelvis_moves) == N // 2
    assert pelvis_moves[-1][1]["position"][0] == pytest.approx(1.2 * (N - 2) / RATE, abs=1e-6)
    # the shank frame is hidden once its pose is NaN; the right arrow (all NaN) never shown
    vis = [(t, m["visible"]) for t, m in _msgs(rec, "/segments/left_shank", "SetSceneNodeVisibilityMessage")]
    assert vis[-1][1] is False and vis[-1][0] == pytest.approx(1.0, abs=0.011)
    right = [m["visible"] for _, m in _msgs(rec, "/grf/right", "SetSceneNodeVisibilityMessage")]
    assert True not in right
    left_on = [t for t, m in _msgs(rec, "/grf/left", "SetSceneNodeVisibilityMessage") if m["visible"]]
    assert left_on and left_on[0] == pytest.approx(0.2, abs=0.011)


def test_bad_shapes_raise_parameter_error():
    markers, po, pr, *_ = _walk()
    with pytest.raises(ParameterError, match="labels"):
        make_recording(markers, ["A"], {}, {}, RATE)
    with pytest.raises(ParameterError, match="rotation"):
        make_recording(markers, list("ABCD"), {"pelvis": (po, pr[:, :2])}, {}, RATE)
    with pytest.raises(ParameterError, match="rate_hz"):
        make_recording(markers, list("ABCD"), {}, {}, 0.0)
