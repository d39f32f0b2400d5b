"""The simulator target, and what every bench target reads (:class:`Reading`) and raises.

Targets are *device-timed*: one :class:`Reading` per sample period, and the valve command
written after reading sample ``k`` is held over ``(k, k+1]``; ``Reading.cmd_seq`` says which
command the device applied, so the host counts overruns exactly.  Life cycle (the ``Target``
protocol of :mod:`hydrocli.outputs`): ``open`` -> ``configure`` -> ``start`` -> (``read`` /
``write_valve``)* -> ``stop`` -> ``close``; ``safe()`` never raises and says what reached the
device.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hydrocli.control import kernels
from hydrocli.daq.protocol import FLAG_HELD, FLAG_SAFE, Configure, FaultCode
from hydrocli.errors import DAQError
from hydrocli.plant.nonlinear import substeps


class DAQFault(DAQError):
    """The device reported a FAULT (it is in its latched safe state and keeps streaming)."""

    def __init__(self, code: int, value: float = 0.0, text: str = ""):
        try:
            name = FaultCode(code).name.lower().replace("_", " ")
        except ValueError:
            name = f"code {code}"
        super().__init__(f"DAQ fault: {name} ({text or f'value {value:g}'})")
        self.code, self.value, self.text = code, value, text


__all__ = [
    "DAQFault",
    "StreamStalled",
    "Reading",
    "Plant",
    "device_limits",
    "device_step",
    "sensor_noise",
    "SimulatorTarget",
]


class StreamStalled(DAQError):
    """No sample arrived within the host watchdog (``timeout`` [s])."""

    def __init__(self, timeout: float):
        super().__init__(f"no sample from the DAQ for {timeout * 1e3:.0f} ms (stream stalled)")
        self.timeout = timeout


@dataclass(frozen=True)
class Reading:
    """One sample as the host sees it (SI units)."""

    seq: int  # device sample counter, 0 at start
    t: float  # device time since start [s]
    force: float  # [N]
    p1: float  # [Pa]
    p2: float  # [Pa]
    p_s: float  # [Pa]
    cmd_seq: int = -1  # seq of the sample whose valve command was applied before this sample
    valve: float = 0.0  # valve command the device applied [V]
    setpoint: float = math.nan  # device-run: the force setpoint the device used [N]
    gains: tuple[float, float, float] | None = None  # device-run: the gains the device used
    flags: int = 0  # device-run: DSAMPLE flags (safe state, setpoint held)
    device_overruns: int = 0  # device-run: ticks the device was late for since START


class Plant(Protocol):
    """The plant interface of :class:`hydrocli.plant.nonlinear.NonlinearPlant`."""

    def reset(self) -> None:
        """Back to the settled state (valve closed)."""

    def advance(self, u_volts: float, duration: float) -> dict[str, float]:
        """Hold ``u_volts`` [V] for ``duration`` [s]; the new ``force`` [N], ``p1``, ... [Pa]."""


def device_limits(cfg: Configure, values: tuple[float, ...]) -> DAQFault | None:
    """The fault a device-run tick trips on its own limits (CONFIGURE), or None; ``values``
    are force [N] then the configured pressures [Pa], checked in order as the firmware does."""
    if not all(math.isfinite(v) for v in values):
        return DAQFault(FaultCode.SENSOR, math.nan, "a channel reads NaN")
    if abs(values[0]) > cfg.force_limit:
        text = f"force {values[0]:.0f} N beyond {cfg.force_limit:.0f} N"
        return DAQFault(FaultCode.FORCE_LIMIT, values[0], text)
    for p in values[1:]:
        if p > cfg.pressure_limit:
            text = f"pressure {p / 1e6:.2f} MPa beyond {cfg.pressure_limit / 1e6:.2f} MPa"
            return DAQFault(FaultCode.PRESSURE_LIMIT, p, text)
    return None


def device_step(
    packed: tuple, r: float, force: float, sensor_gain: float, valve_limit: float
) -> tuple[float, tuple[float, float, float]]:
    """One device-run controller step on setpoint ``r`` and ``force`` [N]: the valve command
    [V], clamped (a non-finite output is 0 V), and the gains it used."""
    cp, cs, w, vel, scratch = packed
    u = kernels.controller_step(cp, cs, w, vel, scratch, r * sensor_gain, force * sensor_gain)
    u = min(max(u, -valve_limit), valve_limit) if math.isfinite(u) else 0.0
    return u, kernels.packed_gains(cs)


def sensor_noise(rng: np.random.Generator, force_std: float, pressure_std: float) -> np.ndarray:
    """Noise on (force [N], p1, p2, p_s [Pa]) for one sample."""
    return rng.standard_normal(4) * np.array([force_std, pressure_std, pressure_std, pressure_std])


class SimulatorTarget:
    """The nonlinear plant stepped at the loop rate, with sensor noise (std [N], [Pa]).

    Device-run (:meth:`start_device_run`) closes the loop as a v2 DAQ does, with the compiled
    kernel the emulator's device loop runs and the configuration's limits (a trip latches 0 V
    and is a device FAULT at the next read).  It has no clock of its own to fall behind, so it
    reports no device overruns.  ``realtime`` paces samples to ``clock``.
    """

    name = "simulator"
    is_simulator = True
    records_real_hardware = False

    def __init__(
        self,
        plant: Plant,
        rng: np.random.Generator,
        force_noise: float = 0.0,
        pressure_noise: float = 0.0,
        realtime: bool = False,
        clock: Any = time.perf_counter,
    ):
        self.plant, self.rng = plant, rng
        self.force_noise, self.pressure_noise = float(force_noise), float(pressure_noise)
        self.realtime, self.clock = realtime, clock
        self.identity = "hydrocli simulator (nonlinear plant)"
        self.link_errors: dict[str, int] = {}
        self.cfg: Configure | None = None
        self._running = False
        self._device: tuple | None = None  # device-run: packed controller, table, K_fF
        self._fault: DAQFault | None = None
        self._safe = False

    def open(self) -> None:
        """Nothing to open."""

    def configure(self, cfg: Configure) -> None:
        """The run's configuration; takes effect at the next :meth:`start`."""
        self.cfg = cfg

    def start(self) -> None:
        """Start streaming samples (a new run from rest)."""
        if self.cfg is None:
            raise RuntimeError("configure() before start()")
        self.plant.reset()
        self._k, self._u, self._cmd = 0, 0.0, -1
        self._state = self.plant.advance(0.0, 0.0)
        self._t0 = self.clock()
        self._running = True
        self._device, self._fault, self._safe = None, None, False

    def start_device_run(self, controller: Any, command: np.ndarray, sensor_gain: float) -> None:
        """Start a device-run: the target runs ``controller`` (packed in its current state)
        on the setpoints ``command`` [N], in sensor volts (``sensor_gain`` [V/N])."""
        if getattr(controller, "learning", False):
            raise DAQError(
                "an online-learning BP-PID runs host-run only (the device runs frozen weights)"
            )
        self.start()
        scratch = np.zeros(max(1, int(getattr(controller, "hidden", 0))))
        packed = (*kernels.pack(controller), scratch)
        self._device = (packed, np.asarray(command, dtype=float), float(sensor_gain))

    def heartbeat(self) -> None:
        """The simulator needs no sign of life."""

    def read(self, timeout: float) -> Reading:
        """The next sample (``timeout`` is moot: it is always there)."""
        if self.cfg is None:
            raise RuntimeError("configure() and start() before read()")
        if self._fault is not None:  # a device-run trip: the FAULT after its sample
            fault, self._fault = self._fault, None
            raise fault
        period = 1.0 / self.cfg.rate
        if self._k > 0:
            self._state = self.plant.advance(self._u, period)
        if self.realtime:
            delay = self._t0 + self._k * period - self.clock()
            if delay > 0:
                time.sleep(delay)
        s = self._state
        n = sensor_noise(self.rng, self.force_noise, self.pressure_noise)
        if self._device is not None:
            return self._device_tick(s, n, period)
        r = Reading(
            self._k,
            self._k * period,
            s["force"] + n[0],
            s["p1"] + n[1],
            s["p2"] + n[2],
            s["p_s"] + n[3],
            self._cmd,
            self._u,
        )
        self._k += 1
        self._cmd = -1  # until the host answers this sample
        return r

    def _device_tick(self, s: dict[str, float], n: np.ndarray, period: float) -> Reading:
        """One tick of the device-run loop (the emulator's ``Device._control``)."""
        packed, table, kf = self._device  # type: ignore[misc]
        cfg = self.cfg
        assert cfg is not None
        k = self._k
        f, p1, p2, ps = s["force"] + n[0], s["p1"] + n[1], s["p2"] + n[2], s["p_s"] + n[3]
        if not self._safe:
            self._fault = device_limits(cfg, (f, p1, p2, ps))  # a FAULT follows at the next read
            self._safe = self._fault is not None  # latched: 0 V until the next start
        r = float(table[min(k, table.size - 1)])
        if self._safe:
            self._u, gains = 0.0, (0.0, 0.0, 0.0)
        else:
            self._u, gains = device_step(packed, r, f, kf, cfg.valve_limit)
        flags = (FLAG_SAFE if self._safe else 0) | (FLAG_HELD if k >= table.size else 0)
        self._k += 1
        return Reading(
            k, k * period, f, p1, p2, ps, k - 1, self._u, setpoint=r, gains=gains, flags=flags
        )

    @property
    def compiled(self) -> bool:
        """Whether :meth:`run_compiled` may replace per-sample reads (not when paced)."""
        return not self.realtime and hasattr(self.plant, "state") and hasattr(self.plant, "_par")

    def run_compiled(
        self,
        packed: tuple,
        command: np.ndarray,
        K_fF: float,
        limits: np.ndarray,
        loop_state: np.ndarray,
        count: int,
    ) -> np.ndarray:
        """The next ``count`` samples with the controller (``packed``) in the compiled kernel.

        The same rows (:data:`hydrocli.control.kernels.BENCH_COLUMNS`) as ``count`` rounds of
        :meth:`read` / :meth:`write_valve` around ``controller.update``, with the host's
        ``limits = [force_limit N, pressure_limit Pa, force_range N, stuck_samples,
        stuck_error N]`` checked per sample; ``loop_state = [last_force N, stuck]`` carries
        between calls.  Fewer rows than ``count`` when the last one tripped.
        """
        if self.cfg is None:
            raise RuntimeError("configure() and start() before run_compiled()")
        plant: Any = self.plant  # a NonlinearPlant (see compiled)
        period = 1.0 / self.cfg.rate
        h, n_sub = substeps(period, plant.dt_max)
        noise = self.rng.standard_normal((count, 4)) * np.array(
            [self.force_noise, self.pressure_noise, self.pressure_noise, self.pressure_noise]
        )
        sim = np.array([self._u, self._cmd, loop_state[0], loop_state[1]], dtype=float)
        lock = np.append(np.asarray(limits, dtype=float), self.cfg.valve_limit)
        rec = np.empty((count, len(kernels.BENCH_COLUMNS)))
        cp, cs, w, vel = packed
        k0 = self._k
        m = kernels.bench_block(
            plant.state, plant._par, h, n_sub, period, sim, command, noise, K_fF, lock,
            cp, cs, w, vel, rec, k0, k0 + count,
        )  # fmt: skip
        if m > 1 or k0 > 0:
            plant._u = float(rec[m - 1, 7])  # the command held over the last interval
        self._k = k0 + m
        self._u, self._cmd = float(sim[0]), int(sim[1])
        loop_state[:] = sim[2:]
        return rec[:m]

    def write_valve(self, volts: float, ref_seq: int) -> None:
        """Command the valve [V] for the interval after sample ``ref_seq`` (clamped)."""
        lim = self.cfg.valve_limit if self.cfg else math.inf
        self._u = min(max(float(volts), -lim), lim)
        self._cmd = ref_seq

    def stop(self) -> None:
        """Stop the stream; the valve goes to 0 V."""
        self._u, self._running = 0.0, False

    def safe(self) -> str:
        """Valve to 0 V and stop; what was done (the simulator always succeeds)."""
        self.stop()
        return "valve set to 0 V, stream stopped (simulator)"

    def close(self) -> None:
        """Close the link."""
        self._running = False
