"""The summary of a trial kept with the upload (and used to pre-fill forms)."""

from __future__ import annotations

import math
from dataclasses import fields
from typing import Any

import numpy as np

from core.trial import Trial


def _num(x: float | None) -> float | None:
    return None if x is None or not math.isfinite(float(x)) else float(x)


def _text(value: Any) -> Any:
    """Strings made encodable: ezc3d hands undecodable label bytes over as lone surrogates, which
    no JSON response (UTF-8) can carry; they become U+FFFD."""
    if isinstance(value, str):
        return value.encode("utf-16", "surrogatepass").decode("utf-16", "replace")
    if isinstance(value, list):
        return [_text(v) for v in value]
    if isinstance(value, dict):
        return {_text(k): _text(v) for k, v in value.items()}
    return value


def trial_summary(trial: Trial) -> dict[str, Any]:
    """Rates (Hz), frames, marker labels, plates, events (s), subject fields (SI) from the file."""
    summary: dict[str, Any] = _text(_summary(trial))
    return summary


def _summary(trial: Trial) -> dict[str, Any]:
    subject = {
        f.name: _num(getattr(trial.subject, f.name))
        for f in fields(trial.subject)
        if f.name != "static_offsets_rad" and getattr(trial.subject, f.name) is not None
    }
    loaded = []
    for p in trial.plates:
        w = p.at_points
        fz = np.asarray(w.force, float)[:, 2] if np.size(w.force) else np.zeros(0)
        loaded.append(
            {
                "index": p.index,
                "type": p.plate_type,
                "loaded": bool(np.any(w.loaded)),
                "peak_force_n": _num(float(np.nanmax(fz))) if fz.size and np.isfinite(fz).any() else None,
            }
        )
    return {
        "point_rate_hz": float(trial.rate_hz),
        "analog_rate_hz": float(trial.analog.rate_hz) if trial.analog is not None else None,
        "n_frames": int(trial.n_frames),
        "first_frame": int(trial.first_frame),
        "duration_s": float(trial.n_frames / trial.rate_hz) if trial.rate_hz else None,
        "markers": list(trial.markers.labels),
        "n_markers": len(trial.markers.labels),
        "plates": loaded,
        "events": [
            {"time_s": e.time_s, "side": e.side, "kind": e.kind, "source": e.source} for e in trial.events
        ],
        "subject": subject,
        "measurement_type": trial.measurement_type,
        "model_outputs": sorted(trial.model_outputs),
        "segment_points": sorted(trial.segment_points),
    }
