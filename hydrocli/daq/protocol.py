"""The hydrocli DAQ protocol (``docs/daq-protocol.md``) as pure functions over bytes.

The codec layer of the bench driver: no port, no clock, so the host driver
(:mod:`hydrocli.daq.serial_target`) and the device emulator share it.  Every name of the
protocol is importable from here: the frames of :mod:`hydrocli.daq.framing`, the messages of
:mod:`hydrocli.daq.messages`, and each message's payload codec (:func:`encode_payload`,
:func:`encode`, :func:`decode`).
"""

from __future__ import annotations

import struct
from collections.abc import Callable

from hydrocli.daq import framing as _framing
from hydrocli.daq import messages as _messages

# re-exported (``X as X``), every name is importable from here: the framing, the messages and
# the wire's limits (which a manifest is validated against without this codec)
from hydrocli.daq.framing import HEADER_SIZE as HEADER_SIZE
from hydrocli.daq.framing import HEADER_SIZE_V2 as HEADER_SIZE_V2
from hydrocli.daq.framing import LENGTHS as LENGTHS
from hydrocli.daq.framing import MAX_PAYLOAD as MAX_PAYLOAD
from hydrocli.daq.framing import MAX_SETPOINTS as MAX_SETPOINTS
from hydrocli.daq.framing import MAX_TEXT as MAX_TEXT
from hydrocli.daq.framing import OVERHEAD as OVERHEAD
from hydrocli.daq.framing import OVERHEAD_V2 as OVERHEAD_V2
from hydrocli.daq.framing import SYNC as SYNC
from hydrocli.daq.framing import SYNC_V2 as SYNC_V2
from hydrocli.daq.framing import VERSION as VERSION
from hydrocli.daq.framing import VERSIONS as VERSIONS
from hydrocli.daq.framing import Decoder as Decoder
from hydrocli.daq.framing import Frame as Frame
from hydrocli.daq.framing import FrameError as FrameError
from hydrocli.daq.framing import MsgType as MsgType
from hydrocli.daq.framing import crc16 as crc16
from hydrocli.daq.framing import decode_frames as decode_frames
from hydrocli.daq.framing import encode_frame as encode_frame
from hydrocli.daq.limits import WATCHDOG_RANGE_MS as WATCHDOG_RANGE_MS
from hydrocli.daq.limits import watchdog_ms as watchdog_ms
from hydrocli.daq.messages import ALL_CHANNELS as ALL_CHANNELS
from hydrocli.daq.messages import FLAG_HELD as FLAG_HELD
from hydrocli.daq.messages import FLAG_SAFE as FLAG_SAFE
from hydrocli.daq.messages import NO_SEQ as NO_SEQ
from hydrocli.daq.messages import Ack as Ack
from hydrocli.daq.messages import BppidWeights as BppidWeights
from hydrocli.daq.messages import Capability as Capability
from hydrocli.daq.messages import Channel as Channel
from hydrocli.daq.messages import Configure as Configure
from hydrocli.daq.messages import ControllerKind as ControllerKind
from hydrocli.daq.messages import DSample as DSample
from hydrocli.daq.messages import Fault as Fault
from hydrocli.daq.messages import FaultCode as FaultCode
from hydrocli.daq.messages import Heartbeat as Heartbeat
from hydrocli.daq.messages import Hello as Hello
from hydrocli.daq.messages import Ident as Ident
from hydrocli.daq.messages import Message as Message
from hydrocli.daq.messages import Nack as Nack
from hydrocli.daq.messages import NackReason as NackReason
from hydrocli.daq.messages import PidGains as PidGains
from hydrocli.daq.messages import Sample as Sample
from hydrocli.daq.messages import Setpoints as Setpoints
from hydrocli.daq.messages import Start as Start
from hydrocli.daq.messages import StartMode as StartMode
from hydrocli.daq.messages import Stop as Stop
from hydrocli.daq.messages import Valve as Valve

__all__ = [
    *_framing.__all__,
    *_messages.__all__,
    "WATCHDOG_RANGE_MS",
    "watchdog_ms",
    "channel_mask",
    "mask_channels",
    "encode_payload",
    "encode",
    "decode",
]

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
    """
    return tuple(c for c in ALL_CHANNELS if mask >> int(c) & 1)


def encode_payload(msg: Message) -> bytes:
    """The payload bytes of one message (its frame type is ``msg.TYPE``).

    Parameters
    ----------
    msg : Message
        One of the message dataclasses (:class:`Hello`, :class:`Configure`, :class:`Valve`, ...).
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
    """
    v = 1 if isinstance(msg, Hello) else version
    return encode_frame(msg.TYPE, seq, encode_payload(msg), v)


def decode(frame: Frame) -> Message:
    """The message in a (CRC-checked) frame.

    Parameters
    ----------
    frame : Frame
        A frame from :func:`decode_frames`.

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
