"""Structural pre-check of C3D bytes, run before ezc3d sees untrusted input.

ezc3d trusts the counts a file declares; a few flipped bytes can make it allocate gigabytes or
loop for tens of seconds. This module reads the 512-byte header and walks the parameter section
(group/parameter records and their dimensions) only far enough to check that every declared
count fits inside the bytes actually present. It is not a reader: data stay ezc3d's job.

Layout (C3D user guide): header block 1 holds 16-bit words (1-based): w1 = parameter block
(low byte) and key 0x50 (high byte), w2 points, w3 analog values per frame, w4/w5 first/last
frame, w7-8 scale (float), w9 data start block, w10 analog samples per frame, w11-12 rate.
The parameter section starts with 4 bytes (reserved, reserved, number of blocks, processor:
84 Intel, 85 DEC, 86 MIPS big-endian), then records: name length (signed byte), id (signed
byte: < 0 group, > 0 parameter), name, int16 offset to the next record (0 = last), then for a
parameter: type (-1 char, 1 byte, 2 int16, 4 float), number of dimensions, dimensions (bytes),
data, description length, description.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field
from typing import BinaryIO

from core.errors import C3DError

BLOCK = 512
MAX_PARAMETER_BLOCKS = 255
MAX_DIMENSIONS = 7
MAX_ANALOG_PER_FRAME = 65535
_PROCESSORS = {84: "intel", 85: "dec", 86: "mips"}


@dataclass
class _Params:
    values: dict[tuple[str, str], tuple[int, tuple[int, ...], bytes]] = field(default_factory=dict)


def _float(raw: bytes, processor: str) -> float:
    if processor == "mips":
        return float(struct.unpack(">f", raw)[0])
    if processor == "dec":
        # VAX F-float: swap the 16-bit words, then IEEE with the exponent bias off by 2.
        swapped = raw[2:4] + raw[0:2]
        return float(struct.unpack("<f", swapped)[0]) / 4.0
    return float(struct.unpack("<f", raw)[0])


def _int_param(params: _Params, group: str, name: str, endian: str) -> list[int] | None:
    entry = params.values.get((group, name))
    if entry is None:
        return None
    dtype, dims, data = entry
    if dtype == 2:
        n = len(data) // 2
        return list(struct.unpack(f"{endian}{n}h", data[: 2 * n]))
    if dtype == 1:
        return list(data)
    return None


def _float_param(params: _Params, group: str, name: str, processor: str) -> list[float] | None:
    entry = params.values.get((group, name))
    if entry is None or entry[0] != 4:
        return None
    data = entry[2]
    return [_float(data[i : i + 4], processor) for i in range(0, len(data) - 3, 4)]


# The parameters declared_counts reads (in any group; the group is resolved after the walk).
_WANTED = frozenset({b"USED", b"FRAMES", b"DATA_START", b"LONG_FRAMES", b"SCALE", b"OFFSET"})


def _text(raw: bytes) -> str:
    return raw.decode("latin-1")


def _walk_parameters(data: bytes, start: int, end: int, endian: str) -> _Params:
    """Walk the group/parameter records in data[start:end]; raise C3DError on any overrun.

    Every record is checked; only the parameters named in ``_WANTED`` are kept."""
    groups: dict[int, str] = {}
    pending: list[tuple[int, str, int, tuple[int, ...], bytes]] = []
    little = endian != ">"
    pos = start + 4
    visited = 0
    while True:
        if pos + 2 > end:
            raise C3DError("C3D parameter section is truncated (a record runs past its end)")
        name_len, ident = data[pos], data[pos + 1]
        if name_len == 0:
            break  # some writers end the section with a zero-length record
        if name_len > 127:
            name_len = 256 - name_len  # a negative length marks a locked record
        name_end = pos + 2 + name_len
        if name_end + 2 > end:
            raise C3DError("C3D parameter section is truncated (a record name runs past its end)")
        raw_name = data[pos + 2 : name_end].strip().upper()
        lo, hi = data[name_end], data[name_end + 1]
        # Offsets are unsigned 16-bit in some writers (signed in the spec); they must move forward.
        offset = (hi << 8 | lo) if little else (lo << 8 | hi)
        body = name_end + 2
        nxt = name_end + offset if offset else end
        if ident > 127:  # a group (negative id)
            name = groups[256 - ident] = data[pos + 2 : name_end].decode("latin-1").strip().upper()
            if body + 1 > end or body + 1 + data[body] > max(nxt, body + 1):
                raise C3DError(f"C3D group {name!r} has a description past its record")
        elif ident > 0:
            if body + 2 > end:
                raise C3DError(f"C3D parameter {_text(raw_name)!r} is truncated")
            dtype, ndims = data[body], data[body + 1]
            if dtype == 255:
                dtype = -1
            elif dtype not in (1, 2, 4):
                dtype = dtype - 256 if dtype > 127 else dtype
                raise C3DError(f"C3D parameter {_text(raw_name)!r} has an invalid data type {dtype}")
            if ndims > MAX_DIMENSIONS:
                raise C3DError(
                    f"C3D parameter {_text(raw_name)!r} declares {ndims} dimensions (at most 7)"
                )
            dims_end = body + 2 + ndims
            if dims_end > end:
                raise C3DError(
                    f"C3D parameter {_text(raw_name)!r} has dimensions past the parameter section"
                )
            count = nonzero = abs(dtype)
            for d in data[body + 2 : dims_end]:
                count *= d
                nonzero *= d or 1
            if nonzero > end - start:
                raise C3DError(
                    f"C3D parameter {_text(raw_name)!r} declares dimensions "
                    f"{tuple(data[body + 2 : dims_end])}, larger than the section"
                )
            limit = nxt if nxt < end else end
            if dims_end + count + 1 > limit:
                raise C3DError(
                    f"C3D parameter {_text(raw_name)!r} declares {count} bytes of data, "
                    "more than its record holds"
                )
            if dims_end + count + 1 + data[dims_end + count] > limit:
                raise C3DError(f"C3D parameter {_text(raw_name)!r} has a description past its record")
            if raw_name in _WANTED:
                dims = tuple(data[body + 2 : dims_end])
                pending.append((ident, _text(raw_name), dtype, dims, data[dims_end : dims_end + count]))
        visited += 1
        if visited > 100_000:
            raise C3DError("C3D parameter section has too many records")
        if offset == 0:
            break
        if nxt <= pos:
            raise C3DError("C3D parameter records loop back on themselves")
        if nxt >= end:
            break  # the last record's offset may point just past the section
        pos = nxt
    params = _Params()
    for ident, name, dtype, dims, raw in pending:
        params.values[(groups.get(ident, f"#{ident}"), name)] = (dtype, dims, raw)
    return params


def check_c3d_bytes(data: bytes) -> None:
    """Raise ``C3DError`` unless the header and parameter counts fit inside ``data``.

    See :func:`declared_counts` for what is checked.
    """
    declared_counts(data)


@dataclass(frozen=True)
class Declared:
    """Counts a C3D declares (the larger of header and parameters where both give one)."""

    points: int
    frames: int
    analog_values_per_frame: int


def header_and_parameters(fh: BinaryIO) -> bytes:
    """The bytes of an open C3D file up to the end of its parameter section (header included).

    What :func:`declared_counts` reads (with ``size`` = the file's size): the data section stays
    on disk. Reads less if the file is shorter or the counts point beyond it.
    """
    data = fh.read(BLOCK)
    if len(data) < 2:
        return data
    pstart = max(data[0] - 1, 0) * BLOCK
    data += fh.read(max(0, pstart + 4 - len(data)))
    if len(data) >= pstart + 4:
        data += fh.read(max(0, pstart + data[pstart + 2] * BLOCK - len(data)))
    return data


def declared_counts(data: bytes, *, size: int | None = None) -> Declared:
    """Check the header and parameter counts against the file's size and return them.

    data: the file's bytes, or at least its header and parameter section
    (:func:`header_and_parameters`); size: the file's size in bytes (default ``len(data)``).

    Checks: the C3D key byte, the parameter block pointer and block count, the processor type,
    every parameter record and its declared data size, and that points x frames and analog
    samples (from the header and from POINT/ANALOG parameters, whichever is larger) fit between
    the data start block and the end of the bytes.
    """
    n = len(data) if size is None else size
    if n < 2 * BLOCK:
        raise C3DError(f"not a C3D file: {n} bytes is shorter than a header and a parameter block")
    param_block = data[0]
    if data[1] != 0x50:
        raise C3DError("not a C3D file: the header's key byte is not 0x50")
    if param_block < 2:
        raise C3DError(f"C3D header points to parameter block {param_block} (must be >= 2)")
    pstart = (param_block - 1) * BLOCK
    if pstart + 4 > n:
        raise C3DError("C3D file is truncated before its parameter section")
    processor_code = data[pstart + 3]
    processor = _PROCESSORS.get(processor_code)
    if processor is None:
        raise C3DError(f"C3D parameter section has an unknown processor type {processor_code}")
    endian = ">" if processor == "mips" else "<"
    nblocks = data[pstart + 2]
    if nblocks == 0:
        raise C3DError("C3D parameter section declares zero blocks")
    pend = pstart + nblocks * BLOCK
    if pend > n:
        raise C3DError(
            f"C3D file is truncated: the parameter section declares {nblocks} blocks "
            f"({pend} bytes) but the file has {n}"
        )

    words = struct.unpack(f"{endian}12H", data[2:26])
    n_points_h, analog_per_frame_h, first_h, last_h = words[0], words[1], words[2], words[3]
    data_block_h = words[7]
    spf_h = words[8]
    scale_h = _float(data[12:16], processor)

    params = _walk_parameters(data, pstart, pend, endian)
    p_used = _int_param(params, "POINT", "USED", endian)
    a_used = _int_param(params, "ANALOG", "USED", endian)
    p_frames = _int_param(params, "POINT", "FRAMES", endian)
    p_data_start = _int_param(params, "POINT", "DATA_START", endian)
    long_frames = _float_param(params, "POINT", "LONG_FRAMES", processor)
    p_scale = _float_param(params, "POINT", "SCALE", processor)

    def u16(values: list[int] | None) -> int:
        return values[0] & 0xFFFF if values else 0

    n_points = max(n_points_h, u16(p_used))
    header_frames = last_h - first_h + 1 if last_h >= first_h else 0
    frames = max(header_frames, u16(p_frames))
    if long_frames and long_frames[0] == long_frames[0] and 0 < long_frames[0] < 2**31:
        frames = max(frames, int(long_frames[0]))
    n_analog = u16(a_used)
    if analog_per_frame_h > MAX_ANALOG_PER_FRAME:
        raise C3DError(f"C3D header declares {analog_per_frame_h} analog values per frame")
    spf = spf_h
    if n_analog and analog_per_frame_h and analog_per_frame_h % n_analog == 0:
        spf = max(spf, analog_per_frame_h // n_analog)
    analog_values = max(analog_per_frame_h, n_analog * spf)

    channels = n_analog or (analog_per_frame_h // spf_h if spf_h else 0)
    if channels:
        # ezc3d dereferences these per channel without checking (a missing one segfaults it).
        for pname in ("SCALE", "OFFSET"):
            entry = params.values.get(("ANALOG", pname))
            if entry is None:
                raise C3DError(f"C3D parameter ANALOG:{pname} is missing for {channels} analog channels")
            size = 1
            for d in entry[1]:
                size *= d
            if size < channels:
                raise C3DError(
                    f"C3D parameter ANALOG:{pname} has {size} values for {channels} analog channels"
                )

    data_block = max(data_block_h, u16(p_data_start))
    if data_block == 0:
        raise C3DError("C3D header declares no data start block")
    if data_block_h and data_block_h <= param_block:
        raise C3DError(f"C3D data start block {data_block_h} lies inside the header/parameters")
    dstart = (data_block - 1) * BLOCK
    if dstart > n:
        raise C3DError(f"C3D file is truncated: data should start at byte {dstart}, file has {n}")

    scale = p_scale[0] if p_scale else scale_h
    word = 4 if scale < 0 else 2
    frame_bytes = (4 * n_points + analog_values) * word
    needed = dstart + frames * frame_bytes
    if needed > n:
        raise C3DError(
            f"C3D file is truncated or its counts are corrupt: {frames} frames of {n_points} points and "
            f"{analog_values} analog values need {needed} bytes, the file has {n}"
        )
    return Declared(points=n_points, frames=frames, analog_values_per_frame=analog_values)
