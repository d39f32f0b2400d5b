"""The serial DAQ target: the host side of the hydrocli DAQ protocol (docs/daq-protocol.md).

The driver layer over a pyserial port (``serial.serial_for_url``: a device, a pty path or
``socket://host:port``) and the codec of :mod:`hydrocli.daq.protocol`: frames become
:class:`~hydrocli.daq.target.Reading` s and every link problem a one-line DAQError.  The host
offers v2 at HELLO and falls back to v1; device-run needs v2.
"""

from __future__ import annotations

import collections
import contextlib
import io
import math
import select
import socket
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import serial

from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID
from hydrocli.daq import protocol as P
from hydrocli.daq.target import DAQFault, Reading, StreamStalled
from hydrocli.errors import DAQError

__all__ = [
    "SerialTarget",
    "controller_message",
    "device_run_refusal",
    "start_on_device",
]

#: Longest wait for bytes per read [s]: short, so waits return to check deadlines and signals.
#: The port itself is opened non-blocking (timeout 0); waiting is a select() on it.
POLL = 0.002


#: A command unanswered for this long is sent again [s] ...
RETRY_AFTER = 0.25
#: ... at most this many times (within the reply timeout).
RETRIES = 3


@dataclass(frozen=True)
class _Malformed:
    """A CRC-good frame whose payload did not decode (kept so that handshakes can say so)."""

    frame: P.Frame
    error: str


class SerialTarget:
    """A DAQ board speaking the hydrocli protocol at ``url`` (or over an open ``transport``).

    ``reply_timeout`` [s] bounds the wait for IDENT / ACK, ``safe_timeout`` [s] the wait for the
    STOP's ACK in :meth:`safe`; ``version`` is the highest offered at HELLO.
    """

    name = "serial"
    is_simulator = False
    records_real_hardware = True

    def __init__(
        self,
        url: str,
        baud: int = 921600,
        reply_timeout: float = 2.0,
        transport: Any = None,
        version: int = P.VERSION,
        safe_timeout: float = 0.5,
    ):
        self.url, self.baud, self.reply_timeout = url, int(baud), float(reply_timeout)
        self.safe_timeout = float(safe_timeout)
        self.port = transport
        self.offer = int(version)
        self.version = 1  # until negotiated
        self.decoder = P.Decoder()
        self.identity, self.max_rate = "", 0.0
        self.ident: P.Ident | None = None
        self.link_errors = self.decoder.errors
        self.cfg: P.Configure | None = None
        self.mode = P.StartMode.HOST_RUN
        self._seq = 0
        self._pending: collections.deque[Any] = collections.deque()
        self._late_faults: list[P.Fault] = []
        self.after_run = ""  # a FAULT reported between a run's last sample and its STOP

    # ----------------------------------------------------------------- transport
    def open(self) -> None:
        """Open the port and handshake (HELLO -> IDENT with a version both sides speak)."""
        if self.port is None:
            try:
                self.port = serial.serial_for_url(
                    self.url, baudrate=self.baud, timeout=0, write_timeout=0.5
                )
            except (serial.SerialException, OSError, ValueError) as exc:
                # pyserial nests the OS error in its own text: keep the innermost reason
                reason = _short(exc).rsplit("] ", 1)[-1].split(": '")[0]
                raise DAQError(
                    f"cannot open DAQ port {self.url}: {reason} (check --port / stages.bench.port)"
                ) from None
            _no_delay(self.port)
        self._send(P.Stop())  # a device left streaming by a killed run: quiet it first
        time.sleep(0.01)
        with contextlib.suppress(serial.SerialException, OSError, AttributeError):
            self.port.reset_input_buffer()
        self.decoder.rest = b""
        self._pending.clear()
        ident = self._handshake(self.offer)
        self.version, self.ident = ident.version, ident
        self.identity, self.max_rate = ident.identity, ident.max_rate

    def _handshake(self, offer: int) -> P.Ident:
        """HELLO(offer) until IDENT; a NACK(bad version) to v2 falls back to v1."""
        deadline = time.monotonic() + self.reply_timeout
        while time.monotonic() < deadline:
            self._send(P.Hello(offer))
            msg = self._wait(_answers_hello, min(0.25, self.reply_timeout))
            if msg is None:
                continue
            if isinstance(msg, P.Ident):
                if msg.version not in P.VERSIONS or msg.version > offer:
                    raise DAQError(
                        f"{self.url}: device answered HELLO v{offer} with protocol "
                        f"v{msg.version}; this hydrocli speaks v1 .. v{P.VERSION}; update the "
                        "firmware or hydrocli"
                    )
                return msg
            if isinstance(msg, _Malformed):
                raise DAQError(f"{self.url}: malformed IDENT from the device ({msg.error})")
            reason = _enum_name(P.NackReason, msg.reason)
            if msg.reason == P.NackReason.BAD_VERSION and offer > 1:
                return self._handshake(offer - 1)
            raise DAQError(f"{self.url}: device refused HELLO v{offer} ({reason})")
        raise DAQError(
            f"{self.url}: no reply to HELLO within {self.reply_timeout:g} s "
            "(is the DAQ connected and running hydrocli firmware?)"
        )

    def close(self) -> None:
        """Close the port."""
        if self.port is not None:
            with contextlib.suppress(Exception):
                self.port.close()
            self.port = None

    @property
    def can_run_on_device(self) -> bool:
        """True for a v2 device that runs a downloaded PID on a downloaded setpoint table."""
        caps = self.ident.capabilities if self.ident else 0
        need = (1 << P.Capability.DEVICE_PID) | (1 << P.Capability.PROFILE)
        return self.version >= 2 and caps & need == need

    def start_device_run(self, controller: Any, command: Any, sensor_gain: float) -> None:
        """Download the controller and the profile, then start the device-run
        (:func:`start_on_device`)."""
        start_on_device(self, controller, command, sensor_gain)

    @property
    def buffer(self) -> int:
        """Samples the device buffers while the host does not read (v2 IDENT; 0 if unknown)."""
        return self.ident.buffer if self.ident else 0

    # ----------------------------------------------------------------- commands
    def configure(self, cfg: P.Configure) -> None:
        """Send the run's configuration; takes effect at the next :meth:`start`."""
        if self.max_rate and cfg.rate > self.max_rate:
            raise DAQError(
                f"{self.url}: rate {cfg.rate:g} Hz exceeds the device's {self.max_rate:g} Hz"
            )
        self.cfg = cfg
        self._command(cfg)

    def load_controller(self, msg: P.PidGains | P.BppidWeights) -> None:
        """Download the device-run controller, in sensor volts (v2; acknowledged)."""
        self._need_v2("a device-run controller")
        self._command(msg)

    def load_setpoints(self, first: int, values: Sequence[float], wait: bool = True) -> None:
        """Write force setpoints [N] from tick ``first`` into the device's table (v2); ``wait``
        for each ACK before START, not while streaming."""
        self._need_v2("setpoints")
        for i in range(0, len(values), P.MAX_SETPOINTS):
            chunk = tuple(float(v) for v in values[i : i + P.MAX_SETPOINTS])
            msg = P.Setpoints(first + i, chunk)
            self._command(msg) if wait else self._send(msg)

    def heartbeat(self) -> None:
        """Tell the device the host is alive (v2 device-run supervision; no reply)."""
        self._send(P.Heartbeat())

    def start(self, mode: int = P.StartMode.HOST_RUN) -> None:
        """Start streaming samples (a new run from rest), host-run or device-run (v2)."""
        if mode != P.StartMode.HOST_RUN:
            self._need_v2("a device-run loop")
        self._pending.clear()
        self._command(P.Start(mode))
        self.mode = P.StartMode(mode)

    def stop(self) -> None:
        """Valve to 0 V, then STOP (acknowledged).  A FAULT the device reports after the
        run's last sample (its watchdog between the last VALVE and the STOP) does not fail
        it: it is kept in :attr:`after_run` as ``DAQ fault: ...`` (empty if none)."""
        self._send(P.Valve(P.NO_SEQ, 0.0))
        faults = [m for m in self._pending if isinstance(m, P.Fault)]
        self._pending.clear()  # the run is over: its unread samples are not the STOP's reply
        self._command(P.Stop(), raise_faults=False)
        faults += self._late_faults
        self._late_faults = []
        self.after_run = "; ".join(str(DAQFault(f.code, f.value, f.text)) for f in faults)

    def safe(self) -> str:
        """Every step of the safe sequence, each tried on its own; never raises.  What reached
        the device, e.g. ``VALVE 0 V sent, STOP acknowledged``."""
        if self.port is None:
            return "nothing sent (the port is not open)"
        steps = [self._try(lambda: self._send(P.Valve(P.NO_SEQ, 0.0)), "VALVE 0 V")]
        try:
            seq = self._send(P.Stop())
        except Exception as exc:
            steps.append(f"STOP not sent ({_why(exc)})")
        else:
            steps.append(self._stop_ack(seq))
        with contextlib.suppress(Exception):
            self.port.flush()
        return ", ".join(steps)

    def _try(self, action: Any, what: str) -> str:
        try:
            action()
        except Exception as exc:
            return f"{what} not sent ({_why(exc)})"
        return f"{what} sent"

    def _stop_ack(self, seq: int) -> str:
        def reply(m: Any) -> bool:
            return isinstance(m, P.Ack | P.Nack) and m.ref_seq == seq

        try:
            ans = self._wait(reply, self.safe_timeout, raise_faults=False)
        except Exception as exc:
            return f"STOP sent, no ACK ({_why(exc)})"
        if ans is None:
            return f"STOP sent, not acknowledged within {self.safe_timeout:g} s"
        if isinstance(ans, P.Nack):
            return f"STOP refused ({_enum_name(P.NackReason, ans.reason)})"
        return "STOP acknowledged"

    def write_valve(self, volts: float, ref_seq: int) -> None:
        """Command the valve [V] for the interval after sample ``ref_seq`` (the device clamps)."""
        if not math.isfinite(volts):
            raise DAQError(f"refusing to send a non-finite valve command ({volts} V)")
        self._send(P.Valve(ref_seq, float(volts)))

    # ----------------------------------------------------------------- samples
    def read(self, timeout: float) -> Reading:
        """The next sample (SAMPLE host-run, DSAMPLE device-run) within ``timeout`` [s].

        A device FAULT raises :class:`DAQFault` (the stream goes on: read on to record the
        trip); a NACK, a lost link or a malformed sample raises DAQError.
        """
        want = P.DSample if self.mode == P.StartMode.DEVICE_RUN else P.Sample
        msg = self._wait(lambda m: isinstance(m, want), timeout, refuse=True)
        if msg is None:
            raise StreamStalled(timeout)
        v = msg.values
        if len(v) < 4:
            raise DAQError(f"sample has {len(v)} channels, expected force, p1, p2, p_s")
        if isinstance(msg, P.DSample):
            return Reading(
                msg.sample_seq,
                msg.timestamp,
                v[0],
                v[1],
                v[2],
                v[3],
                msg.sample_seq - 1,
                msg.valve,
                setpoint=msg.setpoint,
                gains=msg.gains,
                flags=msg.flags,
                device_overruns=msg.overruns,
            )
        return Reading(
            msg.sample_seq, msg.timestamp, v[0], v[1], v[2], v[3], msg.cmd_seq, msg.valve
        )

    # ----------------------------------------------------------------- plumbing
    def _need_v2(self, what: str) -> None:
        if self.version < 2:
            raise DAQError(
                f"{self.url}: {what} needs protocol v2; the device speaks v{self.version}"
            )

    def _send(self, msg: P.Message) -> int:
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFFFF
        try:
            self.port.write(P.encode(msg, seq, self.version))
        except (serial.SerialException, OSError) as exc:
            raise DAQError(f"DAQ link lost while sending {msg.TYPE.name}: {_short(exc)}") from None
        return seq

    def _command(self, msg: P.Message, raise_faults: bool = True) -> None:
        """Send a command and wait for its ACK, by the retry rule (docs/daq-protocol.md
        section 3): unanswered for :data:`RETRY_AFTER` it is sent again (a new frame seq;
        the answer to any copy counts), at most :data:`RETRIES` times within
        ``reply_timeout``.  A START is also answered by its run's first sample, and a NACK
        ``bad state`` to a repeated START means an earlier copy started the run."""
        seqs: list[int] = []
        deadline = time.monotonic() + self.reply_timeout
        start = isinstance(msg, P.Start)

        def reply(m: Any) -> bool:
            if isinstance(m, P.Ack | P.Nack):
                return m.ref_seq in seqs and m.ref_type == msg.TYPE
            return start and isinstance(m, P.Sample | P.DSample) and m.sample_seq == 0

        ans = None
        for attempt in range(RETRIES + 1):
            seqs.append(self._send(msg))
            left = deadline - time.monotonic()
            ans = self._wait(reply, left if attempt == RETRIES else min(RETRY_AFTER, left),
                             raise_faults=raise_faults)  # fmt: skip
            if ans is not None or time.monotonic() >= deadline:
                break
        if isinstance(ans, P.Sample | P.DSample):
            self._pending.appendleft(ans)  # the run's first sample: read() returns it
            return
        if ans is None:
            raise DAQError(
                f"{self.url}: no ACK for {msg.TYPE.name} within {self.reply_timeout:g} s "
                f"({len(seqs)} copies sent)"
            )
        if isinstance(ans, P.Nack):
            if start and ans.reason == P.NackReason.BAD_STATE and ans.ref_seq != seqs[0]:
                return  # an earlier copy's ACK was lost: that START runs
            reason = _enum_name(P.NackReason, ans.reason)
            raise DAQError(f"{self.url}: device refused {msg.TYPE.name} ({reason})")

    def _wait(
        self, want: Any, timeout: float, raise_faults: bool = True, refuse: bool = False
    ) -> Any:
        """Read until a message satisfying ``want`` arrives; None on timeout.

        A FAULT raises :class:`DAQFault` (unless ``raise_faults`` is off); with ``refuse`` an
        unsolicited NACK (the device refused something mid-run, section 6) raises DAQError.
        """
        deadline = time.monotonic() + timeout
        last = False
        while True:
            while self._pending:
                m = self._pending.popleft()
                if isinstance(m, P.Fault):
                    if raise_faults:
                        raise DAQFault(m.code, m.value, m.text)
                    self._late_faults.append(m)
                    continue
                if want(m):
                    return m
                if refuse and isinstance(m, P.Nack):
                    what = _enum_name(P.MsgType, m.ref_type).upper()
                    reason = _enum_name(P.NackReason, m.reason)
                    raise DAQError(f"device refused {what} (seq {m.ref_seq}): {reason}")
            if last:
                return None
            # one more look after the deadline: a process stopped past it (SIGSTOP, a long
            # deschedule) finds the bytes that arrived meanwhile before calling it a timeout
            last = time.monotonic() >= deadline
            self._receive()

    def _receive(self) -> None:
        """Wait up to POLL for bytes, then take all there are (one frame may span reads)."""
        try:
            try:
                ready = select.select([self.port], [], [], POLL)[0]
            except (AttributeError, TypeError, ValueError, io.UnsupportedOperation):
                ready = [self.port] if self.port.in_waiting else []  # no fileno (loop://)
                if not ready:
                    time.sleep(POLL)
            data = self.port.read(1 << 16) if ready else b""
        except (serial.SerialException, OSError) as exc:
            raise DAQError(f"DAQ link lost: {_short(exc)}") from None
        if not data:
            return
        frames, _ = self.decoder.feed(data)
        for f in frames:
            try:
                self._pending.append(P.decode(f))
            except ValueError as exc:
                self.decoder.errors["payload"] = self.decoder.errors.get("payload", 0) + 1
                self._pending.append(_Malformed(f, str(exc)))


def controller_message(controller: Any, sensor_gain: float) -> P.PidGains | P.BppidWeights:
    """The CONTROLLER message that makes a device run ``controller`` (protocol v2).

    A PID, or a BP-PID with frozen weights: its learning step is not part of the protocol.
    """
    if isinstance(controller, PID):
        c = controller
        return P.PidGains(c.kp, c.ki, c.kd, c.output_limit, c.alpha, sensor_gain, c.delay)
    if isinstance(controller, BPPID):
        if controller.learning:
            raise DAQError(
                "an online-learning BP-PID runs host-run only (the protocol downloads frozen "
                "weights); set loop: host, or freeze the network"
            )
        w = controller.weights
        lo, span = controller.lo, controller.span
        return P.BppidWeights(
            controller.hidden,
            (float(lo[0]), float(lo[1]), float(lo[2])),
            (float(span[0]), float(span[1]), float(span[2])),
            controller.output_limit,
            controller.alpha,
            controller.signal_scale,
            sensor_gain,
            tuple(float(v) for v in w["W1"].ravel()),
            tuple(float(v) for v in w["b1"]),
            tuple(float(v) for v in w["W2"].ravel()),
            tuple(float(v) for v in w["b2"]),
            controller.delay,
        )
    raise DAQError(f"no device-run form for a {type(controller).__name__} controller")


def start_on_device(
    target: SerialTarget, controller: Any, command: Any, sensor_gain: float
) -> None:
    """Download ``controller`` and the setpoints ``command`` [N] to an opened, configured
    target, then START the device-run loop (DAQError if the device cannot or refuses)."""
    cfg = target.cfg
    why = device_run_refusal(
        target, controller, cfg.rate if cfg else 0.0, cfg.watchdog if cfg else 0.0, len(command)
    )
    if why:
        raise DAQError(f"{target.url}: {why}")
    target.load_controller(controller_message(controller, sensor_gain))
    target.load_setpoints(0, [float(v) for v in command])
    target.start(P.StartMode.DEVICE_RUN)


#: The least a device's FIFO must hold (docs/daq-protocol.md section 5) [s].
MIN_BUFFER = 2.0
_CAPS = {
    P.Capability.DEVICE_PID: "PID",
    P.Capability.DEVICE_BPPID: "frozen BP-PID",
    P.Capability.PROFILE: "setpoint table",
}


def device_run_refusal(
    target: SerialTarget, controller: Any, rate: float, supervisor: float, ticks: int
) -> str | None:
    """Why ``target`` cannot run ``controller`` device-run, from its IDENT alone, or None.

    Checked before anything is downloaded.  The FIFO must hold the longest host stall the run
    rides through: the ``supervisor`` watchdog [s] at ``rate`` [Hz].
    """
    if target.version < 2 or target.ident is None:
        return (
            f"the device cannot run the loop itself (protocol v{target.version}: no "
            "device-run); use loop: host"
        )
    ident = target.ident
    need = P.Capability.DEVICE_BPPID if isinstance(controller, BPPID) else P.Capability.DEVICE_PID
    missing = [b for b in (need, P.Capability.PROFILE) if not ident.capabilities >> b & 1]
    if missing:
        has = [name for b, name in _CAPS.items() if ident.capabilities >> b & 1] or ["none"]
        return (
            f"the device cannot run a {_CAPS[need]} on its own (IDENT capabilities: "
            f"{', '.join(has)}; missing: {', '.join(_CAPS[b] for b in missing)}); use loop: "
            "host, or leave this controller out (stages.bench.controllers)"
        )
    if ident.profile_capacity and ticks > ident.profile_capacity:
        cap = ident.profile_capacity
        return f"profile of {ticks} setpoints exceeds the device's table of {cap}"
    held = ident.buffer / rate if rate > 0 else math.inf
    if held < MIN_BUFFER:
        return (
            f"the device's FIFO holds {ident.buffer} samples, {held:.2f} s at {rate:g} Hz; "
            f"the protocol needs {MIN_BUFFER:g} s (lower the rate or use loop: host)"
        )
    if held <= supervisor:
        return (
            f"a host stall the {supervisor:g} s supervisor watchdog allows would overflow the "
            f"device's FIFO ({ident.buffer} samples, {held:.2f} s at {rate:g} Hz): set "
            f"stages.bench.supervisor_watchdog below {held:.2f} s"
        )
    return None


def _answers_hello(m: Any) -> bool:
    if isinstance(m, P.Ident):
        return True
    if isinstance(m, _Malformed):
        return m.frame.type == P.MsgType.IDENT
    return isinstance(m, P.Nack) and m.ref_type == P.MsgType.HELLO


def _no_delay(port: Any) -> None:
    """Disable Nagle on ``socket://`` ports: pyserial leaves it on, and a 23-byte VALVE frame
    would otherwise wait for the previous one's ACK (tens of ms at every sample)."""
    sock = getattr(port, "_socket", None)
    if sock is not None:
        with contextlib.suppress(OSError):
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)


def _enum_name(enum: Any, value: int) -> str:
    try:
        return enum(value).name.lower().replace("_", " ")
    except ValueError:
        return f"code {value}"


def _why(exc: BaseException) -> str:
    text = getattr(exc, "message", None) or _short(exc)
    return text.removeprefix("DAQ ")


def _short(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text[:120]
