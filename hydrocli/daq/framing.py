"""Framing of the hydrocli DAQ protocol: frames, CRC and the frame decoder, over bytes
(re-exported by :mod:`hydrocli.daq.protocol`).

Frames (all integers little-endian)::

    v1  | A5 5A | type | seq u16 | len u16 |                | payload | crc16 u16 |
    v2  | A5 5B | type | seq u16 | len u16 | hcrc16 u16     | payload | crc16 u16 |

``crc16`` is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR;
check value 0x29B1 for ``b"123456789"``) over every byte after the sync pattern up to the end
of the payload; in v2 ``hcrc16`` is the same CRC over ``type, seq, len`` alone, so a corrupted
length is caught at the header.  Both sides also check the length against the message type
(:data:`LENGTHS`).  The version is negotiated at HELLO (always sent as a v1 frame).
"""

from __future__ import annotations

import binascii
import struct
from dataclasses import dataclass
from enum import IntEnum

__all__ = [
    "SYNC",
    "SYNC_V2",
    "VERSION",
    "VERSIONS",
    "MAX_PAYLOAD",
    "MAX_TEXT",
    "HEADER_SIZE",
    "HEADER_SIZE_V2",
    "OVERHEAD",
    "OVERHEAD_V2",
    "MsgType",
    "LENGTHS",
    "MAX_SETPOINTS",
    "crc16",
    "Frame",
    "FrameError",
    "encode_frame",
    "decode_frames",
    "Decoder",
]

SYNC = b"\xa5\x5a"  # a version-1 frame
SYNC_V2 = b"\xa5\x5b"  # a version-2 frame (with a header CRC)
VERSION = 2  # the highest protocol version this codec speaks
VERSIONS = (1, 2)
MAX_PAYLOAD = 512
MAX_TEXT = 128  # longest identity / fault text [bytes]
_HEADER = struct.Struct("<BHH")  # type, seq, len (after the two sync bytes)
HEADER_SIZE = len(SYNC) + _HEADER.size
HEADER_SIZE_V2 = HEADER_SIZE + 2  # + u16 header CRC
OVERHEAD = HEADER_SIZE + 2
OVERHEAD_V2 = HEADER_SIZE_V2 + 2


class MsgType(IntEnum):
    """Frame type byte of each message."""

    HELLO = 0x01
    IDENT = 0x02
    CONFIGURE = 0x10
    START = 0x11
    STOP = 0x12
    CONTROLLER = 0x13  # v2: download the device-run controller
    SETPOINTS = 0x14  # v2: force setpoints for ticks first.. (a profile, or streamed ahead)
    HEARTBEAT = 0x15  # v2: the host is alive (device-run supervision); no reply
    VALVE = 0x20
    SAMPLE = 0x30
    DSAMPLE = 0x31  # v2: one tick of the device-run loop
    FAULT = 0x40
    ACK = 0x7E
    NACK = 0x7F


#: Payload length bounds (min, max) per message type, for every version.  A frame whose
#: length field is outside its type's bounds is rejected at the header, before waiting for the
#: payload: a flipped length bit then costs one skipped byte, not a stalled receiver.
LENGTHS: dict[int, tuple[int, int]] = {
    MsgType.HELLO: (1, 1),
    MsgType.IDENT: (0, 17 + MAX_TEXT),  # minimum checked on decoding (a precise error)
    MsgType.CONFIGURE: (19, 19),
    MsgType.START: (0, 1),
    MsgType.STOP: (0, 0),
    MsgType.CONTROLLER: (25, MAX_PAYLOAD),
    MsgType.SETPOINTS: (4, 4 + 4 * 126),
    MsgType.HEARTBEAT: (0, 0),
    MsgType.VALVE: (8, 8),
    MsgType.SAMPLE: (20, 32),
    MsgType.DSAMPLE: (36, 48),
    MsgType.FAULT: (5, 5 + MAX_TEXT),
    MsgType.ACK: (3, 3),
    MsgType.NACK: (4, 4),
}
MAX_SETPOINTS = 126  # per SETPOINTS frame


# --------------------------------------------------------------------------- framing
def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (``binascii.crc_hqx`` with init 0xFFFF).

    Parameters
    ----------
    data : bytes
        The bytes covered.
    """
    return binascii.crc_hqx(data, 0xFFFF)


@dataclass(frozen=True)
class Frame:
    """One decoded, CRC-checked frame.

    Parameters
    ----------
    type : int
        Message type byte (:class:`MsgType`).
    seq : int
        Frame sequence number.
    payload : bytes
        The message payload.
    version : int, optional
        Frame version (1: ``A5 5A``, 2: ``A5 5B`` with a header CRC).
    """

    type: int
    seq: int
    payload: bytes
    version: int = 1


@dataclass(frozen=True)
class FrameError:
    """Something the decoder skipped.

    Parameters
    ----------
    kind : str
        ``crc``, ``header``, ``length`` or ``garbage``.
    skipped : int
        Bytes skipped.
    """

    kind: str
    skipped: int


def encode_frame(msg_type: int, seq: int, payload: bytes = b"", version: int = 1) -> bytes:
    """One frame on the wire: version 1 (``A5 5A``) or version 2 (``A5 5B``, header CRC).

    Parameters
    ----------
    msg_type : int
        Message type byte (:class:`MsgType`).
    seq : int
        Frame sequence number.
    payload : bytes, optional
        The message payload.
    version : int, optional
        Frame version, 1 or 2.

    Raises
    ------
    ValueError
        If the payload is longer than :data:`MAX_PAYLOAD`.
    """
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} B exceeds {MAX_PAYLOAD} B")
    head = _HEADER.pack(int(msg_type) & 0xFF, seq & 0xFFFF, len(payload))
    if version >= 2:
        body = head + struct.pack("<H", crc16(head)) + payload
        return SYNC_V2 + body + struct.pack("<H", crc16(body))
    body = head + payload
    return SYNC + body + struct.pack("<H", crc16(body))


def decode_frames(buf: bytes) -> tuple[list[Frame], bytes, list[FrameError]]:
    """Split a byte stream into frames (v1 and v2 frames may be mixed).

    Parameters
    ----------
    buf : bytes
        Bytes received so far (the previous call's remainder plus new bytes).

    Returns
    -------
    frames : list of Frame
        Complete frames with a valid CRC, in order.
    rest : bytes
        A trailing incomplete frame (feed it back with the next bytes).
    errors : list of FrameError
        What was skipped: bytes before a sync pattern (``garbage``), a v2 header whose CRC does
        not match (``header``), a length impossible for the message type (``length``) or a
        frame whose CRC does not match (``crc``).  After a bad header or frame the decoder
        skips one byte and resynchronises on the next sync pattern, even one inside it.
    """
    frames: list[Frame] = []
    errors: list[FrameError] = []
    i, n = 0, len(buf)
    while True:
        j = _find_sync(buf, i)
        if j < 0:
            keep = 1 if n > i and buf[-1] == SYNC[0] else 0  # a sync byte split across reads
            if n - keep > i:
                errors.append(FrameError("garbage", n - keep - i))
            return frames, buf[n - keep :], errors
        if j > i:
            errors.append(FrameError("garbage", j - i))
        version = 2 if buf[j + 1] == SYNC_V2[1] else 1
        head_size = HEADER_SIZE_V2 if version == 2 else HEADER_SIZE
        if n - j < head_size:
            return frames, buf[j:], errors
        msg_type, seq, length = _HEADER.unpack_from(buf, j + 2)
        bad = _bad_header(buf, j, version, msg_type, length)
        if bad:
            errors.append(FrameError(bad, 1))
            i = j + 1
            continue
        end = j + head_size + length + 2
        if end > n:
            return frames, buf[j:], errors
        body = buf[j + 2 : end - 2]
        (crc,) = struct.unpack_from("<H", buf, end - 2)
        if crc != crc16(body):
            errors.append(FrameError("crc", 1))
            i = j + 1
            continue
        frames.append(Frame(msg_type, seq, bytes(buf[j + head_size : end - 2]), version))
        i = end


def _find_sync(buf: bytes, i: int) -> int:
    """Index of the next ``A5 5A`` or ``A5 5B`` at or after ``i``, or -1 (a trailing ``A5`` is
    kept by the caller)."""
    while True:
        j = buf.find(SYNC[:1], i)
        if j < 0 or j + 1 >= len(buf):
            return -1
        if buf[j + 1] in (SYNC[1], SYNC_V2[1]):
            return j
        i = j + 1


def _bad_header(buf: bytes, j: int, version: int, msg_type: int, length: int) -> str:
    if version == 2:
        (hcrc,) = struct.unpack_from("<H", buf, j + HEADER_SIZE)
        if hcrc != crc16(buf[j + 2 : j + HEADER_SIZE]):
            return "header"
    lo, hi = LENGTHS.get(msg_type, (0, MAX_PAYLOAD))
    return "" if lo <= length <= hi else "length"


class Decoder:
    """Incremental wrapper around :func:`decode_frames` that keeps the remainder."""

    def __init__(self) -> None:
        self.rest = b""
        self.errors: dict[str, int] = {"crc": 0, "header": 0, "length": 0, "garbage": 0}

    def feed(self, data: bytes) -> tuple[list[Frame], list[FrameError]]:
        """Decode the frames completed by ``data`` (the rest is kept for the next call).

        Parameters
        ----------
        data : bytes
            Bytes just received.

        Returns
        -------
        frames : list of Frame
            Complete, CRC-checked frames, in order.
        errors : list of FrameError
            What was skipped (also counted in ``self.errors``).
        """
        frames, self.rest, errs = decode_frames(self.rest + data)
        for e in errs:
            self.errors[e.kind] += e.skipped if e.kind == "garbage" else 1
        return frames, errs
