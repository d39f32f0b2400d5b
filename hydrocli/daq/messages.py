"""Messages of the hydrocli DAQ protocol: one frozen dataclass per message type, and the
enumerations their fields take (re-exported by :mod:`hydrocli.daq.protocol`, their codec)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum
from typing import ClassVar

from hydrocli.daq.framing import VERSION, MsgType

__all__ = [
    "NO_SEQ",
    "Channel",
    "ALL_CHANNELS",
    "FaultCode",
    "NackReason",
    "Capability",
    "StartMode",
    "ControllerKind",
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
    "FLAG_SAFE",
    "FLAG_HELD",
    "DSample",
    "Fault",
    "Ack",
    "Nack",
    "Message",
]

NO_SEQ = 0xFFFFFFFF  # "no command" in SAMPLE.cmd_seq; VALVE.ref_seq of an unsolicited VALVE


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
        Hidden neurons H (1 .. :data:`~hydrocli.daq.protocol.MAX_HIDDEN`).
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
