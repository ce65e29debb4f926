"""Trial -> `.viser` recording: markers, segment frames and ground-reaction arrows over time.

The job calls `make_recording` with plain arrays (lab frame, metres, newtons), so this module does
not depend on the core's internals. A fresh viser server is started per recording, bound to
127.0.0.1 on an ephemeral port, used only for its scene serializer, and stopped afterwards; nobody
connects to it. The bytes are played by viser's own static client (`?playbackPath=...`).

Scene node names (stable: the viewer and the tests rely on them):
`/ground`, `/markers`, `/segments/<segment>` (e.g. `/segments/left_shank`), `/grf/<side>`.
"""

from __future__ import annotations

import math
import threading
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from core.errors import ParameterError

MARKER_COLOR = (40, 40, 40)
SIDE_COLOR = {"left": (214, 39, 40), "right": (31, 119, 180)}  # red, blue as in the plots
GRF_M_PER_N = 1.0 / 1000.0  # arrow length: 1 m per 1000 N
DEFAULT_MAX_RATE_HZ = 50.0

# viser keeps process-wide state while a server starts and stops; one recording at a time.
_LOCK = threading.Lock()


def _quat_wxyz(rotation: np.ndarray) -> np.ndarray:
    """Rotation matrices `(n, 3, 3)` (columns = axes in lab) -> unit quaternions `(n, 4)` w, x, y, z."""
    from scipy.spatial.transform import Rotation

    q_xyzw = Rotation.from_matrix(rotation).as_quat()
    return np.concatenate([q_xyzw[:, 3:], q_xyzw[:, :3]], axis=1)


def _check(name: str, arr: np.ndarray, shape: tuple[int | None, ...]) -> np.ndarray:
    a = np.asarray(arr, dtype=float)
    if a.ndim != len(shape) or any(s is not None and s != d for s, d in zip(shape, a.shape, strict=True)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise ParameterError(name, f"{name} must have shape {want}, got {a.shape}")
    return a


def _extent(markers: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre `(3,)` m and size `(3,)` m of the markers' bounding box (origin and 0 if none)."""
    pts = markers.reshape(-1, 3)
    pts = pts[np.isfinite(pts).all(axis=1)]
    if not len(pts):
        return np.zeros(3), np.zeros(3)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    return (lo + hi) / 2, hi - lo


def make_recording(
    markers: np.ndarray,
    labels: Sequence[str],
    poses: Mapping[str, tuple[np.ndarray, np.ndarray]],
    grf: Mapping[str, tuple[np.ndarray, np.ndarray]],
    rate_hz: float,
    *,
    max_rate_hz: float = DEFAULT_MAX_RATE_HZ,
    grf_m_per_n: float = GRF_M_PER_N,
) -> bytes:
    """Record a trial's motion as a `.viser` file.

    Parameters
    ----------
    markers : (n_frames, n_markers, 3) m, lab frame; NaN where a marker is missing (not drawn).
    labels : n_markers marker labels (kept for the caller; markers are drawn as one point cloud).
    poses : segment name -> (origin (n_frames, 3) m, rotation (n_frames, 3, 3)), the columns of
        `rotation` being the segment axes in the lab frame; frames with NaN are hidden.
    grf : side ("left"/"right") -> (force (n_frames, 3) N, cop (n_frames, 3) m), the ground
        reaction on the foot; an arrow from the COP along the force, `grf_m_per_n` m per N,
        hidden where the force or COP is NaN or the force is below 1 N.
    rate_hz : point rate of the arrays, Hz.
    max_rate_hz : keyword-only; frames are decimated to at most this playback rate (Hz) to keep
        the file small; playback stays in real time.

    Returns the recording bytes (viser's zstd-compressed format).
    """
    m = _check("markers", markers, (None, None, 3))
    n_frames = m.shape[0]
    if len(labels) != m.shape[1]:
        raise ParameterError("labels", f"{len(labels)} labels for {m.shape[1]} markers")
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise ParameterError("rate_hz", f"rate_hz must be positive, got {rate_hz}")
    seg: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for name, (origin, rot) in poses.items():
        seg[name] = (
            _check(f"poses[{name}] origin", origin, (n_frames, 3)),
            _check(f"poses[{name}] rotation", rot, (n_frames, 3, 3)),
        )
    loads: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for side, (force, cop) in grf.items():
        loads[side] = (
            _check(f"grf[{side}] force", force, (n_frames, 3)),
            _check(f"grf[{side}] cop", cop, (n_frames, 3)),
        )

    step = max(1, int(math.ceil(rate_hz / max_rate_hz)))
    frames = range(0, n_frames, step)
    dt = step / rate_hz

    # Quaternions once per segment; identity where the pose is undefined (and then hidden).
    quats: dict[str, np.ndarray] = {}
    pose_ok: dict[str, np.ndarray] = {}
    for name, (origin, rot) in seg.items():
        ok = np.isfinite(origin).all(axis=1) & np.isfinite(rot).all(axis=(1, 2))
        safe = np.where(ok[:, None, None], rot, np.eye(3))
        quats[name] = _quat_wxyz(safe)
        pose_ok[name] = ok

    import viser

    with _LOCK:
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        try:
            scene = server.scene
            serializer = server.get_scene_serializer()
            scene.set_up_direction("+z")
            centre, extent = _extent(m)
            scene.add_grid(
                "/ground",
                width=max(3.0, extent[0] + 1.0),
                height=max(2.0, extent[1] + 1.0),
                cell_size=0.5,
                position=(float(centre[0]), float(centre[1]), 0.0),
            )
            # A view from the subject's right and a little ahead, looking at the walkway centre.
            server.initial_camera.look_at = (float(centre[0]), float(centre[1]), 0.8)
            distance = max(2.2, 0.75 * float(extent[0]))
            server.initial_camera.position = (
                float(centre[0]) + 0.35 * distance,
                float(centre[1]) - distance,
                1.6,
            )
            cloud = scene.add_point_cloud(
                "/markers",
                points=np.zeros((0, 3), np.float32),
                colors=MARKER_COLOR,
                point_size=0.015,
                point_shape="circle",
                precision="float32",
            )
            frame_handles = {
                name: scene.add_frame(f"/segments/{name}", axes_length=0.15, axes_radius=0.008, visible=False)
                for name in seg
            }
            arrow_handles = {
                side: scene.add_arrows(
                    f"/grf/{side}",
                    points=np.zeros((1, 2, 3), np.float32),
                    colors=SIDE_COLOR.get(side, (40, 160, 40)),
                    shaft_radius=0.006,
                    head_radius=0.015,
                    head_length=0.04,
                    visible=False,
                )
                for side in loads
            }
            shown = {side: False for side in loads} | {name: False for name in seg}
            for k in frames:
                pts = m[k]
                cloud.points = pts[np.isfinite(pts).all(axis=1)].astype(np.float32)
                for name, handle in frame_handles.items():
                    ok = bool(pose_ok[name][k])
                    if ok:
                        handle.position = seg[name][0][k]
                        handle.wxyz = quats[name][k]
                    if ok != shown[name]:
                        handle.visible = shown[name] = ok
                for side, (force, cop) in loads.items():
                    f, c = force[k], cop[k]
                    show = bool(np.isfinite(f).all() and np.isfinite(c).all() and np.linalg.norm(f) >= 1.0)
                    if show:
                        arrow_handles[side].points = np.array([[c, c + f * grf_m_per_n]], dtype=np.float32)
                    if show != shown[side]:
                        arrow_handles[side].visible = shown[side] = show
                serializer.insert_sleep(dt)
            return serializer.serialize()
        finally:
            server.stop()


def decode_recording(data: bytes) -> dict:
    """Decode a `.viser` file's message list (for tests and diagnostics): the msgpack metadata dict,
    with `messages` a list of `(time_s, message dict)`; binary buffers are not resolved."""
    import msgspec
    import zstandard

    inner_size = int.from_bytes(data[:8], "little")
    inner = zstandard.ZstdDecompressor().decompress(data[8:], max_output_size=inner_size)
    n = int.from_bytes(inner[:8], "little")
    return msgspec.msgpack.decode(inner[8 : 8 + n])


def recording_for_trial(
    trial: Any,
    ground_reaction: Mapping[str, Mapping[str, Any]],
    *,
    frames: str = "auto",
    label_map: Mapping[str, str] | None = None,
    static: Any = None,
    subject: Any = None,
) -> bytes:
    """Glue for the analysis job: a `core.trial.Trial` and the result's ground reaction
    (`Result.ground_reaction` or the result JSON's `ground_reaction`: side -> {"force_n" (n,3) N,
    "cop_m" (n,3) m}) -> `make_recording` bytes. Segment poses are recomputed with
    `core.frames.segment_poses` (same frames source, label map, static trial and subject as the
    analysis); a trial whose poses cannot be built is recorded with markers and forces only."""
    from core.errors import CoreError
    from core.frames import segment_poses

    try:
        lm = dict(label_map) if label_map else None
        sp = segment_poses(trial, source=frames, label_map=lm, static=static, subject=subject)  # type: ignore[arg-type]
        poses = {name: (p.origin, p.rotation) for name, p in sp.poses.items()}
    except CoreError:
        poses = {}
    n = trial.markers.positions.shape[0]
    grf: dict[str, tuple[np.ndarray, np.ndarray]] = {}
    for side, g in ground_reaction.items():
        force = np.array([[np.nan] * 3 if v is None else v for v in g.get("force_n", [])], dtype=float)
        cop = np.array([[np.nan] * 3 if v is None else v for v in g.get("cop_m", [])], dtype=float)
        if force.shape == (n, 3) and cop.shape == (n, 3):
            grf[side] = (force, cop)
    m = trial.markers
    return make_recording(m.positions, list(m.labels), poses, grf, float(trial.rate_hz))
