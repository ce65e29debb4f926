"""Domain errors raised by the core.

Every error the core raises on bad input is a ``CoreError`` subclass whose message names the
problem in words a lab engineer understands. The service maps them to HTTP 4xx; the CLI prints
them. ``code`` is a stable machine-readable identifier.
"""


class CoreError(Exception):
    """Base class: bad input or an impossible request, never a bug."""

    code = "core_error"

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def __reduce__(self) -> tuple[object, ...]:
        # Pickle by state, not by constructor arguments: subclasses take other arguments (field,
        # missing), and core.io.c3d.read_c3d_isolated sends errors from its child over a pipe.
        return (_rebuild, (type(self), dict(self.__dict__)))


def _rebuild(cls: type[CoreError], state: dict[str, object]) -> CoreError:
    err = cls.__new__(cls)
    Exception.__init__(err, state.get("message", ""))
    err.__dict__.update(state)
    return err


class C3DError(CoreError):
    """The bytes are not a readable C3D file (not C3D, truncated, corrupt, absurd counts)."""

    code = "invalid_c3d"


class MissingDataError(CoreError):
    """The file is readable but lacks what the analysis needs (frames, markers, plates)."""

    code = "missing_data"


class MissingMarkersError(MissingDataError):
    """Markers required for a segment are absent; ``missing`` maps segment -> marker labels."""

    code = "missing_markers"

    def __init__(self, missing: dict[str, list[str]]) -> None:
        self.missing = {k: list(v) for k, v in missing.items()}
        parts = [f"{seg}: {', '.join(labels)}" for seg, labels in self.missing.items()]
        super().__init__("missing markers for segment(s) " + "; ".join(parts))


class NoForcePlatesError(MissingDataError):
    """Kinetics were requested but the trial has no (usable) force plates."""

    code = "no_force_plates"


class UnsupportedPlateError(CoreError):
    """A FORCE_PLATFORM entry has a type or channel layout we cannot interpret."""

    code = "unsupported_force_plate"


class ParameterError(CoreError):
    """Anthropometrics, segment parameters or options are absent, non-finite or absurd.

    ``field`` names the offending input (e.g. ``"mass_kg"`` or ``"segments.left_shank.mass_scale"``).
    """

    code = "invalid_parameter"

    def __init__(self, field: str, message: str) -> None:
        self.field = field
        super().__init__(f"{field}: {message}")
