"""``hydrocli daq-emulator``: a DAQ device that speaks the hydrocli protocol, backed by the
nonlinear plant in real time, with switches that inject faults.

:class:`Device` is the device's protocol logic -- bytes in, bytes out, one :meth:`Device.tick`
per sample period, time counted in ticks -- so it is deterministic and tested without a port.
:func:`serve` runs it in real time over a pty (``os.openpty``) or a loopback TCP socket.

Faults are written ``KIND@T[:ARG]``, ``T`` in seconds of device time after START:

``drop@T:N``        drop N sample frames (default 10)
``crc@T:N``         send N sample frames with a corrupted CRC (default 10)
``stall@T``         stop sending anything (the device keeps running)
``disconnect@T``    close the link
``stuck@T[:V]``     the force channel sticks at V newtons (default: its value at T)
``overshoot@T[:F]`` the force reads F newtons (default 1.2 x the configured force limit)
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import select
import socket
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydrocli.daq import protocol as P
from hydrocli.daq.target import Plant, sensor_noise

__all__ = ["FaultSpec", "parse_fault", "Device", "run_link", "serve", "run_emulator"]

IDENTITY = "hydrocli daq-emulator (nonlinear plant)"
MAX_RATE = 5000.0
KINDS = {
    "drop": 10.0,
    "crc": 10.0,
    "stall": None,
    "disconnect": None,
    "stuck": None,
    "overshoot": None,
}


@dataclass(frozen=True)
class FaultSpec:
    """A fault to inject: ``kind`` at time ``at``, with an optional value.

    Parameters
    ----------
    kind : str
        One of :data:`KINDS` (``drop``, ``crc``, ``stall``, ``disconnect``, ``stuck``,
        ``overshoot``).
    at : float
        Time after START when it starts [s].
    arg : float, optional
        Its value (e.g. samples to drop), default per kind.
    """

    kind: str
    at: float
    arg: float | None = None


def parse_fault(text: str) -> FaultSpec:
    """Parse ``KIND@T[:ARG]`` (e.g. ``drop@0.2:5``).

    Parameters
    ----------
    text : str
        The ``--fault`` switch.

    Returns
    -------
    FaultSpec

    Raises
    ------
    ValueError
        Naming the bad part and the known kinds.
    """
    kind, _, rest = text.strip().partition("@")
    if kind not in KINDS:
        raise ValueError(f"unknown fault {kind!r} (known: {', '.join(KINDS)}; e.g. 'stall@0.2')")
    at, _, arg = rest.partition(":")
    try:
        t = float(at) if at else 0.0
        a = float(arg) if arg else KINDS[kind]
    except ValueError:
        raise ValueError(f"fault {text!r}: expected KIND@SECONDS[:VALUE]") from None
    if t < 0 or (a is not None and not math.isfinite(a)):
        raise ValueError(f"fault {text!r}: time must be >= 0 and the value finite")
    return FaultSpec(kind, t, a)


class Device:
    """The device side of the protocol (what firmware on a DAQ board would do).

    Parameters
    ----------
    plant : Plant
        The plant the device "measures" (reset at every START).
    rng : numpy.random.Generator
        Sensor noise source.
    force_noise, pressure_noise : float
        Noise standard deviations [N], [Pa].
    faults : sequence of FaultSpec
        Faults to inject in every run.
    identity : str
        What IDENT reports (vendor, model, firmware).
    max_rate : float
        Highest sample rate IDENT reports and CONFIGURE accepts [Hz].
    """

    def __init__(
        self,
        plant: Plant,
        rng: np.random.Generator,
        force_noise: float = 0.0,
        pressure_noise: float = 0.0,
        faults: tuple[FaultSpec, ...] = (),
        identity: str = IDENTITY,
        max_rate: float = MAX_RATE,
    ):
        self.plant, self.rng = plant, rng
        self.noise = (float(force_noise), float(pressure_noise))
        self.faults, self.identity, self.max_rate = tuple(faults), identity, max_rate
        plant.advance(0.0, 1e-4)  # load the compiled integrator now, not at the first tick
        plant.reset()
        self.decoder = P.Decoder()
        self.cfg: P.Configure | None = None
        self.streaming = self.disconnected = self.stalled = self.safe = False
        self._seq = 0
        self.k, self.u, self.cmd_ref, self.last_cmd_k = 0, 0.0, -1, 0
        self._budget: dict[str, float] = {}

    @property
    def period(self) -> float:
        """Sample period [s] (infinite until configured)."""
        return 1.0 / self.cfg.rate if self.cfg else math.inf

    @property
    def c(self) -> P.Configure:
        """The configuration (only used once CONFIGURE has been accepted)."""
        if self.cfg is None:
            raise RuntimeError("device not configured")
        return self.cfg

    # ----------------------------------------------------------------- host -> device
    def handle(self, data: bytes) -> bytes:
        """Process bytes from the host; return the bytes to send back.

        Parameters
        ----------
        data : bytes
            Bytes received from the host (any framing boundaries).

        Returns
        -------
        bytes
            Reply frames (IDENT, ACK, NACK, ...), possibly empty.
        """
        frames, _ = self.decoder.feed(data)
        return b"".join(self._on_frame(f) for f in frames)

    def _on_frame(self, f: P.Frame) -> bytes:
        try:
            msg = P.decode(f)
        except ValueError:
            known = f.type in {m.value for m in P.MsgType}
            reason = P.NackReason.BAD_PAYLOAD if known else P.NackReason.UNKNOWN_TYPE
            return self._send(P.Nack(f.seq, f.type, reason))
        match msg:
            case P.Hello():
                return self._send(P.Ident(P.VERSION, self.max_rate, self.identity))
            case P.Configure():
                return self._configure(f, msg)
            case P.Start():
                if self.cfg is None:
                    return self._send(P.Nack(f.seq, f.type, P.NackReason.NOT_CONFIGURED))
                self._start()
                return self._send(P.Ack(f.seq, f.type))
            case P.Stop():
                self.streaming, self.u = False, 0.0
                return self._send(P.Ack(f.seq, f.type))
            case P.Valve():
                if self.streaming and not self.safe:
                    lim = self.c.valve_limit
                    self.u = min(max(msg.volts, -lim), lim)
                    self.cmd_ref, self.last_cmd_k = msg.ref_seq, self.k
                return b""
        return self._send(P.Nack(f.seq, f.type, P.NackReason.UNKNOWN_TYPE))

    def _configure(self, f: P.Frame, cfg: P.Configure) -> bytes:
        ok = (
            0 < cfg.rate <= self.max_rate
            and P.Channel.FORCE in cfg.channels
            and cfg.watchdog > 0
            and cfg.valve_limit > 0
        )
        if self.streaming:
            return self._send(P.Nack(f.seq, f.type, P.NackReason.BAD_STATE))
        if not ok:
            return self._send(P.Nack(f.seq, f.type, P.NackReason.BAD_CONFIG))
        self.cfg = cfg
        return self._send(P.Ack(f.seq, f.type))

    def _start(self) -> None:
        self.plant.reset()
        self.state = self.plant.advance(0.0, 0.0)
        self.k, self.u, self.cmd_ref, self.last_cmd_k = 0, 0.0, -1, 0
        self.streaming, self.safe, self.stalled = True, False, False
        self._faulted: set[str] = set()
        self._stuck: float | None = None
        self._budget = {s.kind: s.arg or 0.0 for s in self.faults if s.kind in ("drop", "crc")}

    # ----------------------------------------------------------------- device clock
    def tick(self) -> bytes:
        """One sample period: hold the command, advance the plant, sample, check, send."""
        if not self.streaming:
            return b""
        out = []
        t = self.k * self.period
        if self.k > 0:
            self.state = self.plant.advance(0.0 if self.safe else self.u, self.period)
        if not self.safe and (self.k - self.last_cmd_k) * self.period > self.c.watchdog:
            out.append(
                self._trip(
                    P.FaultCode.WATCHDOG,
                    0.0,
                    f"no valve command within the {self.c.watchdog * 1e3:.0f} ms watchdog",
                )
            )
        values = self._measure(t)
        sample = P.Sample(self.k, t, self.cmd_ref, 0.0 if self.safe else self.u, values)
        self.cmd_ref = -1
        frame = self._send(sample)
        out.insert(0, self._inject(t, frame))
        out.append(self._check_limits(values))
        self.k += 1
        return b"" if self.stalled else b"".join(out)

    def _measure(self, t: float) -> tuple[float, ...]:
        s = self.state
        n = sensor_noise(self.rng, *self.noise)
        v = [s["force"] + n[0], s["p1"] + n[1], s["p2"] + n[2], s["p_s"] + n[3]]
        for spec in self._active(t, "stuck", "overshoot"):
            if spec.kind == "stuck":
                if self._stuck is None:
                    self._stuck = v[0] if spec.arg is None else spec.arg
                v[0] = self._stuck
            else:
                v[0] = 1.2 * self.c.force_limit if spec.arg is None else spec.arg
        chans = self.c.channels
        return tuple(v[c] for c in P.ALL_CHANNELS if c in chans)

    def _check_limits(self, values: tuple[float, ...]) -> bytes:
        if self.safe:
            return b""
        if abs(values[0]) > self.c.force_limit:
            return self._trip(
                P.FaultCode.FORCE_LIMIT,
                values[0],
                f"force {values[0]:.0f} N beyond {self.c.force_limit:.0f} N",
            )
        for p in values[1:]:
            if p > self.c.pressure_limit:
                return self._trip(
                    P.FaultCode.PRESSURE_LIMIT,
                    p,
                    f"pressure {p / 1e6:.2f} MPa beyond {self.c.pressure_limit / 1e6:.2f} MPa",
                )
        return b""

    def _trip(self, code: P.FaultCode, value: float, text: str) -> bytes:
        self.safe, self.u = True, 0.0  # safe state: valve 0 V until the next START
        return self._send(P.Fault(int(code), float(value), text))

    def _inject(self, t: float, frame: bytes) -> bytes:
        for spec in self._active(t, "stall", "disconnect"):
            self.stalled = True
            self.disconnected |= spec.kind == "disconnect"
        for spec in self._active(t, "drop", "crc"):
            if self._budget.get(spec.kind, 0) > 0:
                self._budget[spec.kind] -= 1
                return (
                    b"" if spec.kind == "drop" else frame[:-2] + bytes(b ^ 0xFF for b in frame[-2:])
                )
        return frame

    def _active(self, t: float, *kinds: str) -> list[FaultSpec]:
        return [s for s in self.faults if s.kind in kinds and t >= s.at - 1e-12]

    def _send(self, msg: P.Message) -> bytes:
        seq, self._seq = self._seq, (self._seq + 1) & 0xFFFF
        return P.encode(msg, seq)


# --------------------------------------------------------------------------- real time
class _Link:
    """A non-blocking byte link (pty master fd or TCP socket) with an output buffer."""

    def __init__(self, fd: int = -1, sock: socket.socket | None = None):
        self.fd, self.sock, self.out = fd, sock, b""
        if sock is not None:
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        else:
            os.set_blocking(fd, False)

    def fileno(self) -> int:
        return self.sock.fileno() if self.sock is not None else self.fd

    def read(self) -> bytes | None:
        """Bytes available (b"" if none); None when the other side has gone."""
        try:
            data = self.sock.recv(4096) if self.sock is not None else os.read(self.fd, 4096)
        except (BlockingIOError, InterruptedError):
            return b""
        except OSError as exc:
            return None if exc.errno in (errno.EIO, errno.ECONNRESET) else b""
        return data if data or self.sock is None else None

    def write(self, data: bytes) -> None:
        self.out += data
        if len(self.out) > 1 << 16:  # host not reading: drop the oldest, like a full FIFO
            self.out = self.out[-(1 << 16) :]
        try:
            n = self.sock.send(self.out) if self.sock is not None else os.write(self.fd, self.out)
            self.out = self.out[n:]
        except (BlockingIOError, InterruptedError):
            pass

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.sock.close() if self.sock is not None else os.close(self.fd)


def run_link(
    link: _Link,
    device: Device,
    clock: Callable[[], float] = time.perf_counter,
    should_stop: Callable[[], bool] = lambda: False,
) -> str:
    """Serve one connected host in real time until it leaves or a disconnect fault fires.

    Parameters
    ----------
    link : _Link
        The connected pty or socket.
    device : Device
        The emulated device.
    clock : callable, optional
        Wall clock [s] the sample ticks follow.
    should_stop : callable, optional
        Polled between ticks; True ends the session (tests).

    Returns
    -------
    str
        Why the session ended.
    """
    next_tick: float | None = None
    while not should_stop():
        now = clock()
        wait = 0.05 if next_tick is None else max(0.0, next_tick - now)
        ready, _, _ = select.select([link], [], [], wait)
        if ready:
            data = link.read()
            if data is None:
                return "host disconnected"
            if data:
                link.write(device.handle(data))
        if not device.streaming:
            next_tick = None
            continue
        now = clock()
        if next_tick is None:
            next_tick = now
        if now >= next_tick:
            link.write(device.tick())
            next_tick += device.period
            late = clock() - next_tick
            if late > device.period:
                # Descheduled by the OS for more than a period: pause the device clock (its
                # plant runs on ticks, so it simply waits) instead of bursting the missed ticks
                # faster than any host could answer them.
                next_tick += math.ceil(late / device.period) * device.period
        if device.disconnected:
            return "disconnect fault"
    return "stopped"


def serve(
    device: Device,
    *,
    pty: bool = False,
    tcp: str | None = None,
    announce: Callable[[str], None] = print,
    should_stop: Callable[[], bool] = lambda: False,
) -> None:
    """Run the emulator over a pty or a TCP socket until killed.

    Parameters
    ----------
    device : Device
    pty : bool
        Open a pseudo-terminal and announce the path of its device end.
    tcp : str, optional
        ``HOST:PORT`` to listen on (port 0 = any free port); announces ``socket://HOST:PORT``.
    announce : callable
        Receives the one line a host needs to connect.
    should_stop : callable
        Polled a few times a second; True ends the service (tests, embedding).
    """
    if pty:
        master, slave = os.openpty()
        tty.setraw(slave)  # no echo, no line discipline: a byte pipe like a USB CDC port
        announce(os.ttyname(slave))
        link = _Link(fd=master)
        try:
            run_link(link, device, should_stop=should_stop)
        finally:
            link.close()
            os.close(slave)
        return
    host, _, port = (tcp or "127.0.0.1:0").rpartition(":")
    with socket.create_server((host or "127.0.0.1", int(port))) as server:
        h, p = server.getsockname()[:2]
        announce(f"socket://{h}:{p}")
        server.settimeout(0.2)
        while not (device.disconnected or should_stop()):
            try:
                conn, _ = server.accept()
            except TimeoutError:
                continue
            link = _Link(sock=conn)
            try:
                run_link(link, device, should_stop=should_stop)
            finally:
                device.streaming = False
                link.close()


def run_emulator(
    bench: Any,
    *,
    pty: bool = False,
    tcp: str | None = None,
    faults: list[str] | tuple[str, ...] = (),
    seed: int = 0,
    force_noise: float | None = None,
    pressure_noise: float = 0.0,
    announce: Callable[[str], None] = print,
) -> None:
    """Build a :class:`Device` on the nonlinear plant of ``bench`` and :func:`serve` it.

    Parameters
    ----------
    bench : hydrocli.manifest.Bench
        The bench whose plant the device measures.
    pty : bool, optional
        Serve on a new pseudo-terminal (its path is announced).
    tcp : str, optional
        Serve on ``HOST:PORT`` instead.
    faults : sequence of str, optional
        ``--fault`` switches, ``KIND@T[:ARG]``.
    seed : int, optional
        Seed of the sensor noise.
    force_noise : float, optional
        Force noise standard deviation [N] (default ``bench.sensor.noise``).
    pressure_noise : float, optional
        Pressure noise standard deviation [Pa].
    announce : callable, optional
        Receives the one-line "listening on ..." message.

    Raises
    ------
    InputError
        For a bad fault switch or link choice (one line naming it).
    """
    from hydrocli.errors import InputError
    from hydrocli.plant.context import plant_params
    from hydrocli.plant.nonlinear import NonlinearPlant

    if pty == bool(tcp):
        raise InputError("daq-emulator: give exactly one of --pty or --tcp HOST:PORT")
    if tcp and not tcp.rpartition(":")[2].isdigit():
        raise InputError(f"daq-emulator: --tcp {tcp!r}: expected HOST:PORT, e.g. 127.0.0.1:5555")
    try:
        specs = tuple(parse_fault(f) for f in faults)
    except ValueError as exc:
        raise InputError(f"daq-emulator: --fault: {exc}") from None
    noise = bench.sensor.noise if force_noise is None else force_noise
    device = Device(
        NonlinearPlant(plant_params(bench)),
        np.random.default_rng(seed),
        noise,
        pressure_noise,
        specs,
    )
    try:
        serve(device, pty=pty, tcp=tcp, announce=announce)
    except OSError as exc:
        raise InputError(f"daq-emulator: cannot open the link: {exc}") from None
