"""Write C3D files with ezc3d: the synthetic demo trial."""

from __future__ import annotations

import os
import tempfile

import ezc3d
import numpy as np

from core.demo import DemoTrial

_KIND = {"foot_strike": "Foot Strike", "foot_off": "Foot Off"}


def demo_to_c3d_bytes(demo: DemoTrial) -> bytes:
    """The demo as a Vicon-like C3D: points in mm, two type-2 plates in N and N·mm, events."""
    c3d = ezc3d.c3d()
    labels = list(demo.points)
    n = demo.time_s.size
    pts = np.ones((4, len(labels), n))
    for i, label in enumerate(labels):
        pts[:3, i, :] = demo.points[label].T * 1000.0
    c3d["parameters"]["POINT"]["RATE"]["value"] = [demo.rate_hz]
    c3d["parameters"]["POINT"]["LABELS"]["value"] = tuple(labels)
    c3d["parameters"]["POINT"]["UNITS"]["value"] = ["mm"]
    c3d["data"]["points"] = pts

    analog_labels: list[str] = []
    units: list[str] = []
    columns = []
    for k, plate in enumerate(demo.plates, start=1):
        for j, name in enumerate(("Fx", "Fy", "Fz", "Mx", "My", "Mz")):
            analog_labels.append(f"{name}{k}")
            scale = 1.0 if j < 3 else 1000.0  # moments stored in N·mm
            units.append("N" if j < 3 else "Nmm")
            columns.append(plate.channels[:, j] * scale)
    analogs = np.stack(columns, axis=0)[None, :, :]
    c3d["parameters"]["ANALOG"]["RATE"]["value"] = [demo.analog_rate_hz]
    c3d["parameters"]["ANALOG"]["LABELS"]["value"] = tuple(analog_labels)
    c3d["parameters"]["ANALOG"]["UNITS"]["value"] = tuple(units)
    c3d["data"]["analogs"] = analogs
    c3d.add_parameter("POINT", "DESCRIPTIONS", tuple("" for _ in labels))

    n_plates = len(demo.plates)
    c3d["parameters"]["FORCE_PLATFORM"]["USED"]["value"] = [n_plates]
    c3d["parameters"]["FORCE_PLATFORM"]["TYPE"]["value"] = [2] * n_plates
    corners = np.stack([p.corners.T * 1000.0 for p in demo.plates], axis=2)  # (3, 4, n_plates)
    c3d["parameters"]["FORCE_PLATFORM"]["CORNERS"]["value"] = corners
    origin = np.stack([p.origin_stored * 1000.0 for p in demo.plates], axis=1)  # (3, n_plates)
    c3d["parameters"]["FORCE_PLATFORM"]["ORIGIN"]["value"] = origin
    channel = np.arange(1, 6 * n_plates + 1).reshape(n_plates, 6).T
    c3d["parameters"]["FORCE_PLATFORM"]["CHANNEL"]["value"] = channel
    c3d["parameters"]["FORCE_PLATFORM"]["CAL_MATRIX"]["value"] = np.zeros((6, 6, n_plates))

    contexts = [e.side.capitalize() for e in demo.events]
    ev_labels = [_KIND[e.kind] for e in demo.events]
    times = np.array([[0.0] * len(demo.events), [e.time_s for e in demo.events]])
    c3d.add_parameter("EVENT", "USED", [len(demo.events)])
    c3d.add_parameter("EVENT", "CONTEXTS", contexts)
    c3d.add_parameter("EVENT", "LABELS", ev_labels)
    c3d.add_parameter("EVENT", "TIMES", times)
    s = demo.subject
    c3d.add_parameter("PROCESSING", "Bodymass", [float(s.mass_kg or 0.0)])
    c3d.add_parameter("PROCESSING", "Height", [float((s.height_m or 0.0) * 1000.0)])
    for key, value in (
        ("LLegLength", s.leg_length_left_m), ("RLegLength", s.leg_length_right_m),
        ("LKneeWidth", s.knee_width_left_m), ("RKneeWidth", s.knee_width_right_m),
        ("LAnkleWidth", s.ankle_width_left_m), ("RAnkleWidth", s.ankle_width_right_m),
        ("InterAsisDistance", s.inter_asis_m), ("MarkerDiameter", s.marker_diameter_m),
    ):
        c3d.add_parameter("PROCESSING", key, [float((value or 0.0) * 1000.0)])

    fd, path = tempfile.mkstemp(suffix=".c3d")
    os.close(fd)
    try:
        c3d.write(path)
        with open(path, "rb") as fh:
            return fh.read()
    finally:
        os.unlink(path)
