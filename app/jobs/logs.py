"""Structured job logs: one event per line, as ``key=value`` text or JSON lines.

Events carry ids only (job, trial, lab, worker) and job kinds, error codes, durations: never a
subject's name, a file name or an error message that might quote input. ``event(log, "job_done",
job=3, trial=7)`` writes ``event=job_done job=3 trial=7`` (text) or ``{"event": "job_done", ...}``.
"""

from __future__ import annotations

import json
import logging
import sys
from datetime import UTC, datetime
from typing import Any


def _kv_value(v: object) -> str:
    s = f"{v:.3f}" if isinstance(v, float) else str(v)
    return json.dumps(s) if (not s or any(c in s for c in ' "=')) else s


def event(logger: logging.Logger, name: str, *, level: int = logging.INFO, **fields: Any) -> None:
    """Log the event ``name`` with ``fields`` (ids, codes, numbers)."""
    if logger.isEnabledFor(level):
        text = " ".join([f"event={name}"] + [f"{k}={_kv_value(v)}" for k, v in fields.items()])
        logger.log(level, text, extra={"event": name, "fields": fields})


class KeyValueFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        ts = datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds")
        line = f"ts={ts} level={record.levelname} logger={record.name} {record.getMessage()}"
        if record.exc_info:
            line += "\n" + self.formatException(record.exc_info)
        return line


class JsonFormatter(logging.Formatter):
    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "ts": datetime.fromtimestamp(record.created, UTC).isoformat(timespec="milliseconds"),
            "level": record.levelname,
            "logger": record.name,
        }
        fields = getattr(record, "fields", None)
        if isinstance(fields, dict):
            out["event"] = getattr(record, "event", None)
            out.update({k: v for k, v in fields.items() if k not in out})
        else:
            out["message"] = record.getMessage()
        if record.exc_info:
            out["exception"] = self.formatException(record.exc_info)
        return json.dumps(out, default=str)


def configure(fmt: str = "text", level: int = logging.INFO) -> None:
    """Root logging to stderr in ``fmt`` ('text': key=value lines, 'json': JSON lines)."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter() if fmt == "json" else KeyValueFormatter())
    root = logging.getLogger()
    for h in list(root.handlers):
        root.removeHandler(h)
    root.addHandler(handler)
    root.setLevel(level)
    logging.getLogger("procrastinate").setLevel(logging.WARNING)  # its per-job INFO lines repeat ours
