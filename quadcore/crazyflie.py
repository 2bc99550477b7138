"""What a Crazyflie holds of an exported show: its trajectory memory and its radio address.

Checked against the Crazyflie firmware (bitcraze/crazyflie-firmware, 2026-08: ``pptraj.h``,
``pptraj_compressed.c``, ``crtp_commander_high_level.c``) and cflib 0.1.34
(``cflib/crazyflie/mem/trajectory_memory.py``, ``cflib/crtp/radiodriver.py``):

- The high-level commander keeps every uploaded trajectory in **4,096 bytes** of memory
  (``TRAJECTORY_MEMORY_SIZE``).
- **poly4d**: per piece 4 × 8 float32 coefficients (x, y, z, yaw, ascending powers of the time in
  the piece) and a float32 duration: 132 bytes (cflib's ``Poly4D.pack``), so 31 pieces.
- **compressed** (the format Skybrush uploads): a start point of four int16 (x, y, z in mm, yaw in
  1/10°), then per piece a header byte (2 bits per axis, x lowest: 0 constant, 1 linear, 2 cubic,
  3 degree-7 Bézier), the duration as uint16 ms and, per axis, the Bézier control points after
  the first (the first is where the piece before ended) as int16 mm; a header with duration 0
  ends the list (3 bytes, as Skybrush's ``encode_trajectory`` appends). cflib's
  ``CompressedStart``/``CompressedSegment`` truncate metres to mm with ``int()``; so do we.

Radio: a URI ``radio://<dongle>/<channel>/2M/<address>``, the address 10 hex digits (5 bytes:
cflib pads it to 10 and unhexlifies it, so an 11th digit is refused). Each drone has its own
address (two drones on one channel with one address both answer); at most ``per_radio`` drones
share a dongle, each dongle on its own channel, 2 MHz apart (the 2 Mbit/s rate's width).
"""

from __future__ import annotations

import struct

import numpy as np

MEMORY = 4096  # bytes of trajectory memory (TRAJECTORY_MEMORY_SIZE)
POLY4D_PIECE = 132  # 33 float32
POLY4D_MAX = MEMORY // POLY4D_PIECE  # 31
COMPRESSED_START = 8  # four int16
COMPRESSED_END = 3  # a header byte and a zero duration
COMPRESSED_PIECE = 3 + 3 * 7 * 2  # header, duration, 7 control points on x, y and z (yaw constant: none)
COMPRESSED_MAX = (MEMORY - COMPRESSED_START - COMPRESSED_END) // COMPRESSED_PIECE  # 90, every axis moving in every piece
MAX_PIECE_MS = 65535  # a compressed piece's uint16 duration
COORD_LIMIT = 32.767  # m: an int16 of mm

ADDRESS_BASE = 0xE7E7E7E700  # drone j (0-based) gets ADDRESS_BASE + j + 1: E7E7E7E701, …, E7E7E7E7FF, E7E7E7E800, …
FIRST_CHANNEL = 80  # the Crazyflie's default channel, the first dongle's
CHANNEL_STEP = 2  # MHz between dongles' channels at 2 Mbit/s
CHANNELS = 126  # 0 … 125


def uri(j: int, per_radio: int = 15) -> str:
    """Drone j's (0-based) radio URI: dongle j // per_radio, that dongle's channel, its own address."""
    radio = j // per_radio
    spread = CHANNELS // CHANNEL_STEP  # 63 channels 2 MHz apart; past them dongles share channels (addresses stay unique)
    channel = (FIRST_CHANNEL + CHANNEL_STEP * (radio % spread)) % (spread * CHANNEL_STEP)
    return f"radio://{radio}/{channel}/2M/{ADDRESS_BASE + j + 1:010X}"


def poly4d_bytes(pieces: int) -> int:
    return POLY4D_PIECE * pieces


def pack_poly4d(durations: np.ndarray, coeffs: np.ndarray) -> bytes:
    """The poly4d pieces as cflib uploads them: (m,) s and (m, 3, 8) ascending powers (yaw 0)."""
    out = bytearray()
    for T, c in zip(durations, coeffs, strict=True):
        for axis in range(3):
            out += struct.pack("<8f", *c[axis])
        out += struct.pack("<8f", *([0.0] * 8)) + struct.pack("<f", float(T))
    return bytes(out)


def _mm(v: np.ndarray) -> np.ndarray:
    """Metres to int16 mm as cflib and Skybrush write them (``int()``: toward zero)."""
    return np.trunc(np.asarray(v) * 1000.0).astype(np.int64)


def _moving(piece_mm: np.ndarray) -> list[int]:
    """The axes of a piece's (8, 3) mm control points that are not one value (the others: type 0, no bytes)."""
    return [axis for axis in range(3) if np.any(piece_mm[:, axis] != piece_mm[0, axis])]


def cflib_args(start: np.ndarray, durations_ms: np.ndarray, points: np.ndarray) -> dict[str, object]:
    """cflib's ``CompressedStart(x, y, z, yaw)`` and per piece ``CompressedSegment(duration, x, y, z, yaw)``
    arguments (m, s; a constant axis: []) for the pieces of ``compressed``, which they pack to
    without its 3-byte end. Durations as ms / 1000 (cflib truncates T · 1000; the ms are chosen to survive it)."""
    segments: list[list[object]] = []
    for d, p, q in zip(durations_ms.tolist(), points, _mm(points), strict=True):
        moving = _moving(q)
        segments.append([d / 1000, *(p[1:, a].tolist() if a in moving else [] for a in range(3)), []])
    return {"start": [*np.asarray(start).tolist(), 0.0], "segments": segments}


def compressed(start: np.ndarray, durations_ms: np.ndarray, points: np.ndarray) -> bytes:
    """The compressed trajectory: ``start`` (3,) m, per piece its duration (ms, whole) and its 8
    degree-7 Bézier control points (m, 8, 3) m, the first equal to the piece before's last. An axis
    whose 8 points are one millimetre value is stored constant (no bytes), as Skybrush does."""
    if np.abs(points).max(initial=0.0) >= COORD_LIMIT or np.abs(start).max() >= COORD_LIMIT:
        raise ValueError(f"the compressed format holds coordinates within ±{COORD_LIMIT} m")
    out = bytearray(struct.pack("<4h", *_mm(start), 0))
    mm = _mm(points)  # (m, 8, 3)
    for d, piece in zip(durations_ms, mm, strict=True):
        if not 0 < int(d) <= MAX_PIECE_MS:
            raise ValueError(f"a compressed piece lasts 1 … {MAX_PIECE_MS} ms, got {d}")
        header, body = 0, bytearray()
        for axis in _moving(piece):
            header |= 3 << (2 * axis)
            body += struct.pack("<7h", *piece[1:, axis])
        out += struct.pack("<BH", header, int(d)) + body
    out += b"\x00\x00\x00"
    return bytes(out)


__all__ = ["MEMORY", "POLY4D_MAX", "COMPRESSED_MAX", "uri", "poly4d_bytes", "pack_poly4d", "compressed", "cflib_args"]
