"""Decode the two message types the analysis needs straight from CDR bytes (numpy, no ROS).

ROS 2 serializes with XCDR1 (encapsulation ``0x0001`` little endian, ``0x0000`` big endian):
a 4-byte encapsulation header, then the fields, each aligned to its size relative to the
first byte after the header.
"""

from __future__ import annotations

import dataclasses
import struct

import numpy as np

__all__ = ['CdrError', 'Dimension', 'DiagnosticStatus', 'decode_diagnostic_status',
           'decode_float64', 'decode_float64_multi_array', 'encode_diagnostic_status',
           'encode_float64', 'encode_float64_multi_array']


class CdrError(ValueError):
    """Bytes that are not a valid serialization of the expected type."""


@dataclasses.dataclass(frozen=True)
class Dimension:
    """``std_msgs/MultiArrayDimension``."""

    label: str
    size: int
    stride: int


@dataclasses.dataclass(frozen=True)
class DiagnosticStatus:
    """``diagnostic_msgs/msg/DiagnosticStatus``; ``values`` its key/value pairs in order."""

    level: int
    name: str
    message: str
    hardware_id: str
    values: tuple[tuple[str, str], ...]


def _endian(data: bytes | memoryview) -> str:
    if len(data) < 4:
        raise CdrError(f'{len(data)} bytes: too short for a CDR encapsulation header')
    kind = data[1]
    if data[0] != 0 or kind not in (0, 1):
        raise CdrError(f'unsupported CDR encapsulation {data[:2].hex()} (expected XCDR1)')
    return '<' if kind == 1 else '>'


def decode_float64(data: bytes | memoryview) -> float:
    """``std_msgs/msg/Float64`` -> its ``data``."""
    endian = _endian(data)
    if len(data) < 12:
        raise CdrError(f'{len(data)} bytes: too short for std_msgs/msg/Float64')
    return struct.unpack_from(endian + 'd', data, 4)[0]


def decode_float64_multi_array(data: bytes | memoryview
                               ) -> tuple[list[Dimension], int, np.ndarray]:
    """``std_msgs/msg/Float64MultiArray`` -> (``layout.dim``, ``layout.data_offset``, data).

    ``data`` is a read-only float64 view of the message bytes (native byte order).
    """
    endian = _endian(data)
    u32 = struct.Struct(endian + 'I')
    pos = 0  # relative to byte 4
    end = len(data) - 4

    def align(n: int) -> None:
        nonlocal pos
        pos += (-pos) % n

    def take_u32() -> int:
        nonlocal pos
        align(4)
        if pos + 4 > end:
            raise CdrError('Float64MultiArray truncated')
        (value,) = u32.unpack_from(data, 4 + pos)
        pos += 4
        return value

    try:
        dims = []
        for _ in range(take_u32()):
            n = take_u32()
            if n == 0 or pos + n > end:
                raise CdrError('Float64MultiArray: bad dimension label')
            label = bytes(data[4 + pos:4 + pos + n - 1]).decode('utf-8')
            pos += n
            dims.append(Dimension(label, take_u32(), take_u32()))
        data_offset = take_u32()
        count = take_u32()
        if count:
            align(8)
        if pos + 8 * count > end:
            raise CdrError(f'Float64MultiArray: {count} doubles announced, '
                           f'{max(0, end - pos) // 8} present')
        values = np.frombuffer(data, dtype=np.dtype(endian + 'f8'), count=count,
                               offset=4 + pos)
    except UnicodeDecodeError as exc:
        raise CdrError(f'Float64MultiArray: label is not UTF-8 ({exc})') from None
    if endian == '>':
        values = values.astype(np.float64)
    return dims, data_offset, values


def encode_float64(value: float) -> bytes:
    """``std_msgs/msg/Float64`` as little-endian XCDR1 (as rclpy serializes it)."""
    return b'\x00\x01\x00\x00' + struct.pack('<d', value)


def encode_float64_multi_array(dims: list[Dimension], values: np.ndarray,
                               data_offset: int = 0) -> bytes:
    """``std_msgs/msg/Float64MultiArray`` as little-endian XCDR1 (padding bytes zero)."""
    out = bytearray(b'\x00\x01\x00\x00')

    def align(n: int) -> None:
        out.extend(b'\x00' * ((-(len(out) - 4)) % n))

    def u32(value: int) -> None:
        align(4)
        out.extend(struct.pack('<I', value))

    u32(len(dims))
    for dim in dims:
        label = dim.label.encode('utf-8') + b'\x00'
        u32(len(label))
        out.extend(label)
        u32(dim.size)
        u32(dim.stride)
    u32(data_offset)
    flat = np.ascontiguousarray(values, dtype='<f8').ravel()
    u32(len(flat))
    if len(flat):
        align(8)
        out.extend(flat.tobytes())
    return bytes(out)


#: Longest string and key/value list ``decode_diagnostic_status`` accepts (a recording is
#: input: a corrupt length must not make it allocate gigabytes).
MAX_STATUS_STRING = 1 << 20
MAX_STATUS_VALUES = 4096


def decode_diagnostic_status(data: bytes | memoryview) -> DiagnosticStatus:
    """``diagnostic_msgs/msg/DiagnosticStatus`` -> its fields (``CdrError`` if the bytes are
    not one: truncated, a string without its terminating NUL or not UTF-8, lengths beyond
    ``MAX_STATUS_STRING`` / ``MAX_STATUS_VALUES``).
    """
    endian = _endian(data)
    u32 = struct.Struct(endian + 'I')
    end = len(data) - 4
    pos = 0  # relative to byte 4

    def take_u32() -> int:
        nonlocal pos
        pos += (-pos) % 4
        if pos + 4 > end:
            raise CdrError('DiagnosticStatus truncated')
        (value,) = u32.unpack_from(data, 4 + pos)
        pos += 4
        return value

    def take_string() -> str:
        nonlocal pos
        n = take_u32()
        if n == 0 or n > MAX_STATUS_STRING or pos + n > end or data[4 + pos + n - 1] != 0:
            raise CdrError('DiagnosticStatus: bad string')
        try:
            text = bytes(data[4 + pos:4 + pos + n - 1]).decode('utf-8')
        except UnicodeDecodeError as exc:
            raise CdrError(f'DiagnosticStatus: a string is not UTF-8 ({exc})') from None
        pos += n
        return text

    if end < 1:
        raise CdrError('DiagnosticStatus truncated')
    level = data[4]
    pos = 1
    name, message, hardware_id = take_string(), take_string(), take_string()
    count = take_u32()
    if count > MAX_STATUS_VALUES:
        raise CdrError(f'DiagnosticStatus: {count} key/values, more than {MAX_STATUS_VALUES}')
    values = tuple((take_string(), take_string()) for _ in range(count))
    return DiagnosticStatus(level, name, message, hardware_id, values)


def encode_diagnostic_status(status: DiagnosticStatus) -> bytes:
    """``diagnostic_msgs/msg/DiagnosticStatus`` as little-endian XCDR1 (padding bytes zero)."""
    out = bytearray(b'\x00\x01\x00\x00')
    out.append(status.level)

    def u32(value: int) -> None:
        out.extend(b'\x00' * ((-(len(out) - 4)) % 4))
        out.extend(struct.pack('<I', value))

    def string(text: str) -> None:
        raw = text.encode('utf-8') + b'\x00'
        u32(len(raw))
        out.extend(raw)

    for text in (status.name, status.message, status.hardware_id):
        string(text)
    u32(len(status.values))
    for key, value in status.values:
        string(key)
        string(value)
    return bytes(out)
