"""Where a bench run's samples go while it runs (the recording sinks) and the timing
statistics of what was recorded."""

from __future__ import annotations

import queue
import threading
from typing import Any

import numpy as np

from hydrocli.errors import DAQError, EnvironmentFailure
from hydrocli.outputs import RecordingSink

__all__ = ["NullSink", "BackgroundSink", "timing_stats", "device_clock_stats"]


class NullSink:
    """Keeps nothing (the rows are still returned by :func:`run_loop`)."""

    where = "memory"

    def append(self, group: str, block: dict[str, np.ndarray], units: dict[str, str]) -> None:
        """Record nothing of a block of rows (column -> new rows) of run ``group``."""

    def close(self, status: str, reason: str = "") -> None:
        """End the recording: ``complete``, or ``aborted`` with the reason."""
        self.status, self.reason = status, reason


class BackgroundSink:
    """Runs another sink's appends on a worker thread, in order, so that disk I/O (an HDF5
    append and flush takes milliseconds, with tails of tens) never delays the loop.

    :meth:`close` first drains the queue, so every row handed over is in the file before the
    run's outcome is recorded.  A write error is raised (as DAQError) at the next append.
    """

    def __init__(self, sink: RecordingSink):
        self.sink, self.where = sink, sink.where
        self._queue: queue.SimpleQueue = queue.SimpleQueue()
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._work, name="hydrocli-recorder", daemon=True)
        self._thread.start()

    def _work(self) -> None:
        while (item := self._queue.get()) is not None:
            if self._error is None:
                try:
                    self.sink.append(*item)
                except BaseException as exc:  # reported to the loop at its next append
                    self._error = exc

    def _check(self) -> None:
        if isinstance(self._error, EnvironmentFailure):  # a full disk: exit 6, not a DAQ fault
            raise EnvironmentFailure(self._error.message)
        if self._error is not None:
            raise DAQError(f"recording to {self.where} failed: {self._error}")

    def append(self, group: str, block: dict[str, np.ndarray], units: dict[str, str]) -> None:
        """Queue a block of rows of run ``group``; raises an earlier append's failure."""
        self._check()
        self._queue.put((group, block, units))

    def close(self, status: str, reason: str = "") -> None:
        """Drain the queue, then end the recording: ``complete``, or ``aborted`` with why."""
        if self._thread.is_alive():
            self._queue.put(None)
            _join_through_interrupts(self._thread)
        self.sink.close(status, reason)
        if status != "aborted":
            self._check()


def _join_through_interrupts(thread: threading.Thread) -> None:
    """Join the recorder even through a Ctrl-C: the HDF5 file must not be closed (nor the
    interpreter shut down) while the recorder is mid-append, which can hang or crash."""
    while thread.is_alive():
        try:
            thread.join()
        except KeyboardInterrupt:
            continue


# --------------------------------------------------------------------------- statistics
def timing_stats(data: dict[str, np.ndarray], nominal: float) -> dict[str, Any]:
    """Loop timing of one run at the ``nominal`` period [s]: samples, rate [Hz], overruns and,
    with host timing, period and latency percentiles [s], the host-clock rate ``host_rate``
    [Hz] and :func:`device_clock_stats`."""
    out: dict[str, Any] = {
        "samples": int(data["seq"].size),
        "rate": 1.0 / nominal,
        "overruns": int(data["overrun"].sum()),
    }
    if "period" in data and data["period"].size > 2:
        period = data["period"][1:]
        lat = data["latency"]
        jitter = np.abs(period - nominal)
        out.update(
            period_p50=float(np.percentile(period, 50)),
            period_p99=float(np.percentile(period, 99)),
            period_max=float(period.max()),
            jitter_p50=float(np.percentile(jitter, 50)),
            jitter_p99=float(np.percentile(jitter, 99)),
            jitter_max=float(jitter.max()),
            latency_p50=float(np.percentile(lat, 50)),
            latency_p99=float(np.percentile(lat, 99)),
            latency_max=float(lat.max()),
            # samples per second of host time: a device off its rate shows here even when its
            # timestamps claim the configured rate (host stalls only delay, they average out)
            host_rate=float((data["seq"][-1] - data["seq"][0]) / period.sum()),
        )
        out.update(device_clock_stats(data["t"], data["seq"], nominal))
    return out


def device_clock_stats(t: np.ndarray, seq: np.ndarray, nominal: float) -> dict[str, float]:
    """The device clock's period and jitter [s] from its stamps ``t`` [s] at samples ``seq``
    (mean first to last stamp; empty with fewer than two consecutive samples)."""
    wrap = 2**32 * 1e-6  # u32 microseconds on the wire: wraps after 71.6 min
    dt = np.diff(np.asarray(t, dtype=float))
    dt = np.where(dt < -wrap / 2, dt + wrap, dt)
    dseq = np.diff(np.asarray(seq, dtype=np.int64))
    period = dt[dseq == 1]  # lost samples leave gaps: only consecutive pairs are periods
    if period.size == 0:
        return {}
    jitter = np.abs(period - nominal)
    return {
        "device_period_mean": float(dt.sum() / dseq.sum()),
        "device_period_p50": float(np.percentile(period, 50)),
        "device_period_max": float(period.max()),
        "device_jitter_p99": float(np.percentile(jitter, 99)),
        "device_jitter_max": float(jitter.max()),
    }
