"""The hydrocli DAQ protocol: framing and messages as pure functions over bytes.

This is the *codec* layer of the bench driver (transport / codec / driver, like PyMeasure):
nothing here touches a port or a clock, so every function can be tested on its own and the
same code serves the host driver (:mod:`hydrocli.daq.serial_target`) and the device emulator
(:mod:`hydrocli.daq.emulator`).  The wire format is specified in ``docs/daq-protocol.md``.

Frame (all integers little-endian)::

    +------+------+------+---------+---------+-----------------+-----------+
    | 0xA5 | 0x5A | type | seq u16 | len u16 | payload (len B) | crc16 u16 |
    +------+------+------+---------+---------+-----------------+-----------+

``crc16`` is CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF, no reflection, no final XOR;
check value 0x29B1 for ``b"123456789"``) over ``type`` .. end of payload.
"""

from __future__ import annotations

import binascii
import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import ClassVar

__all__ = [
    "MsgType",
    "Channel",
    "FaultCode",
    "NackReason",
    "crc16",
    "Frame",
    "FrameError",
    "encode_frame",
    "decode_frames",
    "Decoder",
    "Hello",
    "Ident",
    "Configure",
    "Start",
    "Stop",
    "Valve",
    "Sample",
    "Fault",
    "Ack",
    "Nack",
    "channel_mask",
    "mask_channels",
    "encode_payload",
    "encode",
    "decode",
]

SYNC = b"\xa5\x5a"
VERSION = 1
MAX_PAYLOAD = 512
_HEADER = struct.Struct("<BHH")  # type, seq, len (after the two sync bytes)
HEADER_SIZE = len(SYNC) + _HEADER.size
OVERHEAD = HEADER_SIZE + 2


class MsgType(IntEnum):
    """Frame type byte of each message."""

    HELLO = 0x01
    IDENT = 0x02
    CONFIGURE = 0x10
    START = 0x11
    STOP = 0x12
    VALVE = 0x20
    SAMPLE = 0x30
    FAULT = 0x40
    ACK = 0x7E
    NACK = 0x7F


class Channel(IntEnum):
    """Bit numbers of the channel mask, in the order values appear in a SAMPLE."""

    FORCE = 0  # load-cell force [N]
    P1 = 1  # chamber 1 pressure [Pa]
    P2 = 2  # chamber 2 pressure [Pa]
    PS = 3  # supply pressure [Pa]


ALL_CHANNELS = (Channel.FORCE, Channel.P1, Channel.P2, Channel.PS)


class FaultCode(IntEnum):
    """Why the device reports a FAULT (it then forces the valve to 0 V)."""

    WATCHDOG = 1  # no VALVE command within the watchdog period: valve forced to 0 V
    FORCE_LIMIT = 2  # |force| above the configured limit
    PRESSURE_LIMIT = 3  # a pressure above the configured limit
    SENSOR = 4  # a sensor reads out of its range or is broken
    OVERRUN = 5  # the device could not keep its sample rate
    INTERNAL = 6


class NackReason(IntEnum):
    """Why the device refused a command."""

    BAD_VERSION = 1
    BAD_CONFIG = 2
    NOT_CONFIGURED = 3
    BAD_STATE = 4
    UNKNOWN_TYPE = 5
    BAD_PAYLOAD = 6


# --------------------------------------------------------------------------- framing
def crc16(data: bytes) -> int:
    """CRC-16/CCITT-FALSE of ``data`` (``binascii.crc_hqx`` with init 0xFFFF).

    Parameters
    ----------
    data : bytes
        The bytes covered.

    Returns
    -------
    int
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
    """

    type: int
    seq: int
    payload: bytes


@dataclass(frozen=True)
class FrameError:
    """Something the decoder skipped: ``kind`` is ``crc``, ``length`` or ``garbage``.

    Parameters
    ----------
    kind : str
        ``crc``, ``length`` or ``garbage``.
    skipped : int
        Bytes skipped.
    """

    kind: str
    skipped: int


def encode_frame(msg_type: int, seq: int, payload: bytes = b"") -> bytes:
    """One frame on the wire.

    Parameters
    ----------
    msg_type : int
        Message type byte (:class:`MsgType`).
    seq : int
        Frame sequence number.
    payload : bytes, optional
        The message payload.

    Returns
    -------
    bytes

    Raises
    ------
    ValueError
        If the payload is longer than :data:`MAX_PAYLOAD`.
    """
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} B exceeds {MAX_PAYLOAD} B")
    body = _HEADER.pack(int(msg_type) & 0xFF, seq & 0xFFFF, len(payload)) + payload
    return SYNC + body + struct.pack("<H", crc16(body))


def decode_frames(buf: bytes) -> tuple[list[Frame], bytes, list[FrameError]]:
    """Split a byte stream into frames.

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
        What was skipped: bytes before a sync pattern (``garbage``), a frame whose CRC did not
        match (``crc``) or whose length field is impossible (``length``).  After a bad frame the
        decoder resynchronises on the next sync pattern *inside* it, so one corrupted byte
        loses at most that frame.
    """
    frames: list[Frame] = []
    errors: list[FrameError] = []
    i, n = 0, len(buf)
    while True:
        j = buf.find(SYNC, i)
        if j < 0:
            keep = 1 if n > i and buf[-1] == SYNC[0] else 0  # a sync byte split across reads
            if n - keep > i:
                errors.append(FrameError("garbage", n - keep - i))
            return frames, buf[n - keep :], errors
        if j > i:
            errors.append(FrameError("garbage", j - i))
        if n - j < HEADER_SIZE:
            return frames, buf[j:], errors
        msg_type, seq, length = _HEADER.unpack_from(buf, j + len(SYNC))
        if length > MAX_PAYLOAD:
            errors.append(FrameError("length", 1))
            i = j + 1
            continue
        end = j + HEADER_SIZE + length + 2
        if end > n:
            return frames, buf[j:], errors
        body = buf[j + len(SYNC) : end - 2]
        (crc,) = struct.unpack_from("<H", buf, end - 2)
        if crc != crc16(body):
            errors.append(FrameError("crc", 1))
            i = j + 1
            continue
        frames.append(Frame(msg_type, seq, bytes(body[_HEADER.size :])))
        i = end


class Decoder:
    """Incremental wrapper around :func:`decode_frames` that keeps the remainder."""

    def __init__(self) -> None:
        self.rest = b""
        self.errors: dict[str, int] = {"crc": 0, "length": 0, "garbage": 0}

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


# --------------------------------------------------------------------------- messages
@dataclass(frozen=True)
class Hello:
    """HELLO: the host opens the session.

    Parameters
    ----------
    version : int, optional
        Protocol version the host speaks.
    """

    version: int = VERSION
    TYPE: ClassVar[MsgType] = MsgType.HELLO


@dataclass(frozen=True)
class Ident:
    """IDENT: the device's answer to HELLO.

    Parameters
    ----------
    version : int
        Protocol version the device speaks.
    max_rate : float
        Highest sample rate the device supports [Hz].
    identity : str
        Free text: vendor, model, serial number, firmware.
    """

    version: int
    max_rate: float  # highest sample rate the device supports [Hz]
    identity: str  # free text: vendor, model, serial number, firmware
    TYPE: ClassVar[MsgType] = MsgType.IDENT


@dataclass(frozen=True)
class Configure:
    """CONFIGURE: the run's sample rate, channels and device-side limits.

    Parameters
    ----------
    rate : float
        Sample rate [Hz].
    channels : tuple of int, optional
        Channels to stream (:class:`Channel`).
    force_limit : float, optional
        Device interlock on |force| [N].
    pressure_limit : float, optional
        Device interlock on any pressure [Pa].
    valve_limit : float, optional
        The device clamps valve commands to +/- this [V].
    watchdog : float, optional
        Valve to 0 V when no command arrives for this long [s].
    """

    rate: float  # sample rate [Hz]
    channels: tuple[int, ...] = tuple(ALL_CHANNELS)
    force_limit: float = 1.1e4  # [N]
    pressure_limit: float = 2.0e7  # [Pa]
    valve_limit: float = 10.0  # [V], the device clamps commands to +/- this
    watchdog: float = 0.05  # [s]
    TYPE: ClassVar[MsgType] = MsgType.CONFIGURE


@dataclass(frozen=True)
class Start:
    """START: begin streaming samples."""

    TYPE: ClassVar[MsgType] = MsgType.START


@dataclass(frozen=True)
class Stop:
    """STOP: stop streaming; the valve goes to 0 V."""

    TYPE: ClassVar[MsgType] = MsgType.STOP


@dataclass(frozen=True)
class Valve:
    """VALVE: the command for the next interval.

    Parameters
    ----------
    ref_seq : int
        ``sample_seq`` of the SAMPLE this command answers (for latency and overruns).
    volts : float
        Valve command [V].
    """

    ref_seq: int  # sample_seq of the SAMPLE this command answers (for latency/overruns)
    volts: float
    TYPE: ClassVar[MsgType] = MsgType.VALVE


@dataclass(frozen=True)
class Sample:
    """SAMPLE: one device-timed sample.

    Parameters
    ----------
    sample_seq : int
        Device sample counter (u32), 0 at START.
    timestamp : float
        Device clock since START [s] (sent as u32 microseconds).
    cmd_seq : int
        ``ref_seq`` of the VALVE command applied during the last interval (-1 = none).
    valve : float
        Valve command applied [V].
    values : tuple of float, optional
        The configured channels, in :class:`Channel` order (force [N], pressures [Pa]).
    """

    sample_seq: int  # device sample counter (u32), 0 at START
    timestamp: float  # device clock since START [s] (sent as u32 microseconds)
    cmd_seq: int  # ref_seq of the VALVE command applied during the last interval (-1 = none)
    valve: float  # valve command applied [V]
    values: tuple[float, ...] = field(default=())  # configured channels, in Channel order
    TYPE: ClassVar[MsgType] = MsgType.SAMPLE


@dataclass(frozen=True)
class Fault:
    """FAULT: the device stopped on a fault (valve forced to 0 V).

    Parameters
    ----------
    code : int
        :class:`FaultCode`.
    value : float, optional
        The offending value (SI), when there is one.
    text : str, optional
        Free-text detail.
    """

    code: int
    value: float = 0.0
    text: str = ""
    TYPE: ClassVar[MsgType] = MsgType.FAULT


@dataclass(frozen=True)
class Ack:
    """ACK: a command was accepted.

    Parameters
    ----------
    ref_seq : int
        Frame seq of the acknowledged command.
    ref_type : int
        Its message type.
    """

    ref_seq: int  # frame seq of the acknowledged command
    ref_type: int
    TYPE: ClassVar[MsgType] = MsgType.ACK


@dataclass(frozen=True)
class Nack:
    """NACK: a command was refused.

    Parameters
    ----------
    ref_seq : int
        Frame seq of the refused command.
    ref_type : int
        Its message type.
    reason : int
        :class:`NackReason`.
    """

    ref_seq: int
    ref_type: int
    reason: int
    TYPE: ClassVar[MsgType] = MsgType.NACK


Message = Hello | Ident | Configure | Start | Stop | Valve | Sample | Fault | Ack | Nack

_IDENT = struct.Struct("<Bf")
_CONF = struct.Struct("<fBfffH")
_VALVE = struct.Struct("<If")
_FAULT = struct.Struct("<Bf")
_ACK = struct.Struct("<HB")
_NACK = struct.Struct("<HBB")
_NO_CMD = 0xFFFFFFFF


def channel_mask(channels: tuple[int, ...]) -> int:
    """Bit mask of ``channels`` (bit ``c`` set for channel ``c``).

    Parameters
    ----------
    channels : tuple of int
        :class:`Channel` numbers.

    Returns
    -------
    int
    """
    mask = 0
    for c in channels:
        mask |= 1 << int(c)
    return mask


def mask_channels(mask: int) -> tuple[int, ...]:
    """Channels of a bit mask, in increasing order.

    Parameters
    ----------
    mask : int
        Channel bit mask.

    Returns
    -------
    tuple of int
    """
    return tuple(c for c in ALL_CHANNELS if mask >> int(c) & 1)


def encode_payload(msg: Message) -> bytes:
    """The payload bytes of one message (its frame type is ``msg.TYPE``).

    Parameters
    ----------
    msg : Message
        One of the message dataclasses (:class:`Hello`, :class:`Configure`, :class:`Valve`, ...).

    Returns
    -------
    bytes
    """
    match msg:
        case Hello():
            return bytes([msg.version])
        case Ident():
            return _IDENT.pack(msg.version, msg.max_rate) + msg.identity.encode("utf-8")
        case Configure():
            return _CONF.pack(
                msg.rate,
                channel_mask(msg.channels),
                msg.force_limit,
                msg.pressure_limit,
                msg.valve_limit,
                round(msg.watchdog * 1e3),
            )
        case Start() | Stop():
            return b""
        case Valve():
            return _VALVE.pack(msg.ref_seq & 0xFFFFFFFF, msg.volts)
        case Sample():
            cmd = _NO_CMD if msg.cmd_seq < 0 else msg.cmd_seq & 0xFFFFFFFF
            head = struct.pack(
                "<IIIf",
                msg.sample_seq & 0xFFFFFFFF,
                round(msg.timestamp * 1e6) & 0xFFFFFFFF,
                cmd,
                msg.valve,
            )
            return head + struct.pack(f"<{len(msg.values)}f", *msg.values)
        case Fault():
            return _FAULT.pack(msg.code, msg.value) + msg.text.encode("utf-8")
        case Ack():
            return _ACK.pack(msg.ref_seq, msg.ref_type)
        case Nack():
            return _NACK.pack(msg.ref_seq, msg.ref_type, msg.reason)
    raise TypeError(f"not a protocol message: {msg!r}")


def encode(msg: Message, seq: int) -> bytes:
    """The complete frame for ``msg`` with frame sequence number ``seq``.

    Parameters
    ----------
    msg : Message
        One of the message dataclasses (:class:`Hello`, :class:`Configure`, :class:`Valve`, ...).
    seq : int
        Frame sequence number.

    Returns
    -------
    bytes
    """
    return encode_frame(msg.TYPE, seq, encode_payload(msg))


def decode(frame: Frame) -> Message:
    """The message in a (CRC-checked) frame.

    Parameters
    ----------
    frame : Frame
        A frame from :func:`decode_frames`.

    Returns
    -------
    Message

    Raises
    ------
    ValueError
        If the type is unknown or the payload does not have the right size.
    """
    p = frame.payload
    try:
        t = MsgType(frame.type)
    except ValueError:
        raise ValueError(f"unknown message type 0x{frame.type:02x}") from None
    try:
        return _DECODERS[t](p)
    except struct.error as exc:
        raise ValueError(f"bad {t.name} payload ({len(p)} B): {exc}") from None


def _sample(p: bytes) -> Sample:
    seq, ts, cmd, valve = struct.unpack_from("<IIIf", p)
    rest = p[16:]
    if len(rest) % 4:
        raise struct.error("channel values are not a whole number of float32")
    values = struct.unpack(f"<{len(rest) // 4}f", rest)
    return Sample(seq, ts * 1e-6, -1 if cmd == _NO_CMD else cmd, valve, values)


def _configure(p: bytes) -> Configure:
    rate, mask, fl, pl, vl, wd = _CONF.unpack(p)
    return Configure(rate, mask_channels(mask), fl, pl, vl, wd * 1e-3)


def _exact(p: bytes, n: int) -> bytes:
    if len(p) != n:
        raise struct.error(f"expected {n} B")
    return p


def _text(p: bytes) -> str:
    return p.decode("utf-8", "replace")


def _ident(p: bytes) -> Ident:
    version, max_rate = _IDENT.unpack_from(p)
    return Ident(version, max_rate, _text(p[_IDENT.size :]))


def _fault(p: bytes) -> Fault:
    code, value = _FAULT.unpack_from(p)
    return Fault(code, value, _text(p[_FAULT.size :]))


_DECODERS: dict[MsgType, Callable[[bytes], Message]] = {
    MsgType.HELLO: lambda p: Hello(_exact(p, 1)[0]),
    MsgType.IDENT: _ident,
    MsgType.CONFIGURE: _configure,
    MsgType.START: lambda p: (_exact(p, 0), Start())[1],
    MsgType.STOP: lambda p: (_exact(p, 0), Stop())[1],
    MsgType.VALVE: lambda p: Valve(*_VALVE.unpack(p)),
    MsgType.SAMPLE: _sample,
    MsgType.FAULT: _fault,
    MsgType.ACK: lambda p: Ack(*_ACK.unpack(p)),
    MsgType.NACK: lambda p: Nack(*_NACK.unpack(p)),
}
