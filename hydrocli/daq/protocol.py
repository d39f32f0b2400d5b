"""The hydrocli DAQ protocol: framing and messages as pure functions over bytes.

This is the *codec* layer of the bench driver (transport / codec / driver, like PyMeasure):
nothing here touches a port or a clock, so every function can be tested on its own and the
same code serves the host driver (:mod:`hydrocli.daq.serial_target`) and the device emulator
(:mod:`hydrocli.daq.emulator`).  The wire format is specified in ``docs/daq-protocol.md``.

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
from collections.abc import Callable
from dataclasses import dataclass, field
from enum import IntEnum
from typing import ClassVar

# the wire's limits, which a manifest is validated against without this codec
from hydrocli.daq.limits import WATCHDOG_RANGE_MS, watchdog_ms

__all__ = [
    "MsgType",
    "Channel",
    "FaultCode",
    "NackReason",
    "Capability",
    "StartMode",
    "ControllerKind",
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
    "PidGains",
    "BppidWeights",
    "Setpoints",
    "Heartbeat",
    "Valve",
    "Sample",
    "DSample",
    "Fault",
    "Ack",
    "Nack",
    "channel_mask",
    "mask_channels",
    "WATCHDOG_RANGE_MS",
    "watchdog_ms",
    "encode_payload",
    "encode",
    "decode",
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
NO_SEQ = 0xFFFFFFFF  # "no command" in SAMPLE.cmd_seq; VALVE.ref_seq of an unsolicited VALVE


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


class Channel(IntEnum):
    """Bit numbers of the channel mask, in the order values appear in a SAMPLE."""

    FORCE = 0  # load-cell force [N]
    P1 = 1  # chamber 1 pressure [Pa]
    P2 = 2  # chamber 2 pressure [Pa]
    PS = 3  # supply pressure [Pa]


ALL_CHANNELS = (Channel.FORCE, Channel.P1, Channel.P2, Channel.PS)


class FaultCode(IntEnum):
    """Why the device reports a FAULT (it then latches the valve at 0 V)."""

    WATCHDOG = 1  # no host frame within the watchdog period: valve forced to 0 V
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


class Capability(IntEnum):
    """Bit numbers of the v2 IDENT capability word."""

    DEVICE_PID = 0  # runs a downloaded PID
    DEVICE_BPPID = 1  # runs a downloaded BP-PID with frozen weights
    PROFILE = 2  # plays a downloaded setpoint table


class StartMode(IntEnum):
    """Payload byte of a v2 START: who closes the loop."""

    HOST_RUN = 0  # the host answers every SAMPLE with a VALVE (v1 behaviour)
    DEVICE_RUN = 1  # v2: the device runs the downloaded controller on its setpoint table


class ControllerKind(IntEnum):
    """First byte of a CONTROLLER payload."""

    PID = 1
    BPPID = 2  # frozen weights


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


# --------------------------------------------------------------------------- messages
@dataclass(frozen=True)
class Hello:
    """HELLO: the host opens the session.

    Parameters
    ----------
    version : int, optional
        The highest protocol version the host speaks.
    """

    version: int = VERSION  # the highest version the host speaks
    TYPE: ClassVar[MsgType] = MsgType.HELLO


@dataclass(frozen=True)
class Ident:
    """IDENT: the device's answer to HELLO.

    Parameters
    ----------
    version : int
        The protocol version the device will speak (<= the HELLO's).
    max_rate : float
        Highest sample rate the device supports [Hz].
    identity : str
        Free text: vendor, model, serial number, firmware.
    capabilities : int, optional
        v2: :class:`Capability` bits.
    buffer : int, optional
        v2: samples the device's FIFO holds while the host does not read.
    profile_capacity : int, optional
        v2: setpoints the device's table holds.
    """

    version: int  # the version the device will speak (<= the HELLO's)
    max_rate: float  # highest sample rate the device supports [Hz]
    identity: str  # free text: vendor, model, serial number, firmware
    capabilities: int = 0  # v2: Capability bits
    buffer: int = 0  # v2: samples the device buffers while the host does not read
    profile_capacity: int = 0  # v2: setpoints the device's table holds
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
        Valve to 0 V when no command (host-run) or no host frame (device-run) arrives for
        this long [s]; whole milliseconds 1 .. 65535 on the wire.
    """

    rate: float  # sample rate [Hz]
    channels: tuple[int, ...] = tuple(ALL_CHANNELS)
    force_limit: float = 1.1e4  # [N]
    pressure_limit: float = 2.0e7  # [Pa]
    valve_limit: float = 10.0  # [V], the device clamps commands to +/- this
    watchdog: float = 0.05  # [s], whole milliseconds 1 .. 65535 on the wire
    TYPE: ClassVar[MsgType] = MsgType.CONFIGURE


@dataclass(frozen=True)
class Start:
    """START: begin streaming (a new run from tick 0).

    Parameters
    ----------
    mode : int, optional
        :class:`StartMode`; host-run is sent as an empty payload, as in v1.
    """

    mode: int = StartMode.HOST_RUN  # v2; sent as an empty payload when host-run (as in v1)
    TYPE: ClassVar[MsgType] = MsgType.START


@dataclass(frozen=True)
class Stop:
    """STOP: stop streaming; the valve goes to 0 V."""

    TYPE: ClassVar[MsgType] = MsgType.STOP


@dataclass(frozen=True)
class PidGains:
    """CONTROLLER (v2): the device-run PID (:class:`hydrocli.control.pid.PID`, in sensor volts).

    Parameters
    ----------
    kp, ki, kd : float
        Per-sample gains of the incremental form.
    output_limit : float
        Output clamp [V].
    alpha : float
        Derivative filter pole ``T_f / (T_f + T_s)`` (0 = none).
    sensor_gain : float
        K_fF [V/N]: setpoints and force are converted to sensor volts.
    delay : int, optional
        Computation delay [ticks], 0 or 1: with 1 the output computed at tick k is applied at
        tick k + 1 (sent as the options byte, bit 0; omitted when 0).
    """

    kp: float
    ki: float
    kd: float
    output_limit: float
    alpha: float  # derivative filter pole a = T_f / (T_f + T_s), 0 = none
    sensor_gain: float  # K_fF [V/N]: setpoints and force are converted to sensor volts
    delay: int = 0  # computation delay [ticks], 0 or 1 (options byte, bit 0)
    TYPE: ClassVar[MsgType] = MsgType.CONTROLLER


@dataclass(frozen=True)
class BppidWeights:
    """CONTROLLER (v2): the device-run BP-PID with frozen weights (learning off).

    Parameters
    ----------
    hidden : int
        Hidden neurons H (1 .. :data:`MAX_HIDDEN`).
    lo, span : tuple of float
        Gain ranges (kp, ki, kd): ``K = lo + span * o``.
    output_limit : float
        Output clamp [V].
    alpha : float
        Derivative filter pole.
    signal_scale : float
        Sensor full scale S [V] the network inputs are divided by.
    sensor_gain : float
        K_fF [V/N].
    W1, b1, W2, b2 : tuple of float
        Weights, row-major: H x 4, H, 3 x H, 3.
    delay : int, optional
        Computation delay [ticks], 0 or 1 (as :class:`PidGains`).
    """

    hidden: int
    lo: tuple[float, float, float]  # gain range lower ends (kp, ki, kd)
    span: tuple[float, float, float]  # gain range widths
    output_limit: float
    alpha: float
    signal_scale: float
    sensor_gain: float
    W1: tuple[float, ...]  # hidden x 4, row-major
    b1: tuple[float, ...]  # hidden
    W2: tuple[float, ...]  # 3 x hidden, row-major
    b2: tuple[float, ...]  # 3
    delay: int = 0  # computation delay [ticks], 0 or 1 (options byte, bit 0)
    TYPE: ClassVar[MsgType] = MsgType.CONTROLLER


@dataclass(frozen=True)
class Setpoints:
    """SETPOINTS (v2): force setpoints for ticks ``first ..`` of the device's table.

    Parameters
    ----------
    first : int
        The device tick of ``values[0]``.
    values : tuple of float
        Force setpoints [N] (at most :data:`MAX_SETPOINTS`).
    """

    first: int  # the device tick of values[0]
    values: tuple[float, ...]  # force setpoints [N]
    TYPE: ClassVar[MsgType] = MsgType.SETPOINTS


@dataclass(frozen=True)
class Heartbeat:
    """HEARTBEAT (v2): the host is alive; resets the device-run watchdog, never answered."""

    TYPE: ClassVar[MsgType] = MsgType.HEARTBEAT


@dataclass(frozen=True)
class Valve:
    """VALVE: the command for the next interval (host-run).

    Parameters
    ----------
    ref_seq : int
        ``sample_seq`` of the SAMPLE this command answers (0xFFFFFFFF: none).
    volts : float
        Valve command [V].
    """

    ref_seq: int  # sample_seq of the SAMPLE this command answers (for latency/overruns)
    volts: float
    TYPE: ClassVar[MsgType] = MsgType.VALVE


@dataclass(frozen=True)
class Sample:
    """SAMPLE: one device-timed sample (host-run).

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


#: DSAMPLE flag bits.
FLAG_SAFE = 1  # the device is in its (latched) safe state
FLAG_HELD = 2  # no setpoint for this tick: the last one was held (the table ran out)


@dataclass(frozen=True)
class DSample:
    """DSAMPLE (v2): one tick of the device-run loop, what the device's controller saw and did.

    Parameters
    ----------
    sample_seq : int
        Tick, 0 at START.
    timestamp : float
        Device clock since START [s].
    setpoint : float
        Force setpoint at this tick [N].
    valve : float
        Controller output applied from this tick on [V].
    gains : tuple of float
        (kp, ki, kd) used at this tick.
    flags : int
        ``FLAG_SAFE`` | ``FLAG_HELD`` bits.
    overruns : int
        Ticks the device itself ran late since START (u16, saturates).
    values : tuple of float, optional
        Channels as in :class:`Sample`.
    """

    sample_seq: int
    timestamp: float  # [s]
    setpoint: float  # force setpoint at this tick [N]
    valve: float  # controller output applied from this tick on [V]
    gains: tuple[float, float, float]  # (kp, ki, kd) used at this tick
    flags: int  # FLAG_* bits
    overruns: int  # ticks the device itself was late for, since START (u16, saturates)
    values: tuple[float, ...] = field(default=())
    TYPE: ClassVar[MsgType] = MsgType.DSAMPLE


@dataclass(frozen=True)
class Fault:
    """FAULT: the device tripped and latched its safe state (it keeps streaming).

    Parameters
    ----------
    code : int
        :class:`FaultCode`.
    value : float, optional
        The offending value (SI), when there is one.
    text : str, optional
        Free-text detail (at most 128 bytes on the wire).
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


Message = (
    Hello
    | Ident
    | Configure
    | Start
    | Stop
    | PidGains
    | BppidWeights
    | Setpoints
    | Heartbeat
    | Valve
    | Sample
    | DSample
    | Fault
    | Ack
    | Nack
)

_IDENT = struct.Struct("<Bf")
_IDENT2 = struct.Struct("<BfIII")
_CONF = struct.Struct("<fBfffH")
_VALVE = struct.Struct("<If")
_SAMPLE = struct.Struct("<IIIf")
_DSAMPLE = struct.Struct("<IIfffffHH")
_PID = struct.Struct("<B6f")
_BP_HEAD = struct.Struct("<BB10f")
_FAULT = struct.Struct("<Bf")
_ACK = struct.Struct("<HB")
_NACK = struct.Struct("<HBB")
_NO_CMD = NO_SEQ
MAX_HIDDEN = (MAX_PAYLOAD - _BP_HEAD.size - 3 * 4) // (8 * 4)  # 14 neurons fit one frame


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
            return _ident_bytes(msg)
        case Configure():
            return _CONF.pack(
                msg.rate,
                channel_mask(msg.channels),
                msg.force_limit,
                msg.pressure_limit,
                msg.valve_limit,
                watchdog_ms(msg.watchdog),
            )
        case Start():
            return b"" if msg.mode == StartMode.HOST_RUN else bytes([msg.mode])
        case Stop() | Heartbeat():
            return b""
        case PidGains():
            return _PID.pack(
                ControllerKind.PID,
                msg.kp,
                msg.ki,
                msg.kd,
                msg.output_limit,
                msg.alpha,
                msg.sensor_gain,
            ) + _options(msg.delay)
        case BppidWeights():
            return _bppid_bytes(msg)
        case Setpoints():
            if len(msg.values) > MAX_SETPOINTS:
                raise ValueError(f"at most {MAX_SETPOINTS} setpoints per frame")
            return struct.pack(f"<I{len(msg.values)}f", msg.first & 0xFFFFFFFF, *msg.values)
        case Valve():
            return _VALVE.pack(msg.ref_seq & 0xFFFFFFFF, msg.volts)
        case Sample():
            cmd = _NO_CMD if msg.cmd_seq < 0 else msg.cmd_seq & 0xFFFFFFFF
            head = _SAMPLE.pack(
                msg.sample_seq & 0xFFFFFFFF,
                round(msg.timestamp * 1e6) & 0xFFFFFFFF,
                cmd,
                msg.valve,
            )
            return head + struct.pack(f"<{len(msg.values)}f", *msg.values)
        case DSample():
            head = _DSAMPLE.pack(
                msg.sample_seq & 0xFFFFFFFF,
                round(msg.timestamp * 1e6) & 0xFFFFFFFF,
                msg.setpoint,
                msg.valve,
                *msg.gains,
                msg.flags & 0xFFFF,
                min(msg.overruns, 0xFFFF),
            )
            return head + struct.pack(f"<{len(msg.values)}f", *msg.values)
        case Fault():
            return _FAULT.pack(msg.code, msg.value) + msg.text.encode("utf-8")[:MAX_TEXT]
        case Ack():
            return _ACK.pack(msg.ref_seq, msg.ref_type)
        case Nack():
            return _NACK.pack(msg.ref_seq, msg.ref_type, msg.reason)
    raise TypeError(f"not a protocol message: {msg!r}")


def _ident_bytes(msg: Ident) -> bytes:
    text = msg.identity.encode("utf-8")[:MAX_TEXT]
    if msg.version >= 2:
        return (
            _IDENT2.pack(
                msg.version, msg.max_rate, msg.capabilities, msg.buffer, msg.profile_capacity
            )
            + text
        )
    return _IDENT.pack(msg.version, msg.max_rate) + text


def _bppid_bytes(msg: BppidWeights) -> bytes:
    h = msg.hidden
    if not 1 <= h <= MAX_HIDDEN:
        raise ValueError(f"BP-PID with {h} hidden neurons: one frame carries 1 .. {MAX_HIDDEN}")
    sizes = {"W1": 4 * h, "b1": h, "W2": 3 * h, "b2": 3}
    for name, size in sizes.items():
        if len(getattr(msg, name)) != size:
            raise ValueError(f"BP-PID {name} has {len(getattr(msg, name))} values, not {size}")
    head = _BP_HEAD.pack(
        ControllerKind.BPPID,
        h,
        *msg.lo,
        *msg.span,
        msg.output_limit,
        msg.alpha,
        msg.signal_scale,
        msg.sensor_gain,
    )
    flat = (*msg.W1, *msg.b1, *msg.W2, *msg.b2)
    return head + struct.pack(f"<{len(flat)}f", *flat) + _options(msg.delay)


OPTION_DELAY = 1  # CONTROLLER options bit 0: one-tick computation delay


def _options(delay: int) -> bytes:
    """The CONTROLLER options byte: absent when every option is off (the v2 base layout)."""
    if delay not in (0, 1):
        raise ValueError(f"computation delay must be 0 or 1 ticks, got {delay!r}")
    return bytes([OPTION_DELAY]) if delay else b""


def _delay(options: bytes) -> int:
    if not options:
        return 0
    if len(options) != 1 or options[0] & ~OPTION_DELAY:
        raise struct.error(f"unknown CONTROLLER options 0x{options.hex()}")
    return options[0] & OPTION_DELAY


def encode(msg: Message, seq: int, version: int = 1) -> bytes:
    """The complete frame for ``msg`` with frame sequence number ``seq``.

    Parameters
    ----------
    msg : Message
        One of the message dataclasses.
    seq : int
        Frame sequence number.
    version : int, optional
        Frame version negotiated at HELLO (HELLO itself is always a version-1 frame, so that
        any device can read it).

    Returns
    -------
    bytes
    """
    v = 1 if isinstance(msg, Hello) else version
    return encode_frame(msg.TYPE, seq, encode_payload(msg), v)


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
    lo, hi = LENGTHS[t]
    if not lo <= len(p) <= hi:
        raise ValueError(f"bad {t.name} payload ({len(p)} B, expected {lo} .. {hi} B)")
    try:
        return _DECODERS[t](p)
    except struct.error as exc:
        raise ValueError(f"bad {t.name} payload ({len(p)} B): {exc}") from None


def _floats(p: bytes, what: str) -> tuple[float, ...]:
    if len(p) % 4:
        raise struct.error(f"{what} are not a whole number of float32")
    return struct.unpack(f"<{len(p) // 4}f", p)


def _sample(p: bytes) -> Sample:
    seq, ts, cmd, valve = _SAMPLE.unpack_from(p)
    values = _floats(p[_SAMPLE.size :], "channel values")
    return Sample(seq, ts * 1e-6, -1 if cmd == _NO_CMD else cmd, valve, values)


def _dsample(p: bytes) -> DSample:
    seq, ts, sp, valve, kp, ki, kd, flags, over = _DSAMPLE.unpack_from(p)
    values = _floats(p[_DSAMPLE.size :], "channel values")
    return DSample(seq, ts * 1e-6, sp, valve, (kp, ki, kd), flags, over, values)


def _configure(p: bytes) -> Configure:
    rate, mask, fl, pl, vl, wd = _CONF.unpack(p)
    return Configure(rate, mask_channels(mask), fl, pl, vl, wd * 1e-3)


def _text(p: bytes) -> str:
    return p.decode("utf-8", "replace")


def _ident(p: bytes) -> Ident:
    if len(p) < _IDENT.size:
        raise struct.error(f"an IDENT carries at least {_IDENT.size} B (u8 version, f32 max_rate)")
    if p[0] >= 2:
        if len(p) < _IDENT2.size:
            raise struct.error(f"a v2 IDENT has at least {_IDENT2.size} B")
        version, max_rate, caps, buf, cap = _IDENT2.unpack_from(p)
        return Ident(version, max_rate, _text(p[_IDENT2.size :]), caps, buf, cap)
    version, max_rate = _IDENT.unpack_from(p)
    return Ident(version, max_rate, _text(p[_IDENT.size :]))


def _fault(p: bytes) -> Fault:
    code, value = _FAULT.unpack_from(p)
    return Fault(code, value, _text(p[_FAULT.size :]))


def _start(p: bytes) -> Start:
    return Start(p[0] if p else StartMode.HOST_RUN)


def _controller(p: bytes) -> PidGains | BppidWeights:
    if p[0] == ControllerKind.PID:
        _, kp, ki, kd, out_lim, alpha, gain = _PID.unpack_from(p)
        return PidGains(kp, ki, kd, out_lim, alpha, gain, _delay(p[_PID.size :]))
    if p[0] != ControllerKind.BPPID:
        raise struct.error(f"unknown controller kind {p[0]}")
    _, h, *head = _BP_HEAD.unpack_from(p)
    rest = p[_BP_HEAD.size :]
    cut = len(rest) - len(rest) % 4  # an options byte follows the weights
    flat, delay = _floats(rest[:cut], "weights"), _delay(rest[cut:])
    if not 1 <= h <= MAX_HIDDEN or len(flat) != 8 * h + 3:
        raise struct.error(f"{len(flat)} weights for {h} hidden neurons (expected {8 * h + 3})")
    W1, b1 = flat[: 4 * h], flat[4 * h : 5 * h]
    W2, b2 = flat[5 * h : 8 * h], flat[8 * h :]
    lo, span = (head[0], head[1], head[2]), (head[3], head[4], head[5])
    out_lim, alpha, scale, gain = head[6:10]
    return BppidWeights(h, lo, span, out_lim, alpha, scale, gain, W1, b1, W2, b2, delay)


def _setpoints(p: bytes) -> Setpoints:
    (first,) = struct.unpack_from("<I", p)
    return Setpoints(first, _floats(p[4:], "setpoints"))


def _exact(p: bytes, n: int) -> bytes:
    if len(p) != n:
        raise struct.error(f"expected {n} B")
    return p


_DECODERS: dict[MsgType, Callable[[bytes], Message]] = {
    MsgType.HELLO: lambda p: Hello(_exact(p, 1)[0]),
    MsgType.IDENT: _ident,
    MsgType.CONFIGURE: _configure,
    MsgType.START: _start,
    MsgType.STOP: lambda p: (_exact(p, 0), Stop())[1],
    MsgType.CONTROLLER: _controller,
    MsgType.SETPOINTS: _setpoints,
    MsgType.HEARTBEAT: lambda p: (_exact(p, 0), Heartbeat())[1],
    MsgType.VALVE: lambda p: Valve(*_VALVE.unpack(p)),
    MsgType.SAMPLE: _sample,
    MsgType.DSAMPLE: _dsample,
    MsgType.FAULT: _fault,
    MsgType.ACK: lambda p: Ack(*_ACK.unpack(p)),
    MsgType.NACK: lambda p: Nack(*_NACK.unpack(p)),
}
