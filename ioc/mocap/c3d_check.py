"""Check a c3d file's structure on its raw bytes, before ezc3d parses it.

ezc3d trusts the sizes a file announces: cut inside its parameter section it loops forever (and
ignores Ctrl-C), and with noise in the header or the parameters it reads a wrong number of
points, samples or frames. These checks follow the same structure (C3D User Guide, c3d.org) with
every position bounded by the real file size, so a damaged file is refused in about a
millisecond, with what is wrong in it.
"""

from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from pathlib import Path

from ioc.errors import DataFileError

BLOCK_BYTES = 512  # the header is one block; the parameters and the data start on block bounds
_KEY = 0x50  # header byte 2 of every c3d file
_PROCESSORS = (84, 85, 86)  # Intel, DEC, MIPS (big-endian)
_TYPE_BYTES = {-1: 1, 1: 1, 2: 2, 4: 4}  # parameter data types: char, byte, int16, float
_MAX_DIMENSIONS = 7
# Two copies of a float (header and parameter) agree to this relative tolerance, as in ezc3d.
_FLOAT_RTOL = 1e-4


def damaged(path: Path, what: str) -> DataFileError:
    """The error for a damaged c3d file: what is wrong in it and what to do about it."""
    return DataFileError(
        f"{path}: {what}; the file is damaged. Re-export it from the capture software or "
        "replace it with an intact copy."
    )


@dataclass(frozen=True)
class _Numbers:
    """Reads the numbers of the raw file in its processor's format."""

    raw: bytes
    order: str  # struct byte order: "<" (Intel, DEC) or ">" (MIPS)
    dec: bool

    def uint16(self, at: int) -> int:
        """The unsigned 16-bit word at byte `at`."""
        return struct.unpack_from(self.order + "H", self.raw, at)[0]

    def int16(self, at: int) -> int:
        """The signed 16-bit word at byte `at`."""
        return struct.unpack_from(self.order + "h", self.raw, at)[0]

    def float32(self, at: int) -> float:
        """The 4-byte float at byte `at`."""
        if self.dec:
            # A DEC F-float is an IEEE single with its 16-bit halves swapped, 4 times larger.
            swapped = self.raw[at + 2 : at + 4] + self.raw[at : at + 2]
            return struct.unpack("<f", swapped)[0] / 4.0
        return struct.unpack_from(self.order + "f", self.raw, at)[0]


@dataclass(frozen=True)
class _Parameter:
    """Where a parameter's values are: data type, number of values, byte of the first one."""

    kind: int
    count: int
    at: int


def check_c3d(path: Path) -> None:
    """Raise DataFileError if the c3d's header, parameter section or data size is damaged."""
    path = Path(path)
    raw = path.read_bytes()
    size = len(raw)
    if size < BLOCK_BYTES:
        raise damaged(path, f"it is {size} bytes long, shorter than the {BLOCK_BYTES}-byte header")
    if raw[1] != _KEY:
        raise damaged(
            path, f"header byte 2 is 0x{raw[1]:02x}, not the 0x{_KEY:02x} of every c3d file"
        )
    if raw[0] < 2:
        raise damaged(path, f"the header puts the parameters in block {raw[0]}, inside itself")
    start = (raw[0] - 1) * BLOCK_BYTES
    if start + 4 > size:
        raise damaged(
            path, f"the header puts the parameters at byte {start}, the file ends at {size} bytes"
        )
    blocks, processor = raw[start + 2], raw[start + 3]
    end = start + blocks * BLOCK_BYTES
    if blocks == 0 or end > size:
        raise damaged(
            path,
            f"the header announces {blocks} parameter blocks from byte {start} but the file ends "
            f"at {size} bytes",
        )
    if processor not in _PROCESSORS:
        raise damaged(
            path,
            f"the processor type (byte {start + 3}) is {processor}, none of 84 (Intel), 85 (DEC) "
            "and 86 (MIPS)",
        )
    numbers = _Numbers(raw, ">" if processor == 86 else "<", processor == 85)
    _check_data_size(path, numbers, _parameters(path, numbers, start + 4, end), end)


def _shown(name: str) -> str:
    """A record name for a message: noise can make it long and unprintable."""
    return repr(name if len(name) <= 20 else name[:20] + "...")


def _parameters(path: Path, numbers: _Numbers, at: int, end: int) -> dict[str, _Parameter]:
    """Walk the linked list of group and parameter records: 'GROUP:NAME' -> its values' place."""
    raw = numbers.raw

    def past_end(record: int) -> DataFileError:
        return damaged(
            path,
            f"the parameter record at byte {record} runs past the parameter section's end at byte "
            f"{end}",
        )

    groups: dict[int, str] = {}
    found: dict[tuple[int, str], _Parameter] = {}
    # Each step lands beyond the end of the record it leaves and before `end`, so the walk takes
    # fewer steps than the section has bytes, whatever the bytes are.
    while True:
        if at + 2 > end:
            raise past_end(at)
        length, owner = struct.unpack_from("bb", raw, at)
        if length == 0:  # the end-of-list marker
            break
        name_end = at + 2 + abs(length)
        if name_end + 4 > end:
            raise past_end(at)
        name = raw[at + 2 : name_end].decode("latin-1")
        step = numbers.int16(name_end)  # counted from the step's own first byte
        if owner < 0:
            groups[-owner] = name
            record_end = name_end + 3 + raw[name_end + 2]
        elif owner == 0:
            raise damaged(path, f"parameter {_shown(name)} at byte {at} belongs to no group (id 0)")
        else:
            kind, n_dimensions = struct.unpack_from("bB", raw, name_end + 2)
            if kind not in _TYPE_BYTES or n_dimensions > _MAX_DIMENSIONS:
                raise damaged(
                    path,
                    f"parameter {_shown(name)} at byte {at} has data type {kind} and "
                    f"{n_dimensions} dimensions (the format has types -1, 1, 2, 4 and at most "
                    f"{_MAX_DIMENSIONS} dimensions)",
                )
            values = name_end + 4 + n_dimensions
            if values > end:
                raise past_end(at)
            count = math.prod(raw[name_end + 4 : values])
            description = values + count * _TYPE_BYTES[kind]
            if description >= end:
                raise past_end(at)
            found[owner, name] = _Parameter(kind, count, values)
            record_end = description + 1 + raw[description]
        if record_end > end:
            raise past_end(at)
        if step == 0:  # the other end-of-list marker: this record is the last one
            break
        following = name_end + step
        if not record_end <= following < end:
            raise damaged(
                path,
                f"the parameter record {_shown(name)} at bytes {at}..{record_end} points to the "
                f"next one at byte {following}, outside the rest of the parameter section "
                f"({record_end}..{end})",
            )
        at = following
    return {f"{groups[owner]}:{name}": p for (owner, name), p in found.items() if owner in groups}


def _value(numbers: _Numbers, parameter: _Parameter) -> float | None:
    """The first value of a numeric parameter, None if it holds none."""
    if parameter.count == 0 or parameter.kind == -1:
        return None
    if parameter.kind == 1:
        return numbers.raw[parameter.at]
    if parameter.kind == 2:
        return numbers.uint16(parameter.at)
    return numbers.float32(parameter.at)


def _check_data_size(
    path: Path, numbers: _Numbers, parameters: dict[str, _Parameter], end: int
) -> None:
    """The header's counts agree with the POINT and ANALOG parameters and the data fits the file."""
    points, samples, first, last = (numbers.uint16(at) for at in (2, 4, 6, 8))
    scale, data_block = numbers.float32(12), numbers.uint16(16)
    samples_per_frame, rate = numbers.uint16(18), numbers.float32(20)
    frames = last - first + 1
    if frames < 1:
        raise damaged(path, f"its header's last frame ({last}) comes before its first ({first})")
    if samples and (samples_per_frame == 0 or samples % samples_per_frame):
        raise damaged(
            path,
            f"its header announces {samples} analog values per frame, not a whole number of "
            f"channels at {samples_per_frame} samples per frame",
        )
    channels = samples // samples_per_frame if samples else 0
    # ezc3d sizes its reads from these parameters where they differ from the header, so a
    # disagreement means that one of the two copies is damaged.
    in_header = {
        "POINT:USED": points, "POINT:FRAMES": frames, "POINT:SCALE": scale, "POINT:RATE": rate,
        "POINT:DATA_START": data_block, "ANALOG:USED": channels,
    }  # fmt: skip
    if channels:
        in_header["ANALOG:RATE"] = rate * samples_per_frame
    for name, expected in in_header.items():
        if name not in parameters:
            if name == "ANALOG:USED" and not channels:
                continue  # a file without analog channels may have no ANALOG group at all
            raise damaged(path, f"its parameters lack {name}, which the C3D format requires")
        value = _value(numbers, parameters[name])
        if value is None:
            raise damaged(path, f"its header gives {expected:g} for {name}, the parameter nothing")
        if name == "POINT:FRAMES" and last == 0xFFFF and value > frames:
            frames = int(value)  # a capture longer than the header's 16-bit frame numbers count
        elif name == "POINT:SCALE":
            # Writers (ezc3d among them) put -1 in the header of float data and the calibrated
            # scale in POINT:SCALE: only the sign, floats or integers, must agree.
            if (value < 0.0) != (expected < 0.0):
                raise damaged(
                    path,
                    f"its header's scale factor {expected:g} (float data if negative) and its "
                    f"POINT:SCALE {value:g} disagree on the format of its data",
                )
        elif not math.isclose(value, expected, rel_tol=_FLOAT_RTOL):
            raise damaged(
                path, f"its header gives {expected:g} for {name}, the parameter {value:g}"
            )
    if not (rate > 0.0 and math.isfinite(rate)):
        raise damaged(path, f"its frame rate is {rate} Hz")
    data_start = (data_block - 1) * BLOCK_BYTES
    if data_start < end:
        raise damaged(
            path, f"its data starts at byte {data_start}, inside its parameters (up to byte {end})"
        )
    # A negative scale means float data, 4 bytes a value, else 16-bit integers; a point is x, y, z
    # and a residual.
    frame_bytes = (4 * points + samples) * (4 if scale < 0.0 else 2)
    present = (len(numbers.raw) - data_start) // frame_bytes if frame_bytes else frames
    if present < frames:
        raise damaged(
            path,
            f"truncated c3d file, its header announces {frames} frames but only {max(present, 0)} "
            "are present",
        )
