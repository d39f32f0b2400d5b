"""The closed loop on a bench target, its safety interlocks and its incremental recording.

Every sample is checked against the :class:`Interlocks` and the host watchdog; rows go to a
*sink* every ``block`` samples.  On any trip, device fault, lost link, Ctrl-C or SIGTERM the
loop puts the target in its safe state (valve 0 V, stream stopped), saves the rows recorded so
far, closes the sink ``aborted`` with the reason and raises :class:`~hydrocli.errors.DAQError`
(exit 5), or :class:`~hydrocli.errors.Interrupted` (exit 130) for a signal, in one line.
"""

from __future__ import annotations

import collections
import contextlib
import math
import signal
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hydrocli.control import kernels
from hydrocli.control.closed_loop import _has_kernel
from hydrocli.control.pid import DiscreteController
from hydrocli.daq.messages import FLAG_HELD, FLAG_SAFE
from hydrocli.daq.recording import NullSink
from hydrocli.daq.target import DAQFault, Reading, StreamStalled
from hydrocli.errors import DAQError, EnvironmentFailure, HydroError, InterlockTrip, Interrupted
from hydrocli.outputs import RecordingSink, Target

__all__ = [
    "Interlocks",
    "LoopResult",
    "stop_on_signals",
    "run_loop",
    "samples_kept",
]

#: Recorded columns: name -> (dtype, units, description).
COLUMNS: dict[str, tuple[str, str, str]] = {
    "t": ("f8", "s", "device time since start"),
    "seq": ("i8", "", "device sample sequence number"),
    "cmd_seq": ("i8", "", "sample whose valve command the device applied (-1 none)"),
    "command": ("f8", "N", "force command r"),
    "force": ("f8", "N", "measured force y"),
    "error": ("f8", "N", "tracking error r - y"),
    "valve": ("f8", "V", "valve command sent (controller output u)"),
    "valve_applied": ("f8", "V", "valve command the device applied over the last period"),
    "kp": ("f8", "", "controller gain Kp at this sample"),
    "ki": ("f8", "", "controller gain Ki at this sample"),
    "kd": ("f8", "", "controller gain Kd at this sample"),
    "p1": ("f8", "Pa", "chamber 1 pressure"),
    "p2": ("f8", "Pa", "chamber 2 pressure"),
    "p_s": ("f8", "Pa", "supply pressure"),
    "overrun": ("u1", "", "1 if the previous command reached the device too late"),
    "period": ("f8", "s", "host time between this sample and the previous one"),
    "latency": ("f8", "s", "host time from receiving the sample to sending the command"),
}
HOST_TIMING = ("period", "latency")


@dataclass(frozen=True)
class Interlocks:
    """Host-side safety limits (the device gets the same limits in CONFIGURE)."""

    force_limit: float  # |force| above this trips [N]
    pressure_limit: float  # any pressure above this trips [Pa]
    force_range: float  # sensor range [N]; beyond 1.2 x range the sensor is broken
    sample_timeout: float  # host watchdog: longest wait for a sample [s]
    max_missed: int = 3  # most consecutive samples lost on the link
    stuck_samples: int = 50  # identical force readings, at a large error: a stuck sensor
    stuck_error: float = 200.0  # that "large" tracking error [N]
    max_lost_fraction: float = 0.01  # most lost in all (beyond max_missed), of those expected
    # how far a stamp may be from seq / rate [periods]: earlier means a fast clock; every stamp
    # later over clock_window means a slow one (a single late stamp is jitter)
    clock_tolerance: float = 0.5
    clock_window: float | None = None  # [s]; default 2 x sample_timeout (longer: stalled)
    fault_tail: float = 0.05  # how long the stream is recorded after a device FAULT [s]
    max_late_fraction: float = 0.5  # host-run: most commands late for the next tick ...
    late_after: int = 50  # ... checked from this many samples on
    # host-run: samples with no command applied at 0 V that mean the device latched its safe
    # state and its FAULT report was lost
    latched_samples: int = 5

    @property
    def clock_span(self) -> float:
        """The clock check's window [s]."""
        return self.clock_window if self.clock_window is not None else 2 * self.sample_timeout

    def check(self, s: Reading, r: float, stuck: int) -> str | None:
        """Why this reading (command ``r`` [N], ``stuck`` identical readings so far) must stop
        the run, or None.

        Plausibility comes first: a reading no sensor can give (non-finite, beyond 1.2 x the
        force range, a pressure below -1 MPa) is a broken sensor, not an interlock trip.
        """
        return self._plausible(s) or self._limits(s) or self._stuck(s, r, stuck)

    def tripped(self, s: Reading) -> bool:
        """Whether :meth:`check` stops ``s`` for a limit (an interlock trip), not a sensor."""
        return self._plausible(s) is None and self._limits(s) is not None

    def _plausible(self, s: Reading) -> str | None:
        named = (("force", s.force), ("p1", s.p1), ("p2", s.p2), ("p_s", s.p_s))
        for name, v in named:
            if not math.isfinite(v):
                return f"sensor: {name} reads {v}"
        if abs(s.force) > 1.2 * self.force_range:
            return (
                f"sensor: force reads {s.force:.0f} N, beyond 1.2 x its "
                f"{self.force_range:.0f} N range (broken sensor or wiring)"
            )
        for name, p in named[1:]:
            if p < -1e6:
                return f"sensor: {name} reads {p / 1e6:.2f} MPa (out of range; check wiring)"
        return None

    def _limits(self, s: Reading) -> str | None:
        if abs(s.force) > self.force_limit:
            return (
                f"interlock: force {s.force:.0f} N beyond the +/-{self.force_limit:.0f} N "
                f"limit at t = {s.t:.3f} s"
            )
        for name, p in (("p1", s.p1), ("p2", s.p2), ("p_s", s.p_s)):
            if p > self.pressure_limit:
                return (
                    f"interlock: {name} {p / 1e6:.2f} MPa beyond the "
                    f"{self.pressure_limit / 1e6:.2f} MPa limit at t = {s.t:.3f} s"
                )
        return None

    def _stuck(self, s: Reading, r: float, stuck: int) -> str | None:
        if stuck >= self.stuck_samples:
            return (
                f"sensor: force stuck at {s.force:.1f} N for {stuck} samples while the "
                f"error is {r - s.force:.0f} N"
            )
        return None


@dataclass
class LoopResult:
    """Rows recorded by one run (:data:`COLUMNS`), and its link statistics."""

    data: dict[str, np.ndarray]
    missed: int = 0  # samples lost on the link
    link_errors: dict[str, int] = field(default_factory=dict)  # decoder error counts
    expected: int = 0  # samples the device should have sent (the last seq + 1)

    @property
    def lost_fraction(self) -> float:
        """Lost samples as a fraction of those expected (0 when none were expected)."""
        return self.missed / self.expected if self.expected else 0.0


# --------------------------------------------------------------------------- signals
class _StopFlag:
    reason: str | None = None


@contextlib.contextmanager
def stop_on_signals() -> Iterator[_StopFlag]:
    """Turn SIGINT/SIGTERM into a flag the loop checks once per sample.

    The loop then stops between samples (no half-written frame); a second signal raises
    KeyboardInterrupt at once, in case the loop is stuck.
    """
    flag = _StopFlag()

    def handler(signum: int, frame: Any) -> None:
        if flag.reason is not None:
            raise KeyboardInterrupt
        flag.reason = signal.Signals(signum).name

    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, handler)
    try:
        yield flag
    finally:
        for sig, h in previous.items():
            signal.signal(sig, h)


# --------------------------------------------------------------------------- the loop
class _Rows:
    """Preallocated rows (one float64 row per sample: one assignment, not one per column),
    appended to the sink every ``block`` rows as typed columns."""

    def __init__(self, n: int, names: tuple[str, ...], sink: RecordingSink, group: str, block: int):
        self.names = names
        self.buf = np.zeros((n, len(names)))
        self.units = {c: COLUMNS[c][1] for c in names}
        self.sink, self.group, self.block = sink, group, max(1, block)
        self.n = self.saved = 0

    def add(self, row: tuple[float, ...]) -> None:
        """``row`` in :data:`COLUMNS` order (host-timing columns last, dropped if unused)."""
        self.buf[self.n] = row[: len(self.names)]
        self.n += 1
        if self.n - self.saved >= self.block:
            self.flush()

    def _columns(self, a: int, b: int) -> dict[str, np.ndarray]:
        return {c: self.buf[a:b, j].astype(COLUMNS[c][0]) for j, c in enumerate(self.names)}

    def flush(self) -> None:
        if self.n > self.saved:
            self.sink.append(self.group, self._columns(self.saved, self.n), self.units)
            self.saved = self.n

    def add_rows(self, block: np.ndarray) -> None:
        """Several rows at once (the columns in :data:`COLUMNS` order, no host timing)."""
        for start in range(0, len(block), self.block):
            part = block[start : start + self.block]
            self.buf[self.n : self.n + len(part)] = part[:, : len(self.names)]
            self.n += len(part)
            if self.n - self.saved >= self.block:
                self.flush()

    def data(self) -> dict[str, np.ndarray]:
        return self._columns(0, self.n)


def run_loop(
    target: Target,
    controller: DiscreteController | None,
    command: np.ndarray,
    *,
    K_fF: float,
    interlocks: Interlocks,
    sink: RecordingSink | None = None,
    group: str = "run",
    host_timing: bool = True,
    block: int = 200,
    clock: Callable[[], float] = time.perf_counter,
    on_block: Callable[[int], None] | None = None,
    rate: float | None = None,
    device_run: bool = False,
    heartbeat: float = 0.1,
) -> LoopResult:
    """Run ``controller`` against a configured, started ``target`` for ``len(command)`` samples.

    The controller works in sensor volts (``K_fF`` [V/N], as in the paper); with
    ``device_run`` the device runs the downloaded one (``controller`` None) and the host only
    supervises, records and sends a HEARTBEAT every ``heartbeat`` s.  ``host_timing`` records
    wall-clock ``period`` and ``latency`` (off for the as-fast-as-possible simulator, whose
    artefact is then byte-reproducible).  ``rate`` [Hz] (default the target's configuration)
    is what the device's stamps are checked against.  On a trip, fault, lost link or signal
    the target is made safe, the rows so far saved, and the error says both.
    """
    sink = sink or NullSink()
    names = tuple(c for c in COLUMNS if host_timing or c not in HOST_TIMING)
    rows = _Rows(len(command), names, sink, group, block)
    cfg = getattr(target, "cfg", None)
    run = _Run(
        target,
        controller,
        command,
        K_fF,
        interlocks,
        rows,
        clock,
        on_block,
        rate or (cfg.rate if cfg is not None else None),
        device_run,
        heartbeat,
        host_timing,
    )
    compiled = (
        not host_timing
        and not device_run
        and getattr(target, "compiled", False)
        and _has_kernel(controller)
    )
    with stop_on_signals() as flag:
        try:
            if compiled:
                _compiled_samples(
                    target, controller, command, K_fF, interlocks, rows, flag, on_block
                )
                run.last_seq = rows.n - 1
            else:
                run.samples(flag)
        except BaseException as exc:
            raise _safe_state(exc, flag, run, sink, group) from None
    rows.flush()
    return LoopResult(rows.data(), run.missed, dict(target.link_errors), run.expected)


def _safe_state(
    exc: BaseException, flag: _StopFlag, run: _Run, sink: RecordingSink, group: str
) -> HydroError:
    """An aborted run: the target in its safe state, the rows so far saved, the recording
    closed ``aborted``; the error that says so."""
    if isinstance(exc, DAQFault):
        run.record_tail()  # the device keeps streaming after a trip: record it
    safe = run.target.safe()
    run.rows.flush()
    reason, err = _reason(exc, flag)
    sink.close("aborted", f"{group}: {reason}; safe state: {safe}")
    kept = samples_kept(run.rows.n, sink.where)
    stopped = err(f"{group}: {reason}; safe state: {safe}; {kept}")
    stopped.safe_state = safe  # the bench is safe and the recording closed
    return stopped


def samples_kept(n: int, where: str) -> str:
    """Where a run's ``n`` samples went (``where``: a file, or ``memory``), for its error."""
    if n == 0:
        return "no samples recorded"
    if where == "memory":
        return f"{n} samples kept in memory (no recording file)"
    return f"{n} samples saved in {where}"


def _reason(exc: BaseException, flag: _StopFlag) -> tuple[str, type[HydroError]]:
    if isinstance(exc, _Signalled | KeyboardInterrupt):
        return f"interrupted by {flag.reason or 'SIGINT'}", Interrupted
    if isinstance(exc, EnvironmentFailure):  # the recording's disk is full: exit 6
        return exc.message, EnvironmentFailure
    if isinstance(exc, InterlockTrip):
        return exc.message, InterlockTrip
    if isinstance(exc, HydroError):
        return exc.message, DAQError
    return f"internal error {type(exc).__name__}: {exc}", DAQError


class _Signalled(Exception):
    pass


class _Run:
    """The state of one run: what was received, lost and checked so far."""

    def __init__(
        self,
        target: Target,
        controller: DiscreteController | None,
        command: np.ndarray,
        K_fF: float,
        lock: Interlocks,
        rows: _Rows,
        clock: Callable[[], float],
        on_block: Callable[[int], None] | None,
        rate: float | None,
        device_run: bool,
        heartbeat: float,
        host_clock: bool = False,
    ):
        self.target, self.controller, self.command, self.K_fF = target, controller, command, K_fF
        self.lock, self.rows, self.clock, self.on_block = lock, rows, clock, on_block
        self.rate, self.device_run, self.heartbeat = rate, device_run, heartbeat
        self.last_seq, self.last_force, self.stuck, self.t_prev = -1, math.nan, 0, math.nan
        self.missed = 0
        self.t_beat = -math.inf
        self.dev_over0: int | None = None
        # the clock check's window: (seq, lag behind seq / rate [s], stamp), lags increasing
        self.lags: collections.deque[tuple[int, float, float]] = collections.deque()
        self.first_seq: int | None = None
        self.first_t = self.first_rx = 0.0
        self.idle = self.late = 0
        self.host_clock = host_clock

    @property
    def expected(self) -> int:
        return self.last_seq + 1

    def samples(self, flag: _StopFlag) -> None:
        n = len(self.command)
        while self.last_seq < n - 1:
            if flag.reason:
                raise _Signalled(flag.reason)
            s = self._read()
            self.step(s, self.clock())

    def _beat(self) -> None:
        if self.device_run:
            now = self.clock()
            if now - self.t_beat >= self.heartbeat:
                self.target.heartbeat()  # type: ignore[attr-defined]
                self.t_beat = now

    def _read(self) -> Reading:
        """The next sample within ``sample_timeout``; in device-run the wait is cut into
        heartbeat periods, so the device's supervisor hears from the host while it waits."""
        timeout = self.lock.sample_timeout
        if not self.device_run:
            return self.target.read(timeout)
        deadline = time.monotonic() + timeout
        while True:
            self._beat()
            left = deadline - time.monotonic()
            try:
                return self.target.read(max(0.0, min(self.heartbeat, left)))
            except StreamStalled:
                if left <= self.heartbeat:
                    raise StreamStalled(timeout) from None

    def step(self, s: Reading, t_rx: float) -> None:
        """Check one reading, answer it (host-run), record it; raise to end the run."""
        self._check_link(s)
        n = len(self.command)
        r = float(self.command[min(s.seq, n - 1)])  # the profile runs on the device clock
        if self.device_run and math.isfinite(s.setpoint):
            r = s.setpoint
        lock = self.lock
        same = s.force == self.last_force and abs(r - s.force) > lock.stuck_error
        self.stuck = self.stuck + 1 if same else 0
        stop = lock.check(s, r, self.stuck)
        reason = stop or self._check_device(s) or self._check_clock(s, t_rx) or self._check_late(s)
        u = 0.0
        if self.device_run:
            u = s.valve
        elif not reason:
            assert self.controller is not None  # host-run has a controller
            u = self.controller.update(r * self.K_fF, s.force * self.K_fF)
            if math.isfinite(u):
                self.target.write_valve(u, s.seq)
            else:
                reason, u = f"controller: output {u} V (not sent; valve held at 0 V)", 0.0
        t_tx = self.clock()
        self._record(s, r, u, t_rx, t_tx)
        if reason:
            raise (InterlockTrip if stop and lock.tripped(s) else DAQError)(reason)
        self.last_seq, self.last_force, self.t_prev = s.seq, s.force, t_rx
        if self.on_block and self.rows.n % self.rows.block == 0:
            self.on_block(self.rows.block)

    def _check_device(self, s: Reading) -> str | None:
        """What the device says it did, against what the host asked: device-run, its latched
        and held flags and its setpoint against the download; host-run, a stream of samples
        with no command applied at 0 V (a latched device whose FAULT report was lost)."""
        # the FAULT frame follows the tripping sample at once (read() raises it): only a
        # latched stream without one is this check's
        if self.device_run:
            latched = bool(s.flags & FLAG_SAFE)
        else:
            latched = s.seq > 0 and s.cmd_seq < 0 and s.valve == 0.0
        self.idle = self.idle + 1 if latched else 0
        if self.idle >= self.lock.latched_samples:
            what = "flag latched" if self.device_run else "no valve command applied, 0 V"
            return (
                f"DAQ latched its safe state: {self.idle} samples to {s.seq} with {what}, "
                "and no FAULT report received"
            )
        if not self.device_run:
            return None
        n = len(self.command)
        if s.flags & FLAG_HELD and s.seq < n:
            return (
                f"DAQ setpoint table ran out at tick {s.seq} of a {n}-tick profile (flag "
                "held): the device kept fewer setpoints than were downloaded"
            )
        sent = float(self.command[min(s.seq, n - 1)])
        want = float(np.float32(sent))  # float32 on the wire
        if math.isfinite(s.setpoint) and s.setpoint not in (sent, want):
            return (
                f"DAQ setpoint at tick {s.seq} is {s.setpoint:g} N, {want:g} N was "
                "downloaded (the device's table differs from the profile)"
            )
        return None

    def _check_late(self, s: Reading) -> str | None:
        """Host-run: too many commands arrived after the next tick (the host cannot keep up,
        so the loop runs on stale commands)."""
        if self.device_run:
            return None
        answered = s.seq > 0 and s.seq - 1 == self.last_seq  # a lost sample got no answer
        self.late += answered and s.cmd_seq != s.seq - 1
        got = s.seq + 1
        if got >= self.lock.late_after and self.late > self.lock.max_late_fraction * got:
            return (
                f"host-run: {self.late} of {got} commands late ({100 * self.late / got:.0f} %, "
                f"more than {100 * self.lock.max_late_fraction:g} %): the host cannot keep up "
                "at this rate; use loop: device or a lower rate"
            )
        return None

    def _gains(self, s: Reading) -> tuple[float, float, float]:
        if self.device_run:
            return s.gains or (math.nan, math.nan, math.nan)
        assert self.controller is not None
        return self.controller.gains

    def _overrun(self, s: Reading) -> bool:
        if self.device_run:  # the device counts the ticks it was late for
            if self.dev_over0 is None:
                self.dev_over0 = s.device_overruns
            late = s.device_overruns > self.dev_over0
            self.dev_over0 = s.device_overruns
            return late
        return s.seq > 0 and s.cmd_seq != s.seq - 1

    def _record(self, s: Reading, r: float, u: float, t_rx: float, t_tx: float) -> None:
        kp, ki, kd = self._gains(s)
        row = (s.t, s.seq, s.cmd_seq, r, s.force, r - s.force, u, s.valve, kp, ki, kd)
        self.rows.add((*row, s.p1, s.p2, s.p_s, self._overrun(s), t_rx - self.t_prev, t_tx - t_rx))

    def _check_link(self, s: Reading) -> None:
        lock = self.lock
        gap = s.seq - self.last_seq - 1
        if gap < 0:
            raise DAQError(f"link: sample sequence went back from {self.last_seq} to {s.seq}")
        if gap > lock.max_missed:
            raise DAQError(
                f"link: {gap} consecutive samples lost (seq {self.last_seq + 1}.."
                f"{s.seq - 1}; link errors: {_errors(self.target)})"
            )
        self.missed += gap
        expected = s.seq + 1
        if self.missed > lock.max_missed and self.missed > lock.max_lost_fraction * expected:
            raise DAQError(
                f"link: {self.missed} of {expected} samples lost "
                f"({100 * self.missed / expected:.1f} %, more than "
                f"{100 * lock.max_lost_fraction:g} %; link errors: {_errors(self.target)})"
            )

    def _check_clock(self, s: Reading, t_rx: float) -> str | None:
        """The device does not keep its rate: a stamp earlier than ``seq / rate`` (fast), or
        every stamp over the clock window later (slow).  A late stamp alone is jitter.  Its
        stamps may also lie (a slow crystal times both its ticks and its stamps): the host's
        own clock then sees fewer samples than the rate gives, by more than the window."""
        if not self.rate:
            return None
        if self.first_seq is None:
            self.first_seq, self.first_t, self.first_rx = s.seq, s.t, t_rx
        nominal = s.seq / self.rate
        wrap = 2**32 * 1e-6
        lag = (s.t - nominal + wrap / 2) % wrap - wrap / 2  # u32 microseconds wrap (71 min)
        tol = self.lock.clock_tolerance / self.rate + 2e-6
        if lag < -tol and s.seq > 0:
            return self._clock_fault(s, s.seq, s.t, lag, "early")
        window = round(self.lock.clock_span * self.rate)
        lags = self.lags
        while lags and lags[-1][1] >= lag:
            lags.pop()
        lags.append((s.seq, lag, s.t))
        while lags[0][0] <= s.seq - window:
            lags.popleft()
        seq0, lag0, t0 = lags[0]  # the least late stamp of the window
        if lag0 > tol and s.seq - self.first_seq >= window:
            return self._clock_fault(
                s, seq0, t0, lag0, f"late, as every stamp for {window} samples"
            )
        return self._check_host_clock(s, t_rx)

    def _check_host_clock(self, s: Reading, t_rx: float) -> str | None:
        """Stamps that claim the rate while the host's clock sees fewer samples than it gives,
        by more than the clock window's worth (a slow crystal times ticks and stamps alike)."""
        assert self.rate and self.first_seq is not None
        behind = (t_rx - self.first_rx) * self.rate - (s.seq - self.first_seq)
        if not self.host_clock or behind <= self.lock.clock_span * self.rate:
            return None
        got, span = s.seq - self.first_seq, t_rx - self.first_rx
        return (
            f"device clock: {got} samples in {span:.3f} s of the host's clock (its stamps say "
            f"{(s.t - self.first_t):.3f} s): the device runs at {got / span:.4g} Hz, "
            f"configured {self.rate:g} Hz"
        )

    def _clock_fault(self, s: Reading, seq: int, t: float, lag: float, how: str) -> str:
        """The fault message, with the rate the stamps show since the first sample."""
        nominal = seq / self.rate  # type: ignore[operator]
        span = (s.t - self.first_t) % (2**32 * 1e-6)
        actual = (s.seq - (self.first_seq or 0)) / span if span > 0 else math.inf
        return (
            f"device clock: sample {seq} stamped t = {t:.6f} s, expected {nominal:.6f} s "
            f"({how}): the device runs at {actual:.4g} Hz, configured {self.rate:g} Hz"
        )

    def record_tail(self) -> None:
        """After a device FAULT, record what the device streams for ``fault_tail`` seconds
        (its latched safe state: valve 0 V), so the trip itself is in the recording."""
        deadline = self.clock() + self.lock.fault_tail
        while self.clock() < deadline and self.last_seq < len(self.command) - 1:
            try:
                s = self.target.read(max(0.0, deadline - self.clock()))
            except (HydroError, OSError):
                return
            if s.seq <= self.last_seq:
                return
            t_rx = self.clock()
            r = float(self.command[min(s.seq, len(self.command) - 1)])
            self._record(s, r, 0.0, t_rx, t_rx)
            self.last_seq, self.t_prev = s.seq, t_rx


def _compiled_samples(
    target: Any,
    controller: Any,
    command: np.ndarray,
    K_fF: float,
    lock: Interlocks,
    rows: _Rows,
    flag: _StopFlag,
    on_block: Callable[[int], None] | None,
) -> None:
    """:meth:`_Run.samples` for the simulator target, a block of samples per compiled call.

    Same rows, interlocks and trip messages; signals are seen between blocks.
    """

    packed = kernels.pack(controller)
    limits = np.array(
        [
            lock.force_limit,
            lock.pressure_limit,
            lock.force_range,
            float(lock.stuck_samples),
            lock.stuck_error,
        ]
    )
    loop_state = np.array([math.nan, 0.0])
    command = np.ascontiguousarray(command, dtype=float)
    n = len(command)
    try:
        while rows.n < n:
            if flag.reason:
                raise _Signalled(flag.reason)
            count = min(rows.block - rows.n % rows.block, n - rows.n)
            block = target.run_compiled(packed, command, K_fF, limits, loop_state, count)
            rows.add_rows(block)
            if len(block) < count:  # the last row tripped: the same message as _Run.step
                raise _trip(lock, block[-1], int(loop_state[1]))
            if on_block and rows.n % rows.block == 0:
                on_block(rows.block)
    finally:
        kernels.unpack(controller, *packed[1:])


def _trip(lock: Interlocks, row: np.ndarray, stuck: int) -> DAQError:
    """Why the compiled loop stopped at ``row``: the same error as :meth:`_Run.step`'s."""
    c = {name: row[j] for j, name in enumerate(COLUMNS) if j < len(row)}
    s = Reading(
        int(c["seq"]), c["t"], c["force"], c["p1"], c["p2"], c["p_s"], int(c["cmd_seq"]),
        c["valve_applied"],
    )  # fmt: skip
    reason = lock.check(s, c["command"], stuck)
    if reason is None or lock.tripped(s):
        return InterlockTrip(reason or "interlock")
    return DAQError(reason)


def _errors(target: Target) -> str:
    errs = {k: v for k, v in target.link_errors.items() if v}
    return ", ".join(f"{k} {v}" for k, v in errs.items()) or "none"
