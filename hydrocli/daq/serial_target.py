"""The serial DAQ target: the host side of the hydrocli DAQ protocol.

Layers (like PyMeasure): the *transport* is a pyserial port opened with
``serial.serial_for_url`` (so ``/dev/ttyUSB0``, a pty path and ``socket://127.0.0.1:5555`` all
work); the *codec* is :mod:`hydrocli.daq.protocol` (pure functions over bytes); this *driver*
turns frames into named quantities (:class:`~hydrocli.daq.target.Reading`) and turns every
link problem into a one-line :class:`~hydrocli.errors.DAQError`.
"""

from __future__ import annotations

import collections
import contextlib
import io
import select
import socket
import time
from typing import Any

import serial

from hydrocli.daq import protocol as P
from hydrocli.daq.target import Reading
from hydrocli.errors import DAQError

__all__ = ["SerialTarget"]

#: Longest wait for bytes per read [s]: short, so waits return to check deadlines and signals.
#: The port itself is opened non-blocking (timeout 0); waiting is a select() on it.
POLL = 0.002


class SerialTarget:
    """A DAQ board speaking the hydrocli protocol.

    Parameters
    ----------
    url : str
        Device path, pty path or pyserial URL (``socket://host:port``, ``loop://``).
    baud : int
        Baud rate (ignored by ptys and sockets).
    reply_timeout : float
        How long to wait for IDENT / ACK [s].
    transport : object, optional
        An already-open pyserial-like port (tests); default ``serial.serial_for_url(url)``.
    """

    name = "serial"

    def __init__(
        self, url: str, baud: int = 921600, reply_timeout: float = 2.0, transport: Any = None
    ):
        self.url, self.baud, self.reply_timeout = url, int(baud), float(reply_timeout)
        self.port = transport
        self.decoder = P.Decoder()
        self.identity, self.max_rate = "", 0.0
        self.link_errors = self.decoder.errors
        self._seq = 0
        self._pending: collections.deque[P.Message] = collections.deque()
        self._streaming = False

    # ----------------------------------------------------------------- transport
    def open(self) -> None:
        """Open the port and handshake (HELLO -> IDENT with a matching protocol version)."""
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
        with contextlib.suppress(serial.SerialException, OSError):
            self.port.reset_input_buffer()
        self.decoder.rest = b""
        ident = self._handshake()
        if ident.version != P.VERSION:
            raise DAQError(
                f"{self.url}: device speaks protocol v{ident.version}, this hydrocli speaks "
                f"v{P.VERSION}; update the firmware or hydrocli"
            )
        self.identity, self.max_rate = ident.identity, ident.max_rate

    def _handshake(self) -> P.Ident:
        deadline = time.monotonic() + self.reply_timeout
        while time.monotonic() < deadline:
            self._send(P.Hello())
            msg = self._wait(lambda m: isinstance(m, P.Ident), min(0.25, self.reply_timeout))
            if msg is not None:
                return msg
        raise DAQError(
            f"{self.url}: no reply to HELLO within {self.reply_timeout:g} s "
            "(is the DAQ connected and running hydrocli firmware?)"
        )

    def close(self) -> None:
        """Close the link."""
        if self.port is not None:
            with contextlib.suppress(Exception):
                self.port.close()
            self.port = None

    # ----------------------------------------------------------------- commands
    def configure(self, cfg: P.Configure) -> None:
        """Send the run's configuration; takes effect at the next :meth:`start`.

        Parameters
        ----------
        cfg : hydrocli.daq.protocol.Configure
            Sample rate [Hz], channels, device limits (force [N], pressure [Pa], valve [V]) and the
            watchdog [s].
        """
        if self.max_rate and cfg.rate > self.max_rate:
            raise DAQError(
                f"{self.url}: rate {cfg.rate:g} Hz exceeds the device's {self.max_rate:g} Hz"
            )
        self.cfg = cfg
        self._command(cfg)

    def start(self) -> None:
        """Start streaming samples (a new run from rest)."""
        self._pending.clear()
        self._command(P.Start())
        self._streaming = True

    def stop(self) -> None:
        """Valve to 0 V, then STOP (acknowledged)."""
        self._streaming = False
        self._send(P.Valve(0xFFFFFFFF, 0.0))
        self._command(P.Stop())

    def safe(self) -> None:
        """Best effort, never raises: valve 0 V and STOP, without waiting for the ACK."""
        self._streaming = False
        with contextlib.suppress(Exception):
            self._send(P.Valve(0xFFFFFFFF, 0.0))
            self._send(P.Stop())
            self.port.flush()

    def write_valve(self, volts: float, ref_seq: int) -> None:
        """Command the valve for the interval after sample ``ref_seq``.

        Parameters
        ----------
        volts : float
            Valve command [V] (the device clamps it to its valve limit).
        ref_seq : int
            Sequence number of the sample this command answers.
        """
        self._send(P.Valve(ref_seq, float(volts)))

    # ----------------------------------------------------------------- samples
    def read(self, timeout: float) -> Reading:
        """The next sample.

        Parameters
        ----------
        timeout : float
            Longest wait for it [s].

        Returns
        -------
        hydrocli.daq.target.Reading

        Raises
        ------
        DAQError
            On a device FAULT report, a lost link, or no sample within ``timeout``.
        """
        msg = self._wait(lambda m: isinstance(m, P.Sample), timeout)
        if msg is None:
            raise DAQError(f"no sample from the DAQ for {timeout * 1e3:.0f} ms (stream stalled)")
        v = msg.values
        if len(v) < 4:
            raise DAQError(f"sample has {len(v)} channels, expected force, p1, p2, p_s")
        return Reading(
            msg.sample_seq, msg.timestamp, v[0], v[1], v[2], v[3], msg.cmd_seq, msg.valve
        )

    # ----------------------------------------------------------------- plumbing
    def _send(self, msg: P.Message) -> int:
        seq = self._seq
        self._seq = (self._seq + 1) & 0xFFFF
        try:
            self.port.write(P.encode(msg, seq))
        except (serial.SerialException, OSError) as exc:
            raise DAQError(f"DAQ link lost while sending {msg.TYPE.name}: {_short(exc)}") from None
        return seq

    def _command(self, msg: P.Message) -> None:
        seq = self._send(msg)

        def reply(m: P.Message) -> bool:
            return isinstance(m, P.Ack | P.Nack) and m.ref_seq == seq

        ans = self._wait(reply, self.reply_timeout)
        if ans is None:
            raise DAQError(
                f"{self.url}: no ACK for {msg.TYPE.name} within {self.reply_timeout:g} s"
            )
        if isinstance(ans, P.Nack):
            reason = _enum_name(P.NackReason, ans.reason)
            raise DAQError(f"{self.url}: device refused {msg.TYPE.name} ({reason})")

    def _wait(self, want: Any, timeout: float) -> Any:
        """Read until a message satisfying ``want`` arrives (FAULT raises); None on timeout."""
        deadline = time.monotonic() + timeout
        while True:
            while self._pending:
                m = self._pending.popleft()
                if isinstance(m, P.Fault):
                    self._streaming = False
                    detail = m.text or f"value {m.value:g}"
                    raise DAQError(f"DAQ fault: {_enum_name(P.FaultCode, m.code)} ({detail})")
                if want(m):
                    return m
            if time.monotonic() >= deadline:
                return None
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
            except ValueError:
                self.decoder.errors["payload"] = self.decoder.errors.get("payload", 0) + 1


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


def _short(exc: BaseException) -> str:
    text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
    return text[:120]
