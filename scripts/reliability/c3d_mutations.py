"""Deterministic mutations of real C3D files for the reliability runs (scripts/reliability/, tests).

``mutate(data, rng)`` returns ``(kind, mutated bytes)``; the same seed gives the same case, so a
failing case is reproduced from its seed alone. Kinds: truncation, byte flips (anywhere or in the
header and parameter section), header words (pointers, counts, frames, scale, rate), parameter
records (name length, next-record offset, type, dimension count and sizes), absurd counts in the
POINT/ANALOG parameters, huge declared sizes, processor type (endianness) and spliced garbage.
"""

from __future__ import annotations

import random
import struct
from collections.abc import Callable, Iterator
from dataclasses import dataclass

BLOCK = 512
_HEADER_WORDS = (1, 2, 3, 4, 5, 9, 10)  # 1-based 16-bit words with counts and pointers
_ABSURD = (0, 1, 255, 32767, -1, -32768, 65535, 1 << 20, 1 << 31 - 1)


@dataclass(frozen=True)
class Param:
    """Where one parameter record's fields sit in the file (byte offsets)."""

    group: str
    name: str
    record: int  # the name-length byte
    next_offset: int  # the int16 offset to the next record
    type_: int
    ndims: int
    dims: int  # first dimension byte
    data: int  # first data byte
    dtype: int
    shape: tuple[int, ...]


def _section(data: bytes) -> tuple[int, int]:
    start = (data[0] - 1) * BLOCK if data and data[0] >= 1 else BLOCK
    n_blocks = data[start + 2] if start + 2 < len(data) else 1
    return start, min(len(data), start + max(1, n_blocks) * BLOCK)


def parameters(data: bytes) -> list[Param]:
    """The parameter records of an (intact, Intel) file; stops quietly at anything odd."""
    start, end = _section(data)
    groups: dict[int, str] = {}
    out: list[Param] = []
    pos = start + 4
    while pos + 2 <= end:
        n = abs(struct.unpack("b", data[pos : pos + 1])[0])
        ident = struct.unpack("b", data[pos + 1 : pos + 2])[0]
        if n == 0 or pos + 4 + n > end:
            break
        name = data[pos + 2 : pos + 2 + n].decode("latin-1").upper()
        off_at = pos + 2 + n
        offset = struct.unpack("<h", data[off_at : off_at + 2])[0]
        if ident < 0:
            groups[-ident] = name
        elif off_at + 4 <= end:
            t = off_at + 2
            dtype = struct.unpack("b", data[t : t + 1])[0]
            ndims = data[t + 1]
            shape = tuple(data[t + 2 : t + 2 + ndims])
            out.append(
                Param(groups.get(ident, "?"), name, pos, off_at, t, t + 1, t + 2, t + 2 + ndims, dtype, shape)
            )
        if offset <= 0:
            break
        pos = off_at + offset
    for p in out:
        p_group = groups.get(_ident(data, p.record), p.group)
        object.__setattr__(p, "group", p_group)
    return out


def _ident(data: bytes, record: int) -> int:
    return int(struct.unpack("b", data[record + 1 : record + 2])[0])


def _put16(buf: bytearray, at: int, value: int) -> None:
    if 0 <= at and at + 2 <= len(buf):
        buf[at : at + 2] = struct.pack("<H", value & 0xFFFF)


def _put8(buf: bytearray, at: int, value: int) -> None:
    if 0 <= at < len(buf):
        buf[at] = value & 0xFF


Mutator = Callable[[bytearray, random.Random, list[Param]], bytearray]


def _truncate(buf: bytearray, rng: random.Random, _p: list[Param]) -> bytearray:
    start, end = _section(bytes(buf))
    cut = rng.randrange(0, end + 1) if rng.random() < 0.6 else rng.randrange(0, len(buf))
    return buf[:cut]


def _flip_any(buf: bytearray, rng: random.Random, _p: list[Param]) -> bytearray:
    for _ in range(rng.randint(1, 16)):
        i = rng.randrange(len(buf))
        buf[i] = rng.randrange(256) if rng.random() < 0.5 else buf[i] ^ (1 << rng.randrange(8))
    return buf


def _flip_meta(buf: bytearray, rng: random.Random, _p: list[Param]) -> bytearray:
    _, end = _section(bytes(buf))
    for _ in range(rng.randint(1, 8)):
        _put8(buf, rng.randrange(max(1, min(end, len(buf)))), rng.randrange(256))
    return buf


def _header_word(buf: bytearray, rng: random.Random, _p: list[Param]) -> bytearray:
    for _ in range(rng.randint(1, 3)):
        w = rng.choice(_HEADER_WORDS)
        _put16(buf, 2 * (w - 1), rng.choice(_ABSURD) if rng.random() < 0.7 else rng.randrange(65536))
    if rng.random() < 0.3:  # scale or rate float
        at = rng.choice((12, 20))
        if at + 4 <= len(buf):
            buf[at : at + 4] = struct.pack(
                "<f", rng.choice((0.0, -1.0, 1e38, float("nan"), float("inf"), 1e-38))
            )
    return buf


def _param_record(buf: bytearray, rng: random.Random, params: list[Param]) -> bytearray:
    if not params:
        return _flip_meta(buf, rng, params)
    p = rng.choice(params)
    field = rng.randrange(5)
    if field == 0:
        _put8(buf, p.record, rng.randrange(256))
    elif field == 1:
        _put16(buf, p.next_offset, rng.choice(_ABSURD) if rng.random() < 0.5 else rng.randrange(65536))
    elif field == 2:
        _put8(buf, p.type_, rng.choice((0, 3, 5, 8, 127, 128, 255, 1, 2, 4)))
    elif field == 3:
        _put8(buf, p.ndims, rng.choice((0, 1, 2, 3, 7, 8, 100, 255)))
    else:
        for k in range(len(p.shape)):
            _put8(buf, p.dims + k, rng.choice((0, 1, 255, rng.randrange(256))))
    return buf


_COUNTS = (("POINT", "USED"), ("ANALOG", "USED"), ("POINT", "FRAMES"), ("FORCE_PLATFORM", "USED"),
           ("POINT", "DATA_START"), ("EVENT", "USED"), ("TRIAL", "ACTUAL_END_FIELD"))  # fmt: skip


def _absurd_count(buf: bytearray, rng: random.Random, params: list[Param]) -> bytearray:
    numeric = [p for p in params if p.dtype in (1, 2) and (p.group, p.name) in _COUNTS] or [
        p for p in params if p.dtype == 2
    ]
    if not numeric:
        return _header_word(buf, rng, params)
    for p in rng.sample(numeric, k=min(len(numeric), rng.randint(1, 3))):
        if p.dtype == 2:
            _put16(buf, p.data, rng.choice(_ABSURD))
        else:
            _put8(buf, p.data, rng.randrange(256))
    return buf


def _huge_sizes(buf: bytearray, rng: random.Random, params: list[Param]) -> bytearray:
    choice = rng.randrange(4)
    start, _ = _section(bytes(buf))
    if choice == 0:
        _put8(buf, start + 2, 255)  # 255 parameter blocks declared
    elif choice == 1:
        _put16(buf, 16, 65535)  # data start block
    elif choice == 2:
        _put16(buf, 2, 65535)  # points
        _put16(buf, 8, 65535)  # last frame
    elif params:
        p = rng.choice([q for q in params if q.shape] or params)
        for k in range(len(p.shape)):
            _put8(buf, p.dims + k, 255)
    return buf


def _processor(buf: bytearray, rng: random.Random, _p: list[Param]) -> bytearray:
    start, _ = _section(bytes(buf))
    _put8(buf, start + 3, rng.choice((0, 83, 85, 86, 87, 255)))
    return buf


def _splice(buf: bytearray, rng: random.Random, _p: list[Param]) -> bytearray:
    i = rng.randrange(len(buf))
    n = rng.randint(1, 4096)
    junk = bytes(rng.randrange(256) for _ in range(min(n, 64))) * (n // 64 + 1)
    mode = rng.randrange(3)
    if mode == 0:
        return buf[:i] + junk[:n] + buf[i:]  # insert: every later offset shifts
    if mode == 1:
        return buf[:i] + buf[i + n :]  # delete a run
    buf[i : i + n] = bytes(min(n, len(buf) - i))  # zero a run
    return buf


MUTATORS: dict[str, Mutator] = {
    "truncate": _truncate,
    "flip_any": _flip_any,
    "flip_meta": _flip_meta,
    "header_word": _header_word,
    "param_record": _param_record,
    "absurd_count": _absurd_count,
    "huge_sizes": _huge_sizes,
    "processor": _processor,
    "splice": _splice,
}


def mutate(data: bytes, rng: random.Random, params: list[Param] | None = None) -> tuple[str, bytes]:
    """One mutation (sometimes two stacked) of ``data``; returns (kind, bytes)."""
    params = parameters(data) if params is None else params
    kinds = [rng.choice(list(MUTATORS))]
    if rng.random() < 0.15:
        kinds.append(rng.choice(list(MUTATORS)))
    buf = bytearray(data)
    for k in kinds:
        if not buf:
            break
        buf = MUTATORS[k](buf, rng, params)
    return "+".join(kinds), bytes(buf)


def cases(sources: dict[str, bytes], n: int, seed: int) -> Iterator[tuple[int, str, str, bytes]]:
    """n cases (case seed, source name, kind, bytes); case i uses Random(seed * 1_000_003 + i)."""
    names = sorted(sources)
    parsed = {k: parameters(v) for k, v in sources.items()}
    for i in range(n):
        case_seed = seed * 1_000_003 + i
        rng = random.Random(case_seed)
        name = rng.choice(names)
        kind, data = mutate(sources[name], rng, parsed[name])
        yield case_seed, name, kind, data
