"""The closed loop on the simulator target: interlocks, abort handling, incremental recording."""

import numpy as np
import pytest

from hydrocli import artefacts
from hydrocli.control.pid import PID
from hydrocli.daq import protocol as P
from hydrocli.daq.loop import Interlocks, run_loop
from hydrocli.daq.recording import device_clock_stats, timing_stats
from hydrocli.daq.target import Reading, SimulatorTarget
from hydrocli.errors import DAQError, InterlockTrip
from hydrocli.manifest import Bench
from hydrocli.plant.nonlinear import NonlinearPlant
from hydrocli.stages.physics import from_bench

RATE = 500.0
LOCKS = Interlocks(force_limit=1.05e4, pressure_limit=9e6, force_range=1e4, sample_timeout=0.05)


def simulator(noise=0.0, seed=0):
    t = SimulatorTarget(NonlinearPlant(from_bench(Bench())), np.random.default_rng(seed), noise)
    t.configure(P.Configure(RATE, valve_limit=24.0))
    t.start()
    return t


def step(n=200, lead=25, level=5000.0):
    return np.r_[np.zeros(lead), np.full(n - lead, level)]


def pid():
    return PID(9.0, 0.9, 0.2, 1 / RATE)


def test_step_reaches_the_command_and_records_every_column():
    res = run_loop(simulator(), pid(), step(), K_fF=1e-3, interlocks=LOCKS, host_timing=False)
    d = res.data
    assert d["seq"].tolist() == list(range(200))
    assert d["force"][-1] == pytest.approx(5000.0, rel=0.01)
    assert np.allclose(d["error"], d["command"] - d["force"])
    assert d["overrun"].sum() == 0 and "period" not in d
    assert (d["cmd_seq"][1:] == d["seq"][:-1]).all()
    assert d["p_s"].min() > 1e6 and d["kp"].tolist() == [9.0] * 200
    stats = timing_stats(d, 1 / RATE)
    assert stats["samples"] == 200 and stats["overruns"] == 0


def test_same_seed_same_run():
    a = run_loop(simulator(5.0, 1), pid(), step(), K_fF=1e-3, interlocks=LOCKS, host_timing=False)
    b = run_loop(simulator(5.0, 1), pid(), step(), K_fF=1e-3, interlocks=LOCKS, host_timing=False)
    assert all(np.array_equal(a.data[k], b.data[k]) for k in a.data)


def test_force_interlock_trips_safe_and_keeps_the_data(tmp_path):
    target = simulator()
    rec = artefacts.Recording(tmp_path / "bench.recording.h5", {"target": "simulator"})
    lock = Interlocks(force_limit=3000.0, pressure_limit=9e6, force_range=1e4, sample_timeout=0.05)
    with pytest.raises(DAQError, match=r"pid: interlock: force \d+ N beyond the \+/-3000 N") as e:
        run_loop(target, pid(), step(), K_fF=1e-3, interlocks=lock, sink=rec, group="pid", block=10)
    assert "valve set to 0 V" in str(e.value) and str(rec.path) in str(e.value)
    assert target._u == 0.0 and not target._running
    back = artefacts.read_recording(rec.path)
    assert back["attrs"]["status"] == "aborted" and "interlock" in back["attrs"]["reason"]
    f = back["groups"]["pid"]["force"]
    n = int(str(e.value).split(" samples saved")[0].rsplit(" ", 1)[1])
    assert f.size == n > 25  # every sample up to and including the one that tripped
    assert np.abs(f[:-1]).max() <= 3000.0 < f[-1]
    assert back["groups"]["pid"]["valve"][-1] == 0.0
    assert back["groups"]["pid"]["period"].size == n


class _Scripted:
    """A target that replays readings (for link and sensor faults without a plant)."""

    name, identity = "scripted", "test"

    def __init__(self, readings):
        self.readings, self.link_errors, self.safe_calls = list(readings), {}, 0

    def read(self, timeout):
        if not self.readings:
            raise DAQError("no sample from the DAQ for 50 ms (stream stalled)")
        return self.readings.pop(0)

    def write_valve(self, volts, ref_seq):
        pass

    def safe(self):
        self.safe_calls += 1
        return "scripted: safe"


def _r(seq, force=0.0, p=3e6):
    return Reading(seq, seq / RATE, force, p, p, 6e6, seq - 1)


@pytest.mark.parametrize(
    "readings, message",
    [
        ([_r(0), _r(1), _r(6)], "4 consecutive samples lost"),
        ([_r(0), _r(2), _r(1)], "sequence went back"),
        ([_r(0), _r(1, p=9.5e6)], "p1 9.50 MPa beyond"),
        ([_r(0), _r(1, p=-3e6)], "out of range"),
        ([_r(0), _r(1, force=float("nan"))], "force reads nan"),
        ([_r(k, force=12.5) for k in range(60)], "force stuck at 12.5 N for 50 samples"),
        ([_r(0)], "stream stalled"),
    ],
)
def test_link_and_sensor_faults_stop_the_loop(readings, message):
    target = _Scripted(readings)
    with pytest.raises(DAQError, match=message):
        run_loop(target, pid(), np.full(100, 5000.0), K_fF=1e-3, interlocks=LOCKS)
    assert target.safe_calls == 1


def test_small_gaps_are_counted_not_fatal():
    readings = [_r(0), _r(2), _r(3), _r(6)] + [_r(k, force=k) for k in range(7, 10)]
    res = run_loop(_Scripted(readings), pid(), np.full(10, 5.0), K_fF=1e-3, interlocks=LOCKS)
    assert res.missed == 3 and res.data["seq"].tolist() == [0, 2, 3, 6, 7, 8, 9]


def test_recording_round_trip_and_complete_status(tmp_path):
    rec = artefacts.Recording(tmp_path / "r.h5", {"rate": 500.0})
    for k in range(3):
        rec.append("a", {"x": np.arange(k * 4, k * 4 + 4.0), "n": np.arange(4)}, {"x": "N"})
    rec.close("complete")
    back = artefacts.read_recording(tmp_path / "r.h5")
    assert back["attrs"]["status"] == "complete" and back["attrs"]["rate"] == 500.0
    assert back["groups"]["a"]["x"].tolist() == list(range(12))
    with pytest.raises(Exception, match="not a hydrocli recording"):
        artefacts.read_recording(_plain(tmp_path / "p.h5"))


def _plain(path):
    import h5py

    with h5py.File(path, "w") as f:
        f["x"] = 1
    return path


KILLED_CHILD = """
import sys, numpy as np
from hydrocli.artefacts import Recording
rec = Recording(sys.argv[1], {"target": "test"})
k = 0
while True:
    rec.append("pid", {"seq": np.arange(k, k + 100), "force": np.full(100, 1.0)}, {})
    k += 100
    print(k, flush=True)
"""


def test_a_killed_writer_leaves_a_readable_recording(tmp_path):
    """SIGKILL (no cleanup at all): the file is readable up to the last flushed block."""
    import signal
    import subprocess
    import sys

    path = tmp_path / "bench.recording.h5"
    proc = subprocess.Popen(
        [sys.executable, "-c", KILLED_CHILD, str(path)], stdout=subprocess.PIPE, text=True
    )
    try:
        for _ in range(3):
            flushed = int(proc.stdout.readline())
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
    back = artefacts.read_recording(path)
    assert back["attrs"]["status"] == "running"  # never closed: it was killed
    seq = back["groups"]["pid"]["seq"]
    assert seq.size >= flushed and np.array_equal(seq, np.arange(seq.size))


def test_background_sink_keeps_order_and_reports_write_errors(tmp_path):
    from hydrocli.daq.recording import BackgroundSink

    rec = artefacts.Recording(tmp_path / "r.h5")
    bg = BackgroundSink(rec)
    for k in range(20):
        bg.append("a", {"x": np.arange(k * 5, k * 5 + 5)}, {})
    bg.close("complete")
    assert artefacts.read_recording(tmp_path / "r.h5")["groups"]["a"]["x"].tolist() == list(
        range(100)
    )

    class Broken:
        where = "broken.h5"

        def append(self, *a):
            raise OSError("disk full")

        def close(self, status, reason=""):
            self.status = status

    bg = BackgroundSink(Broken())
    bg.append("a", {"x": np.zeros(1)}, {})
    with pytest.raises(DAQError, match="recording to broken.h5 failed: disk full"):
        bg.close("complete")


# --------------------------------------------------------------------------- issue 16
def test_a_broken_sensor_is_not_reported_as_an_interlock_trip():
    """Before: force_limit was checked first, so 13 kN from a 10 kN sensor was a 'trip'."""
    target = _Scripted([_r(0), _r(1, force=13000.0)])
    with pytest.raises(DAQError, match=r"sensor: force reads 13000 N, beyond 1.2 x its 10000 N"):
        run_loop(target, pid(), np.full(100, 5000.0), K_fF=1e-3, interlocks=LOCKS)


def test_the_lost_fraction_is_bounded_not_only_consecutive_misses():
    """Before: every other frame lost (50 %) completed without a word."""
    target = _Scripted([_r(k) for k in range(0, 100, 2)])
    with pytest.raises(DAQError, match=r"link: 4 of 9 samples lost \(44.4 %, more than 1 %"):
        run_loop(target, pid(), np.full(100, 5.0), K_fF=1e-3, interlocks=LOCKS)


def test_lost_samples_are_reported():
    readings = [_r(k) for k in range(200) if k not in (50, 120)]
    res = run_loop(_Scripted(readings), pid(), np.full(200, 5.0), K_fF=1e-3, interlocks=LOCKS)
    assert res.missed == 2 and res.expected == 200 and res.lost_fraction == 0.01


def test_a_half_rate_device_is_a_fault():
    """Before: a device stamping 2 ms per sample at a configured 1 kHz completed normally.
    Every stamp of a whole clock window (2 x the 50 ms host watchdog: 50 samples) is late."""
    readings = [Reading(k, 2 * k / RATE, 0.0, 3e6, 3e6, 6e6, k - 1) for k in range(100)]
    with pytest.raises(
        DAQError,
        match=r"device clock: sample 1 stamped .* \(late, as every stamp for 50 "
        r"samples\): the device runs at 250 Hz, configured 500 Hz",
    ) as e:
        run_loop(
            _Scripted(readings), pid(), np.full(100, 5.0), K_fF=1e-3, interlocks=LOCKS, rate=RATE
        )
    assert "51 samples kept in memory" in str(e.value)  # found once the window (1..50) is full


def test_a_fast_device_clock_is_a_fault_at_once():
    readings = [Reading(k, 0.5 * k / RATE, 0.0, 3e6, 3e6, 6e6, k - 1) for k in range(10)]
    with pytest.raises(DAQError, match=r"sample 2 stamped .* \(early\).* runs at 1000 Hz"):
        run_loop(
            _Scripted(readings), pid(), np.full(10, 5.0), K_fF=1e-3, interlocks=LOCKS, rate=RATE
        )


def test_late_stamps_are_jitter_not_a_rate_fault():
    """A device that woke 40 ms late for tick 10 (shorter than the 50 ms host watchdog) and
    caught up at 0.5 ms a tick (stamps late until tick 36) keeps its rate; the host reports
    the jitter and does not stop."""
    late = {k: 0.06 + (k - 10) * 0.5e-3 for k in range(10, 37)}  # woke at 60 ms, caught up
    stamps = [late.get(k, k / RATE) for k in range(200)]
    readings = [Reading(k, stamps[k], 0.0, 3e6, 3e6, 6e6, k - 1) for k in range(200)]
    res = run_loop(
        _Scripted(readings), pid(), np.full(200, 5.0), K_fF=1e-3, interlocks=LOCKS, rate=RATE
    )
    assert res.data["seq"].size == 200
    clock = device_clock_stats(res.data["t"], res.data["seq"], 1 / RATE)
    assert clock["device_period_p50"] == pytest.approx(1 / RATE)
    assert clock["device_jitter_max"] == pytest.approx(0.06 - 9 / RATE - 1 / RATE)
    assert clock["device_period_mean"] == pytest.approx(1 / RATE)


def test_device_clock_stats_skip_gaps_and_unwrap():
    wrap = 2**32 * 1e-6
    t = (np.array([0, 1, 2, 4, 5]) * 1e-3 + wrap - 2.5e-3) % wrap
    stats = device_clock_stats(t, np.array([0, 1, 2, 4, 5]), 1e-3)
    assert stats["device_period_p50"] == pytest.approx(1e-3)
    assert stats["device_jitter_max"] == pytest.approx(0.0, abs=1e-9)


def test_device_timestamps_may_wrap():
    wrap = 2**32 * 1e-6
    k0 = int(wrap * RATE) - 3
    readings = [Reading(k, (k / RATE) % wrap, 0.0, 3e6, 3e6, 6e6, k - 1) for k in range(k0, k0 + 6)]
    command = np.full(k0 + 6, 5.0)
    target = _Scripted(readings)
    loop = run_loop(target, pid(), command[: k0 + 6], K_fF=1e-3, interlocks=_lenient(), rate=RATE)
    assert loop.data["seq"].size == 6


def _lenient():
    return Interlocks(1.05e4, 9e6, 1e4, 0.05, max_missed=10**9, max_lost_fraction=1.0)


class _NaNController:
    gains = (1.0, 0.0, 0.0)

    def update(self, r, y):
        return float("nan")


def test_a_non_finite_controller_output_is_never_written():
    class Recorder(_Scripted):
        def __init__(self, readings):
            super().__init__(readings)
            self.written = []

        def write_valve(self, volts, ref_seq):
            self.written.append(volts)

    target = Recorder([_r(0), _r(1)])
    with pytest.raises(DAQError, match=r"controller: output nan V \(not sent"):
        run_loop(target, _NaNController(), np.full(10, 5.0), K_fF=1e-3, interlocks=LOCKS)
    assert target.written == [] and target.safe_calls == 1


def test_a_limit_is_an_interlock_trip_and_a_broken_sensor_is_not():
    """The bench asks the error's type, not its text: InterlockTrip for a limit, on the
    compiled loop and on the Python one (host timing), a plain DAQError for a sensor."""
    lock = Interlocks(force_limit=3000.0, pressure_limit=9e6, force_range=1e4, sample_timeout=0.05)
    for timed in (False, True):
        with pytest.raises(InterlockTrip, match="interlock: force") as trip:
            run_loop(simulator(), pid(), step(), K_fF=1e-3, interlocks=lock, host_timing=timed)
        assert trip.value.safe_state  # the loop made the bench safe (the caller asks this)
    with pytest.raises(DAQError, match="sensor: force reads") as e:
        target = _Scripted([_r(0), _r(1, force=13000.0)])
        run_loop(target, pid(), np.full(100, 5000.0), K_fF=1e-3, interlocks=LOCKS)
    assert not isinstance(e.value, InterlockTrip)
