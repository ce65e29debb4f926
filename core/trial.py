"""The trial: what one C3D file holds, in SI units and in the gaitid lab frame.

Lab frame (see docs/conventions.md): X anterior (walking direction), Y left, Z up; metres.
Arrays are frame-major. All dataclasses are frozen; arrays inside them must not be mutated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property
from typing import Literal

import numpy as np

Side = Literal["left", "right"]
EventKind = Literal["foot_strike", "foot_off"]
EventSource = Literal["file", "plate", "kinematics"]


@dataclass(frozen=True)
class Markers:
    """Marker trajectories.

    positions: (n_frames, n_markers, 3) m, lab frame; NaN where the marker is missing.
    labels: trimmed, unique (duplicates get a suffix ``_2``, ``_3`` ...).
    """

    labels: tuple[str, ...]
    positions: np.ndarray
    rate_hz: float
    first_frame: int

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def time_s(self) -> np.ndarray:
        """(n_frames,) s from the start of the capture: (first_frame + i) / rate."""
        return (self.first_frame + np.arange(self.n_frames)) / self.rate_hz

    def has(self, label: str) -> bool:
        return label in self.labels

    def get(self, label: str) -> np.ndarray:
        """(n_frames, 3) m trajectory of one marker; KeyError if absent."""
        return self.positions[:, self.labels.index(label), :]


@dataclass(frozen=True)
class Analog:
    """Analog channels scaled as (raw - OFFSET) * SCALE * GEN_SCALE, in the file's units.

    values: (n_samples, n_channels); units: ANALOG:UNITS per channel (e.g. "N", "Nmm", "V").
    """

    labels: tuple[str, ...]
    units: tuple[str, ...]
    values: np.ndarray
    rate_hz: float
    samples_per_frame: int


@dataclass(frozen=True)
class Wrench:
    """Ground reaction on the body from one plate (or one foot), lab frame.

    force: (n, 3) N, the load the ground applies to the body (vertical > 0 when loaded).
    cop: (n, 3) m centre of pressure on the plate surface; NaN where not loaded.
    free_moment: (n, 3) N·m about the vertical through the COP (only z is non-zero).
    loaded: (n,) bool, vertical force above the threshold. Where not loaded, force and
    free_moment are 0.
    """

    force: np.ndarray
    cop: np.ndarray
    free_moment: np.ndarray
    loaded: np.ndarray


@dataclass(frozen=True)
class ForcePlate:
    """One FORCE_PLATFORM entry.

    index: 1-based as in the file. corners: (4, 3) m lab frame. origin: (3,) m, the sensor
    origin relative to the plate centre in the plate frame, after the ORIGIN sign rule.
    channels: 1-based analog channel numbers from FORCE_PLATFORM:CHANNEL.
    at_points: wrench per point frame (n_frames): anti-alias FIR to the point rate, then the
    kinematics' filter there (``core.forceplates.to_point_rate``). local_force, local_moment:
    (n_samples, 3) N and N·m about the surface centre, in plate axes, per analog sample,
    unfiltered (ZERO baseline removed). threshold_n: the vertical force (N) above which the plate
    counts as loaded.
    """

    index: int
    plate_type: int
    corners: np.ndarray
    origin: np.ndarray
    channels: tuple[int, ...]
    at_points: Wrench
    local_force: np.ndarray
    local_moment: np.ndarray
    threshold_n: float

    @property
    def vertical_force_analog(self) -> np.ndarray:
        """(n_samples,) N, the lab vertical force per analog sample, unfiltered and unthresholded."""
        from core.forceplates import plate_axes

        return self.local_force @ plate_axes(self.corners)[2]

    @cached_property
    def at_analog(self) -> Wrench:
        """Wrench per analog sample (n_samples), unfiltered; computed on first use."""
        from core.forceplates import lab_wrench, plate_axes

        return lab_wrench(
            self.local_force, self.local_moment, axes=plate_axes(self.corners),
            centre_m=self.corners.mean(axis=0), threshold_n=self.threshold_n,
        )  # fmt: skip


@dataclass(frozen=True)
class Event:
    """A gait event. time_s as Markers.time_s (capture time, s)."""

    time_s: float
    side: Side
    kind: EventKind
    source: EventSource


@dataclass(frozen=True)
class Subject:
    """Anthropometrics; None where unknown. Lengths in m, mass in kg, angles in rad."""

    mass_kg: float | None = None
    height_m: float | None = None
    leg_length_left_m: float | None = None
    leg_length_right_m: float | None = None
    knee_width_left_m: float | None = None
    knee_width_right_m: float | None = None
    ankle_width_left_m: float | None = None
    ankle_width_right_m: float | None = None
    inter_asis_m: float | None = None
    marker_diameter_m: float | None = None
    # Plug-in Gait static offsets, rad: keys like "left_static_plantar_flexion",
    # "left_static_rotation_offset", "left_thigh_rotation", "left_shank_rotation", "left_tibial_torsion".
    static_offsets_rad: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class ModelOutput:
    """A 3-component model output stored in the file (e.g. Plug-in Gait's LKneeMoment).

    values: (n_frames, 3) in ``unit`` (already converted: deg, N·m/kg, N/kg, W/kg); NaN where
    the file has no output. kind: "angle" | "moment" | "force" | "power".
    """

    label: str
    kind: str
    unit: str
    values: np.ndarray


@dataclass(frozen=True)
class Trial:
    """One capture, in SI units and the gaitid lab frame.

    lab_rotation: (3, 3), maps file coordinates to lab coordinates (x_lab = R @ x_file).
    segment_points: virtual points a commercial model stored (PELO, LFEO, ...), (n_frames, 3) m.
    """

    markers: Markers
    analog: Analog | None
    plates: tuple[ForcePlate, ...]
    events: tuple[Event, ...]
    subject: Subject
    segment_points: dict[str, np.ndarray]
    model_outputs: dict[str, ModelOutput]
    lab_rotation: np.ndarray
    measurement_type: str | None = None

    @property
    def n_frames(self) -> int:
        return self.markers.n_frames

    @property
    def rate_hz(self) -> float:
        return self.markers.rate_hz

    @property
    def first_frame(self) -> int:
        return self.markers.first_frame

    @property
    def time_s(self) -> np.ndarray:
        return self.markers.time_s
