"""The host believes what a v2 device reports: its latched and held flags and its setpoint,
its capabilities, table and FIFO before anything is downloaded, the retry rule for lost
acknowledgements, heartbeats while it waits, a trip between runs, late commands and the
device's rate by the host's own clock (issue 27's blind spots; each test fails on the host
before them)."""

import time

import numpy as np
import pytest
from test_daq_scripted import opened
from test_daq_serial import CTRL, RATE, context, params, recording
from test_daq_serial import emulator_pty as emulator

from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID
from hydrocli.daq import protocol as P
from hydrocli.daq.loop import Interlocks, run_loop
from hydrocli.daq.scripted import ScriptedPort, ack
from hydrocli.daq.serial_target import SerialTarget
from hydrocli.daq.target import Reading
from hydrocli.errors import DAQError
from hydrocli.stages.bench import consistency
from hydrocli.stages.bench import stage as bench


def serial(tmp_path, port, p=None):
    return bench.run(p or params(), context(tmp_path, target="serial", port=port))


# --------------------------------------------------------------------------- flags, setpoint
@pytest.mark.parametrize("loop", ["host", "device"])
def test_a_lost_fault_report_still_ends_the_run(tmp_path, loop):
    """The device trips at 0.1 s and its FAULT frame is lost: the latched stream says so."""
    with emulator("lostfault@0.1:4") as (port, dev), pytest.raises(DAQError) as e:
        serial(tmp_path, port, params(loop=loop))
    assert "DAQ latched its safe state" in str(e.value) and "no FAULT report" in str(e.value)
    assert dev.safe
    assert recording(tmp_path)["attrs"]["status"] == "aborted"


def test_a_device_that_keeps_fewer_setpoints_than_downloaded(tmp_path):
    with emulator("table@0:30") as (port, _), pytest.raises(DAQError) as e:
        serial(tmp_path, port, params(loop="device"))
    assert "setpoint table ran out at tick 30" in str(e.value)


class _Device:
    """A device-run target that replays DSAMPLE readings."""

    name, identity, link_errors = "scripted", "test", {}

    def __init__(self, readings):
        self.readings = list(readings)

    def read(self, timeout):
        return self.readings.pop(0)

    def heartbeat(self):
        pass

    def safe(self):
        return "scripted: safe"


def _ds(seq, setpoint, flags=0):
    return Reading(seq, seq / RATE, 0.0, 3e6, 3e6, 6e6, seq - 1, 0.0, setpoint, (1, 0, 0), flags)


LOCKS = Interlocks(force_limit=1.05e4, pressure_limit=9e6, force_range=1e4, sample_timeout=0.05)


def test_the_devices_setpoint_is_compared_with_the_download():
    readings = [_ds(0, 0.0), _ds(1, 5000.0), _ds(2, 0.0)]  # tick 2 runs another setpoint
    with pytest.raises(DAQError, match=r"setpoint at tick 2 is 0 N, 5000 N was downloaded"):
        run_loop(
            _Device(readings), None, np.r_[0.0, 5000.0, 5000.0, 5000.0], K_fF=1e-3,
            interlocks=LOCKS, device_run=True, rate=RATE,
        )  # fmt: skip


def test_the_latched_flag_without_a_fault_report_ends_the_run():
    readings = [_ds(0, 0.0), *(_ds(k, 0.0, P.FLAG_SAFE) for k in range(1, 8))]
    with pytest.raises(DAQError, match=r"5 samples to 5 with flag latched"):
        run_loop(
            _Device(readings), None, np.zeros(8), K_fF=1e-3, interlocks=LOCKS,
            device_run=True, rate=RATE,
        )  # fmt: skip


# --------------------------------------------------------------------------- before download
def _two_controllers(monkeypatch):
    rng = np.random.default_rng(1)
    h = 3
    w = {"W1": rng.normal(0, 0.3, (h, 4)), "b1": np.zeros(h), "W2": rng.normal(0, 0.3, (3, h))}
    w["b2"] = np.zeros(3)
    bp = BPPID(1 / RATE, h, (1, 4), (0.1, 0.5), (0, 0.1), weights=w, learning=False)
    found = {"pid": PID(CTRL.kp, CTRL.ki, CTRL.kd, 1 / RATE), "bp": bp}
    monkeypatch.setattr(bench, "_controllers", lambda params, ctx: found)


@pytest.mark.parametrize(
    "caps, message",
    [
        (5, r"bench: bp: .* cannot run a frozen BP-PID on its own \(IDENT capabilities: PID, "
            r"setpoint table; missing: frozen BP-PID\)"),
        (3, r"bench: pid: .* cannot run a PID on its own .*missing: setpoint table\)"),
    ],
)  # fmt: skip
def test_capabilities_are_honoured_before_any_download(tmp_path, monkeypatch, caps, message):
    """A PID-only device and a BP-PID to run: refused at once, naming the controller and the
    missing capability, before any controller runs or is downloaded."""
    _two_controllers(monkeypatch)
    with emulator(f"caps@0:{caps}") as (port, dev), pytest.raises(DAQError, match=message):
        serial(tmp_path, port, params(loop="device"))
    assert dev.download is None and dev.runs == 0


@pytest.mark.parametrize(
    "buffer, message",
    [
        (300, r"FIFO holds 300 samples, 1.50 s at 200 Hz; the protocol needs 2 s"),
        (500, r"the 3 s supervisor watchdog allows would overflow the device's FIFO \(500 "
              r"samples, 2.50 s at 200 Hz\): set stages.bench.supervisor_watchdog below 2.50 s"),
    ],
)  # fmt: skip
def test_the_fifo_is_checked_against_the_stall_it_must_ride_through(tmp_path, buffer, message):
    with emulator(buffer=buffer) as (port, dev), pytest.raises(DAQError, match=message):
        serial(tmp_path, port, params(loop="device"))
    assert dev.download is None


# --------------------------------------------------------------------------- acknowledgements
def test_a_lost_ack_is_answered_by_the_repeat():
    """The first CONFIGURE's ACK is lost: the host sends it again after 0.25 s."""
    cfg = P.Configure(100.0, valve_limit=24.0, watchdog=0.5)
    port = ScriptedPort(opened((cfg, []), (cfg, [ack])))
    t = SerialTarget("scripted", transport=port, reply_timeout=2.0)
    t.open()
    t0 = time.monotonic()
    t.configure(cfg)
    assert 0.2 < time.monotonic() - t0 < 1.0
    port.assert_done()


def test_a_start_whose_ack_is_lost_is_answered_by_its_first_sample():
    sample = P.Sample(0, 0.0, P.NO_SEQ, 0.0, (0.0, 3e6, 3e6, 6e6))
    cfg = P.Configure(100.0, valve_limit=24.0, watchdog=0.5)
    port = ScriptedPort(opened((cfg, [ack]), (P.Start(), [sample])))
    t = SerialTarget("scripted", transport=port, reply_timeout=2.0)
    t.open()
    t.configure(cfg)
    t0 = time.monotonic()
    t.start()
    assert time.monotonic() - t0 < 0.2  # not a retry: the sample showed the run started
    assert t.read(0.1).seq == 0
    port.assert_done()


def test_a_repeated_start_refused_as_bad_state_means_the_first_one_runs():
    nack_state = lambda f: P.Nack(f.seq, f.type, P.NackReason.BAD_STATE)  # noqa: E731
    cfg = P.Configure(100.0, valve_limit=24.0, watchdog=0.5)
    port = ScriptedPort(opened((cfg, [ack]), (P.Start(), []), (P.Start(), [nack_state])))
    t = SerialTarget("scripted", transport=port, reply_timeout=2.0)
    t.open()
    t.configure(cfg)
    t.start()
    port.assert_done()


def test_an_unanswered_command_gives_up_after_its_copies():
    cfg = P.Configure(100.0)
    port = ScriptedPort(opened(*[(cfg, [])] * 4))
    t = SerialTarget("scripted", transport=port, reply_timeout=1.2)
    t.open()
    with pytest.raises(DAQError, match=r"no ACK for CONFIGURE within 1.2 s \(4 copies sent\)"):
        t.configure(cfg)


# --------------------------------------------------------------------------- supervision
def test_heartbeats_go_on_while_no_sample_arrives(tmp_path):
    """The stream stalls: while the host waits out its 0.5 s, its heartbeats keep the
    device's 0.5 s supervisor from firing (the host, not the device, ends the run)."""
    with emulator("stall@0.1") as (port, dev), pytest.raises(DAQError, match="stream stalled"):
        serial(tmp_path, port, params(loop="device", supervisor_watchdog=0.5))
    assert not dev.safe  # no device watchdog trip: it heard from the host all along


def test_a_trip_between_runs_is_named_and_the_run_kept(tmp_path, monkeypatch):
    """The device's watchdog (50 ms) fires between the run's last VALVE and its STOP (the
    host is slow to stop): the run's data stands, the results name the controller."""
    real = bench.run_loop

    def slow_to_stop(*a, **kw):
        out = real(*a, **kw)
        time.sleep(0.2)
        return out

    monkeypatch.setattr(bench, "run_loop", slow_to_stop)
    with emulator() as (port, _):
        out = serial(tmp_path, port, params(watchdog=0.05))
    after = out.results["controllers"]["pid"]["after_run"]
    assert after.startswith("pid: after its last sample, before STOP: DAQ fault: watchdog")
    assert recording(tmp_path)["attrs"]["status"] == "complete"


class _Slow(PID):
    """A host-run controller that takes 1.5 periods: every command arrives late."""

    def update(self, r, y):
        time.sleep(1.5 / RATE)
        return super().update(r, y)


def test_late_commands_in_host_run_are_bounded():
    with emulator() as (port, _):
        t = SerialTarget(port)
        try:
            t.open()
            t.configure(P.Configure(RATE, valve_limit=24.0, watchdog=0.5))
            t.start()
            lock = Interlocks(force_limit=1.05e4, pressure_limit=9e6, force_range=1e4,
                              sample_timeout=0.5)  # fmt: skip
            with pytest.raises(DAQError, match=r"host-run: \d+ of 50 commands late"):
                run_loop(
                    t, _Slow(CTRL.kp, CTRL.ki, CTRL.kd, 1 / RATE), np.full(200, 5000.0),
                    K_fF=1e-3, interlocks=lock,
                )  # fmt: skip
        finally:
            t.close()


# --------------------------------------------------------------------------- device rate
def _timing(**kw):
    t = {"rate": 1000.0, "device_jitter_p99": 3e-3, "device_jitter_max": 9e-3, "samples": 10001}
    return {"timing": {**t, **kw}}


def test_the_device_rate_check_uses_the_mean_period():
    """A device catching up in bursts: median period 0.068 ms, mean 1.001 ms -- it keeps
    its rate (the median alone failed it)."""
    s = _timing(device_period_p50=0.068e-3, device_period_mean=1.001e-3)
    c = consistency._device_rate("pid", s, params())
    assert c["passed"] and "mean period 1.001 ms" in c["message"]


def test_a_slow_crystal_fails_the_host_rate_check():
    """Stamps that claim 1 kHz, 979.9 Hz by the host's clock over 10 s (3 ms jitter)."""
    s = _timing(host_rate=979.9, period_p99=1.0e-3 + 3e-3)
    c = consistency._host_rate("pid", s, params())
    assert not c["passed"] and "measured 979.9 Hz" in c["message"]
    ok = consistency._host_rate("pid", _timing(host_rate=999.2, period_p99=4e-3), params())
    assert ok["passed"]
