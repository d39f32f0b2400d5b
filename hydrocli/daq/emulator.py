"""``hydrocli daq-emulator``'s device: the hydrocli protocol (v1 and v2) on the nonlinear
plant, with switches that inject faults (``KIND@T[:ARG]``, :data:`KINDS`; docs/daq-protocol.md
section 8).

:class:`Device` is bytes in, bytes out, one :meth:`Device.tick` per sample period, so it is
deterministic and tested without a port (:mod:`hydrocli.daq.emulator_link` runs it in real
time).  Device-run closes the loop on the setpoint table with the compiled kernel the simulator
target runs.  A device **overrun** is a tick whose computation (CPU time of the emulator
thread, not the plant model) exceeds the period reproducibly: a slow tick is re-timed
:data:`RETIMES` times, and one within the period at any re-timing is *interference* (CPU time
the machine charged to the thread), counted apart.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from hydrocli.control import kernels
from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID
from hydrocli.daq import protocol as P
from hydrocli.daq.target import Plant, device_limits, device_step, sensor_noise

__all__ = [
    "FaultSpec",
    "parse_fault",
    "Device",
]

IDENTITY = "hydrocli daq-emulator (nonlinear plant)"
MAX_RATE = 5000.0
BUFFER = 4096  # samples the device holds while the host does not read (4.1 s at 1 kHz)
PROFILE_CAPACITY = 1 << 20  # setpoints the device's table holds (17 min at 1 kHz)
#: Times a tick over the period is re-timed; an overrun is over the period every time (the
#: machine's CPU-time jumps come in bursts, and one may span the first re-timing).
RETIMES = 3
#: Fault kinds and their default argument.
KINDS: dict[str, float | None] = {
    "drop": 10.0,  # N SAMPLE frames not sent
    "crc": 10.0,  # N SAMPLE frames with a corrupted CRC
    "stall": None,  # nothing sent any more
    "disconnect": None,  # link closed
    "stuck": None,  # force stuck at V (default its value at T)
    "overshoot": None,  # force reads F (default 1.2 x force_limit)
    "garbage": 64.0,  # N garbage bytes (with fake sync patterns) before the next frame
    "truncate": 3.0,  # N SAMPLE frames cut in half
    "fakelen": 3.0,  # N SAMPLE frames whose length field is another plausible length
    "nan": 1.0,  # pressure channel ARG (1 p1, 2 p2, 3 p_s) reads NaN
    "range": -5e6,  # p1 reads ARG Pa (default -5 MPa: out of range)
    "fault": 4.0,  # the device reports FAULT ARG (4 sensor, 5 overrun, 6 internal), latches
    "slowclock": 0.5,  # the device ticks at ARG x the configured rate (stamps tell the truth)
    "loss": 0.5,  # a fraction ARG of SAMPLE frames lost (0.5: every other one; 1: all)
    "nack-hello": None,  # NACK every HELLO (bad version)
    "short-ident": None,  # IDENT with a 3-byte payload
    "version": 3.0,  # IDENT claims protocol version ARG
    "nack-valve": None,  # NACK the first VALVE after T (bad payload)
    "slow": 3.0,  # N ticks whose computation takes 1.5 periods (device overruns)
    "lostfault": 4.0,  # the device trips with FAULT ARG and latches, the FAULT frame is lost
    "table": 300.0,  # the device keeps only ARG setpoints of what it is sent, silently
    "caps": 7.0,  # IDENT capability bits ARG (1 PID, 2 BP-PID, 4 setpoint table)
}


@dataclass(frozen=True)
class FaultSpec:
    """A fault to inject: ``kind`` (:data:`KINDS`) from ``at`` [s] after START, with ``arg``."""

    kind: str
    at: float
    arg: float | None = None


def parse_fault(text: str) -> FaultSpec:
    """Parse ``KIND@T[:ARG]`` (e.g. ``drop@0.2:5``); ``KIND`` alone means ``KIND@0``."""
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


def _controller(msg: P.PidGains | P.BppidWeights, period: float, limit: float) -> Any:
    """The downloaded controller, built with the simulator target's code."""
    a = min(max(msg.alpha, 0.0), 0.999999)
    tf = a * period / (1.0 - a)  # alpha = T_f / (T_f + T_s)
    out = min(msg.output_limit, limit)
    if isinstance(msg, P.PidGains):
        return PID(msg.kp, msg.ki, msg.kd, period, out, tf, delay=msg.delay)
    h = msg.hidden
    lo, hi = np.array(msg.lo), np.array(msg.lo) + np.array(msg.span)
    weights = {
        "W1": np.reshape(msg.W1, (h, 4)),
        "b1": np.array(msg.b1),
        "W2": np.reshape(msg.W2, (3, h)),
        "b2": np.array(msg.b2),
    }
    return BPPID(
        period,
        h,
        (lo[0], hi[0]),
        (lo[1], hi[1]),
        (lo[2], hi[2]),
        output_limit=out,
        derivative_filter=tf,
        signal_scale=msg.signal_scale,
        weights=weights,
        learning=False,
        delay=msg.delay,
    )


def _valid_controller(msg: P.PidGains | P.BppidWeights) -> bool:
    nums = [v for v in msg.__dict__.values() if isinstance(v, float)]
    if isinstance(msg, P.BppidWeights):
        nums += [*msg.lo, *msg.span, *msg.W1, *msg.b1, *msg.W2, *msg.b2]
        gains_ok = min(msg.lo) >= 0 and min(msg.span) > 0
    else:
        gains_ok = min(msg.kp, msg.ki, msg.kd) >= 0
    return (
        all(math.isfinite(v) for v in nums)
        and gains_ok
        and msg.output_limit > 0
        and 0 <= msg.alpha < 1
        and msg.sensor_gain > 0
        and msg.delay in (0, 1)
    )


def _warm_kernels() -> None:
    """Load the compiled controller kernel now, not at the first tick (an overrun)."""
    cp, cs, w, vel = kernels.pack(PID(1.0, 0.0, 0.0, 1.0))
    kernels.controller_step(cp, cs, w, vel, np.zeros(1), 0.0, 0.0)


class Device:
    """The device side of the protocol (what firmware on a DAQ board would do).

    The plant is reset at every START; noise std in [N], [Pa]; ``max_version`` 1 emulates a v1
    device.  A tick's computation is timed on ``cpu_clock`` (the thread's CPU time), so being
    descheduled is not an overrun.  ``on_run_end`` receives :meth:`run_stats` when a run ends.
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
        max_version: int = P.VERSION,
        buffer: int = BUFFER,
        cpu_clock: Callable[[], float] = time.thread_time,
        on_run_end: Callable[[dict[str, Any]], None] | None = None,
    ):
        self.plant, self.rng = plant, rng
        self.noise = (float(force_noise), float(pressure_noise))
        self.faults, self.identity, self.max_rate = tuple(faults), identity, max_rate
        self.max_version, self.buffer = int(max_version), int(buffer)
        plant.advance(0.0, 1e-4)  # load the compiled integrator now, not at the first tick
        plant.reset()
        _warm_kernels()
        self.cpu_clock, self.on_run_end = cpu_clock, on_run_end
        self.decoder = P.Decoder()
        self.cfg: P.Configure | None = None
        self.version = 1
        self.streaming = self.disconnected = self.stalled = self.safe = False
        self.mode = P.StartMode.HOST_RUN
        self.download: P.PidGains | P.BppidWeights | None = None
        self.controller: Any = None
        self.table = np.zeros(0)
        self.table_len = 0
        self._seq = 0
        self.k, self.u, self.cmd_ref, self.last_cmd_k, self.last_host_k = 0, 0.0, -1, 0, 0
        self.overruns = self.runs = 0
        self._budget: dict[str, float] = {}
        self._faulted: set[str] = set()
        self._packed: tuple[np.ndarray, ...] = ()
        self._interfered = 0  # ticks slow once but not when re-timed (the machine's)
        self._latency: list[float] = []  # per tick: how late the emulator woke [s]
        self._compute: list[float] = []  # per tick: the device's computation (CPU) [s]

    @property
    def period(self) -> float:
        """The configured sample period [s]."""
        return 1.0 / self.cfg.rate if self.cfg else math.inf

    @property
    def tick_interval(self) -> float:
        """The device's actual tick interval [s] (longer than the period with ``slowclock``)."""
        slow = self._first("slowclock")
        return self.period / slow.arg if slow and slow.arg else self.period

    @property
    def c(self) -> P.Configure:
        """The configuration (only used once CONFIGURE has been accepted)."""
        if self.cfg is None:
            raise RuntimeError("device not configured")
        return self.cfg

    # ----------------------------------------------------------------- host -> device
    def handle(self, data: bytes) -> bytes:
        """Process bytes from the host (any framing boundaries); the reply frames."""
        frames, _ = self.decoder.feed(data)
        return b"".join(self._on_frame(f) for f in frames)

    def _on_frame(self, f: P.Frame) -> bytes:
        self.last_host_k = self.k  # any valid frame shows the host is alive
        try:
            msg = P.decode(f)
        except ValueError:
            known = f.type in {m.value for m in P.MsgType}
            reason = P.NackReason.BAD_PAYLOAD if known else P.NackReason.UNKNOWN_TYPE
            return self._nack(f, reason)
        match msg:
            case P.Hello():
                return self._hello(f, msg)
            case P.Configure():
                return self._configure(f, msg)
            case P.Start():
                return self._start_cmd(f, msg)
            case P.Stop():
                self.end_run()
                self.streaming, self.u = False, 0.0
                return self._ack(f)  # also when idle: STOP is always safe to send
            case P.PidGains() | P.BppidWeights():
                return self._load(f, msg)
            case P.Setpoints():
                return self._setpoints(f, msg)
            case P.Heartbeat():
                return b""
            case P.Valve():
                return self._valve(f, msg)
        return self._nack(f, P.NackReason.UNKNOWN_TYPE)  # a device -> host type

    def _hello(self, f: P.Frame, msg: P.Hello) -> bytes:
        if self._first("nack-hello"):
            return self._nack(f, P.NackReason.BAD_VERSION)
        if self._first("short-ident"):
            return self._send_raw(P.MsgType.IDENT, b"\x01\x00\x00")
        if msg.version < 1:
            return self._nack(f, P.NackReason.BAD_VERSION)
        self.version = min(msg.version, self.max_version)
        claim = self._first("version")
        version = int(claim.arg) if claim and claim.arg else self.version
        caps = 0
        if self.version >= 2:
            claimed = self._first("caps")
            caps = sum(1 << b for b in P.Capability) if claimed is None else int(claimed.arg or 0)
        ident = P.Ident(version, self.max_rate, self.identity, caps, self.buffer, PROFILE_CAPACITY)
        return self._send(ident)

    def _configure(self, f: P.Frame, cfg: P.Configure) -> bytes:
        values = (cfg.rate, cfg.force_limit, cfg.pressure_limit, cfg.valve_limit)
        ok = (
            all(math.isfinite(v) for v in values)
            and 0 < cfg.rate <= self.max_rate
            and P.Channel.FORCE in cfg.channels
            and cfg.watchdog > 0
            and cfg.valve_limit > 0
            and cfg.force_limit > 0
            and cfg.pressure_limit > 0
        )
        if self.streaming:
            return self._nack(f, P.NackReason.BAD_STATE)
        if not ok:
            return self._nack(f, P.NackReason.BAD_CONFIG)
        self.cfg = cfg
        return self._ack(f)

    def _start_cmd(self, f: P.Frame, msg: P.Start) -> bytes:
        if self.cfg is None:
            return self._nack(f, P.NackReason.NOT_CONFIGURED)
        if self.streaming:
            return self._nack(f, P.NackReason.BAD_STATE)
        if msg.mode == P.StartMode.DEVICE_RUN:
            if self.version < 2 or self.download is None or self.table_len == 0:
                return self._nack(f, P.NackReason.NOT_CONFIGURED)
        elif msg.mode != P.StartMode.HOST_RUN:
            return self._nack(f, P.NackReason.BAD_PAYLOAD)
        self._start(P.StartMode(msg.mode))
        return self._ack(f)

    def _load(self, f: P.Frame, msg: P.PidGains | P.BppidWeights) -> bytes:
        if self.version < 2:
            return self._nack(f, P.NackReason.UNKNOWN_TYPE)
        if self.streaming:
            return self._nack(f, P.NackReason.BAD_STATE)
        if not _valid_controller(msg):
            return self._nack(f, P.NackReason.BAD_PAYLOAD)
        self.download = msg
        return self._ack(f)

    def _setpoints(self, f: P.Frame, msg: P.Setpoints) -> bytes:
        end = msg.first + len(msg.values)
        if self.version < 2:
            return self._nack(f, P.NackReason.UNKNOWN_TYPE)
        if msg.first > self.table_len or end > PROFILE_CAPACITY:
            return self._nack(f, P.NackReason.BAD_PAYLOAD)  # a gap, or beyond the table
        if not msg.values and msg.first == 0:  # clears the table (never while streaming)
            if self.streaming:
                return self._nack(f, P.NackReason.BAD_STATE)
            self.table_len = 0
            return self._ack(f)
        if not all(math.isfinite(v) for v in msg.values):
            return self._nack(f, P.NackReason.BAD_PAYLOAD)
        short = self._first("table")
        if short is not None and end > int(short.arg or 0):  # the faulty device's silent cut
            keep = max(0, int(short.arg or 0) - msg.first)
            msg = P.Setpoints(msg.first, msg.values[:keep])
            end = msg.first + len(msg.values)
        if self.table.size < end:
            grown = np.zeros(max(end, 2 * self.table.size, 1024))
            grown[: self.table.size] = self.table
            self.table = grown
        self.table[msg.first : end] = msg.values
        self.table_len = max(self.table_len, end)
        return self._ack(f)

    def _valve(self, f: P.Frame, msg: P.Valve) -> bytes:
        if not math.isfinite(msg.volts):
            return self._nack(f, P.NackReason.BAD_PAYLOAD)  # never applied
        if self.streaming and self._active_once("nack-valve"):
            return self._nack(f, P.NackReason.BAD_PAYLOAD)
        if self.streaming and not self.safe and self.mode == P.StartMode.HOST_RUN:
            lim = self.c.valve_limit
            self.u = min(max(msg.volts, -lim), lim)
            self.cmd_ref, self.last_cmd_k = msg.ref_seq, self.k
        return b""  # VALVE is never acknowledged; ignored while stopped, latched or device-run

    def _start(self, mode: P.StartMode) -> None:
        self.plant.reset()
        self.state = self.plant.advance(0.0, 0.0)
        self.k, self.u, self.cmd_ref, self.last_cmd_k, self.last_host_k = 0, 0.0, -1, 0, 0
        self.streaming, self.safe, self.stalled, self.mode = True, False, False, mode
        self.overruns = 0
        self.runs += 1
        self._faulted = set()
        self._stuck: float | None = None
        self._budget = {s.kind: s.arg or 0.0 for s in self.faults if s.kind in _BUDGETED}
        self._latency, self._compute = [], []
        self._interfered = 0
        self.controller, self._packed = None, ()
        if mode == P.StartMode.DEVICE_RUN and self.download is not None:
            self.controller = _controller(self.download, self.period, self.c.valve_limit)
            self._packed = (*kernels.pack(self.controller), np.zeros(max(1, self._hidden())))

    def _hidden(self) -> int:
        return self.download.hidden if isinstance(self.download, P.BppidWeights) else 0

    def end_run(self) -> None:
        """End the current run (if any): hand :meth:`run_stats` to ``on_run_end``."""
        if self.streaming and self.on_run_end is not None and self._compute:
            self.on_run_end(self.run_stats())
        self._latency, self._compute = [], []

    def run_stats(self) -> dict[str, Any]:
        """Timing of the run so far: the device's overruns (and computation CPU time [s]),
        ticks ``interfered`` with, and the emulator's own wake-up latency [s]; ``late_ticks``
        woke more than a period late (caught up: not device overruns)."""
        lat = np.asarray(self._latency or [0.0])
        comp = np.asarray(self._compute or [0.0])
        return {
            "ticks": len(self._compute),
            "rate": 1.0 / self.period if self.cfg else 0.0,
            "mode": "device" if self.mode == P.StartMode.DEVICE_RUN else "host",
            "overruns": self.overruns,
            "interfered": self._interfered,
            "compute_p99": float(np.percentile(comp, 99)),
            "compute_max": float(comp.max()),
            "latency_p50": float(np.percentile(lat, 50)),
            "latency_p99": float(np.percentile(lat, 99)),
            "latency_max": float(lat.max()),
            "late_ticks": int((lat > self.tick_interval).sum()),
        }

    # ----------------------------------------------------------------- device clock
    def tick(self, stamp: float | None = None, latency: float = 0.0) -> bytes:
        """One sample period: hold the command, advance the plant, sample, check; the frames.

        ``stamp`` is the device clock at this tick [s since START] (default the ideal ``k``
        periods); ``latency`` how late the emulator woke for it [s].
        """
        if not self.streaming:
            return b""
        out = []
        dt = self.tick_interval
        t = self._time()  # the tick's time on the device's timer: faults are scheduled on it
        stamp = t if stamp is None else float(stamp)  # what the clock read: the timestamp
        held = 0.0 if self.safe else self.u  # what the valve held over the period just ended
        if self.k > 0:
            self.state = self.plant.advance(held, dt)  # physics: not the device's computation
        c0 = self.cpu_clock()
        out.append(self._watchdog())
        values = self._measure(t)
        trip = self._check_limits(values)
        sample: P.Sample | P.DSample
        if self.mode == P.StartMode.DEVICE_RUN:
            sample = self._control(stamp, values)
        else:
            sample = P.Sample(self.k, stamp, self.cmd_ref, held, values)
            self.cmd_ref = -1
        out.insert(0, self._inject(t, self._send(sample)))
        out.append(trip)  # the SAMPLE that showed the trip comes first, then the FAULT
        out.append(self._forced_fault(t))
        slow = self._slow_computation(c0)
        compute = self.cpu_clock() - c0
        if compute > self.period:  # reproducible, or CPU time the machine charged to us?
            if min(self._replay(sample, slow) for _ in range(RETIMES)) > self.period:
                self.overruns += 1  # reported from the next DSAMPLE on
            else:
                self._interfered += 1
        self._latency.append(float(latency))
        self._compute.append(compute)
        self.k += 1
        return b"" if self.stalled else b"".join(out)

    def _slow_computation(self, c0: float) -> float:
        """``slow`` fault: this tick's computation takes 1.5 periods of CPU (busy); returns
        the CPU time the fault adds to the tick's work (0 without it)."""
        for _ in self._active(self._time(), "slow"):
            if self._budget.get("slow", 0) > 0:
                self._budget["slow"] -= 1
                while self.cpu_clock() - c0 < 1.5 * self.period:
                    pass
                return 1.5 * self.period
        return 0.0

    def _replay(self, sample: P.Sample | P.DSample, slow: float) -> float:
        """CPU time of the tick's work done again: the controller step on a copy of its
        state, the framing, and any injected slow work.  A computation that is really slow
        is slow again; a one-off excess was the machine's (interrupts, hypervisor exits
        charged to the thread's CPU time)."""
        c0 = self.cpu_clock()
        if self._packed:
            cp, cs, w, vel, scratch = self._packed
            r = sample.setpoint if isinstance(sample, P.DSample) else 0.0
            kf = self.download.sensor_gain if self.download else 1.0
            y = sample.values[0] if sample.values else 0.0
            kernels.controller_step(cp, cs.copy(), w.copy(), vel.copy(), scratch, r * kf, y * kf)
        P.encode(sample, 0, self.version)
        while self.cpu_clock() - c0 < slow:
            pass
        return self.cpu_clock() - c0

    def _time(self) -> float:
        """The device's timestamp of this tick (its own clock: slow with ``slowclock``)."""
        return self.k * self.tick_interval

    def _control(self, t: float, values: tuple[float, ...]) -> P.DSample:
        """The device-run loop: controller output from this tick's reading and setpoint."""
        held = self.k >= self.table_len
        r = float(self.table[min(self.k, self.table_len - 1)])
        kf = self.download.sensor_gain if self.download else 1.0
        if self.safe or not self._packed:
            self.u, gains = 0.0, (0.0, 0.0, 0.0)
        else:
            self.u, gains = device_step(self._packed, r, values[0], kf, self.c.valve_limit)
        flags = (P.FLAG_SAFE if self.safe else 0) | (P.FLAG_HELD if held else 0)
        return P.DSample(self.k, t, r, self.u, gains, flags, self.overruns, values)

    def _watchdog(self) -> bytes:
        if self.safe:
            return b""
        if self.mode == P.StartMode.DEVICE_RUN:
            since, what = self.last_host_k, "host frame"
        else:
            since, what = self.last_cmd_k, "valve command"
        if (self.k - since) * self.period > self.c.watchdog:
            text = f"no {what} within the {self.c.watchdog * 1e3:.0f} ms watchdog"
            return self._trip(P.FaultCode.WATCHDOG, 0.0, text)
        return b""

    def _measure(self, t: float) -> tuple[float, ...]:
        s = self.state
        n = sensor_noise(self.rng, *self.noise)
        v = [s["force"] + n[0], s["p1"] + n[1], s["p2"] + n[2], s["p_s"] + n[3]]
        for spec in self._active(t, "stuck", "overshoot", "nan", "range"):
            if spec.kind == "stuck":
                if self._stuck is None:
                    self._stuck = v[0] if spec.arg is None else spec.arg
                v[0] = self._stuck
            elif spec.kind == "overshoot":
                v[0] = 1.2 * self.c.force_limit if spec.arg is None else spec.arg
            elif spec.kind == "nan":
                v[min(3, max(1, int(spec.arg or 1)))] = math.nan
            else:
                v[1] = spec.arg if spec.arg is not None else -5e6
        chans = self.c.channels
        return tuple(v[c] for c in P.ALL_CHANNELS if c in chans)

    def _check_limits(self, values: tuple[float, ...]) -> bytes:
        fault = None if self.safe else device_limits(self.c, values)
        return b"" if fault is None else self._trip(fault.code, fault.value, fault.text)

    def _forced_fault(self, t: float) -> bytes:
        for spec in self._active(t, "fault", "lostfault"):
            if spec.kind not in self._faulted:
                self._faulted.add(spec.kind)
                code = int(spec.arg or P.FaultCode.SENSOR)
                report = self._trip(code, 0.0, f"injected fault {code}")
                return b"" if spec.kind == "lostfault" else report
        return b""

    def _trip(self, code: int, value: float, text: str) -> bytes:
        self.safe, self.u = True, 0.0  # safe state: valve 0 V until the next START
        return self._send(P.Fault(int(code), float(value), text))

    def _inject(self, t: float, frame: bytes) -> bytes:
        for spec in self._active(t, "stall", "disconnect"):
            self.stalled = True
            self.disconnected |= spec.kind == "disconnect"
        for spec in self._active(t, "loss"):
            every = max(1, round(1.0 / (spec.arg or 0.5)))
            if self.k % every == 0:
                return b""
        for spec in self._active(t, *_COUNTED):
            if self._budget.get(spec.kind, 0) > 0:
                self._budget[spec.kind] -= 1
                return _corrupt(spec.kind, frame, self.rng, spec.arg)
        return frame

    def _active(self, t: float, *kinds: str) -> list[FaultSpec]:
        return [s for s in self.faults if s.kind in kinds and t >= s.at - 1e-12]

    def _active_once(self, kind: str) -> bool:
        if kind in self._faulted or not self._active(self._time(), kind):
            return False
        self._faulted.add(kind)
        return True

    def _first(self, kind: str) -> FaultSpec | None:
        return next((s for s in self.faults if s.kind == kind), None)

    def _ack(self, f: P.Frame) -> bytes:
        return self._send(P.Ack(f.seq, f.type))

    def _nack(self, f: P.Frame, reason: int) -> bytes:
        return self._send(P.Nack(f.seq, f.type, int(reason)))

    def _send(self, msg: P.Message) -> bytes:
        return self._send_raw(msg.TYPE, P.encode_payload(msg))  # a device sends no HELLO

    def _send_raw(self, msg_type: int, payload: bytes) -> bytes:
        seq, self._seq = self._seq, (self._seq + 1) & 0xFFFF
        return P.encode_frame(msg_type, seq, payload, self.version)


_COUNTED = ("drop", "crc", "garbage", "truncate", "fakelen")
_BUDGETED = (*_COUNTED, "slow")


def _corrupt(kind: str, frame: bytes, rng: np.random.Generator, arg: float | None) -> bytes:
    if kind == "drop":
        return b""
    if kind == "crc":
        return frame[:-2] + bytes(b ^ 0xFF for b in frame[-2:])
    if kind == "truncate":
        return frame[: len(frame) // 2]
    if kind == "fakelen":  # another length the type allows: only the CRCs can tell
        fake = bytearray(frame)
        length = int.from_bytes(fake[5:7], "little")
        fake[5:7] = (length - 4 if length > 20 else length + 4).to_bytes(2, "little")
        return bytes(fake)
    junk = bytearray(rng.integers(0, 256, 64, dtype=np.uint8).tobytes())
    junk[10:13] = b"\xa5\x5a\x30"  # a fake sync + SAMPLE type inside the garbage
    return bytes(junk) + frame  # garbage, once per budget unit (64 B)
