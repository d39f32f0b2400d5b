"""The emulator's device logic, driven tick by tick (no port, no clock)."""

import contextlib

import numpy as np
import pytest

from hydrocli.daq import protocol as P
from hydrocli.daq.emulator import Device, FaultSpec, parse_fault
from hydrocli.daq.target import device_limits


class FakePlant:
    """First-order force response to the valve volts (enough to exercise the protocol)."""

    f = 0.0

    def reset(self):
        self.f = 0.0

    def advance(self, u, duration):
        if duration:
            self.f += (1000.0 * u - self.f) * min(1.0, duration / 0.01)
        return {"force": self.f, "p1": 3e6 + self.f / 2e-3 / 2, "p2": 3e6, "p_s": 6e6}


def messages(data: bytes) -> list:
    frames, _, _ = P.decode_frames(data)
    return [P.decode(f) for f in frames]


def device(*faults, rate=100.0, **cfg) -> Device:
    d = Device(FakePlant(), np.random.default_rng(0), faults=tuple(faults))
    (ack,) = messages(d.handle(P.encode(P.Configure(rate, **cfg), 1)))
    assert isinstance(ack, P.Ack) and ack.ref_seq == 1
    (ack,) = messages(d.handle(P.encode(P.Start(), 2)))
    assert isinstance(ack, P.Ack) and d.streaming
    return d


def run(d: Device, n: int, volts: float = 1.0) -> list:
    out = []
    for _ in range(n):
        got = messages(d.tick())
        out += got
        for m in got:
            if isinstance(m, P.Sample):
                d.handle(P.encode(P.Valve(m.sample_seq, volts), 9))
    return out


def test_handshake_and_refusals():
    d = Device(FakePlant(), np.random.default_rng(0))
    (ident,) = messages(d.handle(P.encode(P.Hello(), 0)))
    assert ident.version == P.VERSION and "emulator" in ident.identity
    (nack,) = messages(d.handle(P.encode(P.Start(), 1)))
    assert isinstance(nack, P.Nack) and nack.reason == P.NackReason.NOT_CONFIGURED
    (nack,) = messages(d.handle(P.encode(P.Configure(1e6), 2)))
    assert nack.reason == P.NackReason.BAD_CONFIG
    (nack,) = messages(d.handle(P.encode_frame(0x55, 3, b"")))
    assert nack.reason == P.NackReason.UNKNOWN_TYPE


def test_samples_are_device_timed_and_echo_the_applied_command():
    d = device(rate=200.0)
    samples = [m for m in run(d, 20) if isinstance(m, P.Sample)]
    assert [s.sample_seq for s in samples] == list(range(20))
    assert samples[5].timestamp == pytest.approx(5 / 200.0)
    assert samples[0].cmd_seq == -1
    assert all(s.cmd_seq == s.sample_seq - 1 for s in samples[1:])
    assert samples[-1].values[0] > 500.0  # the plant responded to the 1 V command
    assert len(samples[0].values) == 4


def test_watchdog_puts_the_valve_at_zero():
    d = device(rate=100.0, watchdog=0.03)
    run(d, 5)
    out = []
    for _ in range(6):  # host goes silent
        out += messages(d.tick())
    faults = [m for m in out if isinstance(m, P.Fault)]
    assert len(faults) == 1 and faults[0].code == P.FaultCode.WATCHDOG
    assert d.safe and d.u == 0.0
    assert [m for m in out if isinstance(m, P.Sample)][-1].valve == 0.0
    run(d, 3, volts=5.0)  # commands after a trip are ignored until the next START
    assert d.u == 0.0


def test_device_force_limit_and_overshoot_fault():
    d = device(FaultSpec("overshoot", 0.05), rate=100.0, force_limit=4000.0)
    out = run(d, 10)
    faults = [m for m in out if isinstance(m, P.Fault)]
    assert faults and faults[0].code == P.FaultCode.FORCE_LIMIT
    over = [m for m in out if isinstance(m, P.Sample) and m.values[0] > 4000.0]
    assert over[0].values[0] == pytest.approx(1.2 * 4000.0)
    assert d.safe and d.u == 0.0


def test_drop_and_crc_faults():
    d = device(FaultSpec("drop", 0.05, 3), rate=100.0)
    seqs = [m.sample_seq for m in run(d, 12) if isinstance(m, P.Sample)]
    assert seqs == [0, 1, 2, 3, 4, 8, 9, 10, 11]
    d = device(FaultSpec("crc", 0.02, 2), rate=100.0)
    data = b"".join(d.tick() for _ in range(6))
    frames, _, errors = P.decode_frames(data)
    assert sum(e.kind == "crc" for e in errors) == 2 and len(frames) == 4


def test_stuck_sensor_stall_and_disconnect():
    d = device(FaultSpec("stuck", 0.03, 123.0), rate=100.0)
    forces = [m.values[0] for m in run(d, 8) if isinstance(m, P.Sample)]
    assert forces[3:] == [123.0] * 5
    d = device(FaultSpec("stall", 0.05))
    assert len([m for m in run(d, 10) if isinstance(m, P.Sample)]) == 5
    d = device(FaultSpec("disconnect", 0.02))
    run(d, 5)
    assert d.disconnected


def test_stop_acknowledged_and_valve_zero():
    d = device()
    run(d, 3, volts=2.0)
    assert d.u == 2.0
    (ack,) = messages(d.handle(P.encode(P.Stop(), 7)))
    assert isinstance(ack, P.Ack) and not d.streaming and d.u == 0.0
    assert d.tick() == b""


@pytest.mark.parametrize(
    "text, spec",
    [
        ("drop@0.2:5", FaultSpec("drop", 0.2, 5.0)),
        ("stall@1", FaultSpec("stall", 1.0, None)),
        ("crc@0", FaultSpec("crc", 0.0, 10.0)),
        ("stuck@0.5:100", FaultSpec("stuck", 0.5, 100.0)),
    ],
)
def test_parse_fault(text, spec):
    assert parse_fault(text) == spec


@pytest.mark.parametrize("text", ["melt@1", "drop@x", "stall@-1"])
def test_parse_fault_rejects(text):
    with pytest.raises(ValueError):
        parse_fault(text)


# --------------------------------------------------------------------------- issue 16
def test_nan_valve_is_refused_and_never_applied():
    """Before: a NaN command was applied; the plant went NaN and |nan| > limit never tripped."""
    d = device()
    run(d, 2, volts=1.0)
    (nack,) = messages(d.handle(P.encode(P.Valve(2, float("nan")), 5)))
    assert isinstance(nack, P.Nack) and nack.reason == P.NackReason.BAD_PAYLOAD
    assert d.u == 1.0


def test_nan_channel_trips_fault_4():
    d = device(FaultSpec("nan", 0.02, 2.0), rate=100.0)
    out = run(d, 5)
    faults = [m for m in out if isinstance(m, P.Fault)]
    assert [f.code for f in faults] == [P.FaultCode.SENSOR] and d.safe


@pytest.mark.parametrize("code", [4, 5, 6])
def test_injected_fault_codes_latch(code):
    d = device(FaultSpec("fault", 0.02, float(code)), rate=100.0)
    out = run(d, 6, volts=2.0)
    assert [m.code for m in out if isinstance(m, P.Fault)] == [code]
    samples = [m for m in out if isinstance(m, P.Sample)]
    assert len(samples) == 6 and samples[-1].valve == 0.0  # still streaming, at 0 V


def test_version_negotiation():
    d = Device(FakePlant(), np.random.default_rng(0))
    (ident,) = messages(d.handle(P.encode(P.Hello(2), 0)))
    assert ident.version == 2 and ident.buffer > 0 and ident.capabilities == 7
    v1 = Device(FakePlant(), np.random.default_rng(0), max_version=1)
    (ident,) = messages(v1.handle(P.encode(P.Hello(2), 0)))
    assert ident.version == 1  # a v1 device answers in its own version
    (nack,) = messages(d.handle(P.encode(P.Hello(0), 1)))
    assert isinstance(nack, P.Nack) and nack.reason == P.NackReason.BAD_VERSION


def test_replies_in_each_state():
    d = Device(FakePlant(), np.random.default_rng(0))
    (ack,) = messages(d.handle(P.encode(P.Stop(), 1)))  # STOP while idle
    assert isinstance(ack, P.Ack)
    assert messages(d.handle(P.encode(P.Valve(0, 1.0), 2))) == []  # VALVE while stopped
    assert d.u == 0.0
    d = device()
    (nack,) = messages(d.handle(P.encode(P.Start(), 3)))  # START while streaming
    assert nack.reason == P.NackReason.BAD_STATE


def _v2_device(*faults, rate=100.0, ctrl=None, profile=(0.0, 2.0, 2.0, 2.0)):
    d = Device(FakePlant(), np.random.default_rng(0), faults=tuple(faults))
    messages(d.handle(P.encode(P.Hello(2), 0)))
    ctrl = ctrl or P.PidGains(0.5, 0.25, 0.0, 10.0, 0.0, 2.0**-10)
    for i, m in enumerate([P.Configure(rate, valve_limit=10.0, watchdog=0.5), ctrl]):
        (ack,) = messages(d.handle(P.encode(m, i + 1, 2)))
        assert isinstance(ack, P.Ack), ack
    (ack,) = messages(d.handle(P.encode(P.Setpoints(0, tuple(1e3 * v for v in profile)), 3, 2)))
    assert isinstance(ack, P.Ack)
    (ack,) = messages(d.handle(P.encode(P.Start(P.StartMode.DEVICE_RUN), 4, 2)))
    assert isinstance(ack, P.Ack)
    return d


def test_device_run_uses_the_simulator_controller_code():
    """The emulator's loop is hydrocli.control.pid.PID on the table, tick by tick."""
    from hydrocli.control.pid import PID

    d = _v2_device()
    out = [m for _ in range(10) for m in messages(d.tick())]
    assert all(isinstance(m, P.DSample) for m in out)
    assert [m.sample_seq for m in out] == list(range(10))
    ref = PID(0.5, 0.25, 0.0, 0.01, 10.0)
    for m in out:
        kf = 2.0**-10
        assert m.valve == pytest.approx(ref.update(m.setpoint * kf, m.values[0] * kf))
        assert m.gains == (0.5, 0.25, 0.0)
    assert [bool(m.flags & P.FLAG_HELD) for m in out] == [False] * 4 + [True] * 6
    assert out[-1].values[0] > 100.0  # the loop closed on the plant


def test_device_run_frozen_bppid():
    from hydrocli.control.bppid import BPPID

    ref = BPPID(0.01, hidden=3, rng=np.random.default_rng(2), learning=False)
    w = ref.weights
    msg = P.BppidWeights(
        3,
        tuple(ref.lo),
        tuple(ref.span),
        ref.output_limit,
        0.0,
        ref.signal_scale,
        1e-3,
        tuple(w["W1"].ravel()),
        tuple(w["b1"]),
        tuple(w["W2"].ravel()),
        tuple(w["b2"]),
    )
    d = _v2_device(ctrl=msg)
    ref = d.controller  # built from the downloaded (float32) weights
    out = [m for _ in range(5) for m in messages(d.tick())]
    assert isinstance(ref, BPPID) and not ref.learning
    assert len({m.gains for m in out}) > 1  # the frozen network still schedules the gains


def test_device_run_watchdog_counts_any_host_frame():
    d = _v2_device(rate=100.0)
    for _ in range(30):
        d.tick()
        d.handle(P.encode(P.Heartbeat(), 9, 2))
    assert not d.safe
    out = [m for _ in range(60) for m in messages(d.tick())]  # 0.6 s without a frame
    assert [m.code for m in out if isinstance(m, P.Fault)] == [P.FaultCode.WATCHDOG]
    assert out[-1].flags & P.FLAG_SAFE and out[-1].valve == 0.0


def test_device_run_refusals():
    d = Device(FakePlant(), np.random.default_rng(0))
    messages(d.handle(P.encode(P.Hello(2), 0)))
    messages(d.handle(P.encode(P.Configure(100.0), 1, 2)))
    (nack,) = messages(d.handle(P.encode(P.Start(1), 2, 2)))  # no controller, no table
    assert nack.reason == P.NackReason.NOT_CONFIGURED
    bad = P.PidGains(-1.0, 0.0, 0.0, 10.0, 0.0, 1e-3)
    (nack,) = messages(d.handle(P.encode(bad, 3, 2)))
    assert nack.reason == P.NackReason.BAD_PAYLOAD


@pytest.mark.parametrize(
    "kind, errors",
    [("truncate", {"crc"}), ("fakelen", {"crc"}), ("garbage", {"garbage"})],
)
def test_frame_faults_cost_at_most_their_frame(kind, errors):
    d = device(FaultSpec(kind, 0.02, 2.0), rate=100.0)
    dec = P.Decoder()
    seqs = []
    for _ in range(8):
        frames, _ = dec.feed(d.tick())
        msgs = [P.decode(f) for f in frames]
        seqs += [m.sample_seq for m in msgs if isinstance(m, P.Sample)]
    lost = set(range(8)) - set(seqs)
    assert len(lost) <= 2 if kind != "garbage" else lost == set()
    assert {k for k, v in dec.errors.items() if v} & (errors | {"length", "header"})


def test_tcp_addresses_are_validated():
    from hydrocli.daq.emulator_link import split_tcp

    assert split_tcp("127.0.0.1:5555") == ("127.0.0.1", 5555)
    with pytest.raises(ValueError, match="port 99999 is not within 0 .. 65535"):
        split_tcp("127.0.0.1:99999")
    for everyone in ("0.0.0.0:0", ":5555", "[::]:0"):
        with pytest.raises(ValueError, match="every network interface.*--listen-all"):
            split_tcp(everyone)
    assert split_tcp("0.0.0.0:0", allow_all=True) == ("0.0.0.0", 0)


@pytest.mark.parametrize(
    "args, message",
    [
        (["--tcp", "127.0.0.1:99999"], "port 99999 is not within 0 .. 65535"),
        (["--tcp", "0:0"], "every network interface"),
        (["--tcp", "0.0.0.0:0"], "every network interface"),
        (["--pty", "--fault", "melt@1"], "unknown fault 'melt'"),
    ],
)
def test_cli_emulator_bad_link_is_exit_2(args, message):
    """Before: --tcp 127.0.0.1:99999 was an internal error and 0:0 bound every interface."""
    from typer.testing import CliRunner

    from hydrocli.cli import app

    res = CliRunner().invoke(app, ["daq-emulator", "quick", *args])
    assert res.exit_code == 2 and message in res.output


def test_a_connection_reset_does_not_kill_the_emulator():
    """Before: a client that reset its connection (RST) killed the emulator's serve loop."""
    import socket
    import struct
    import threading
    import time

    from hydrocli.daq.emulator_link import serve

    d = device()
    d.streaming = False
    urls, stop = [], threading.Event()
    th = threading.Thread(
        target=serve,
        args=(d,),
        kwargs={"tcp": "127.0.0.1:0", "announce": urls.append, "should_stop": stop.is_set},
        daemon=True,
    )
    th.start()
    try:
        while not urls:
            time.sleep(0.01)
        host, port = urls[0].removeprefix("socket://").rsplit(":", 1)
        for _ in range(2):  # reset mid-stream, twice
            s = socket.create_connection((host, int(port)))
            s.sendall(P.encode(P.Start(), 1))
            time.sleep(0.05)
            s.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
            s.close()  # RST, with samples still being sent
            time.sleep(0.1)
        assert th.is_alive()
        s = socket.create_connection((host, int(port)))
        s.sendall(P.encode(P.Hello(1), 0))
        s.settimeout(2.0)
        got = b""
        while not P.decode_frames(got)[0]:
            got += s.recv(4096)
        assert isinstance(P.decode(P.decode_frames(got)[0][0]), P.Ident)
        s.close()
    finally:
        stop.set()
        th.join(5)


def test_the_trip_sample_carries_the_valve_held_before_the_check():
    """Section 6: the SAMPLE that shows the trip carries the command held while it was
    measured; the FAULT follows it; later SAMPLEs show 0 V."""
    d = device(FaultSpec("overshoot", 0.05), rate=100.0, force_limit=4000.0)
    out = run(d, 8, volts=1.5)
    i = next(j for j, m in enumerate(out) if isinstance(m, P.Fault))
    trip, after = out[i - 1], [m for m in out[i + 1 :] if isinstance(m, P.Sample)]
    assert isinstance(trip, P.Sample) and trip.values[0] > 4000.0 and trip.valve == 1.5
    assert after and all(m.valve == 0.0 and m.cmd_seq == -1 for m in after)


# --------------------------------------------------------------------------- timing (round 3)
class FakeCPU:
    """CPU time of the emulator thread: 1 us per reading (a tick computes in a few us)."""

    def __init__(self):
        self.t = 0.0

    def __call__(self):
        self.t += 1e-6
        return self.t


def _timed_device(*faults, rate=100.0, mode=P.StartMode.DEVICE_RUN, ctrl=None):
    d = Device(FakePlant(), np.random.default_rng(0), faults=tuple(faults), cpu_clock=FakeCPU())
    messages(d.handle(P.encode(P.Hello(2), 0)))
    ctrl = ctrl or P.PidGains(0.5, 0.25, 0.0, 10.0, 0.0, 2.0**-10)
    stats = []
    d.on_run_end = stats.append
    for i, m in enumerate(
        [P.Configure(rate, valve_limit=10.0, watchdog=5.0), ctrl, P.Setpoints(0, (1e3,))]
    ):
        (ack,) = messages(d.handle(P.encode(m, i + 1, 2)))
        assert isinstance(ack, P.Ack), ack
    (ack,) = messages(d.handle(P.encode(P.Start(mode), 4, 2)))
    assert isinstance(ack, P.Ack)
    return d, stats


def test_a_slow_computation_is_a_device_overrun():
    """Ticks 5..7 compute for 1.5 periods (CPU): three overruns, in DSAMPLE from the next
    tick on and in the run's statistics."""
    d, stats = _timed_device(FaultSpec("slow", 0.05, 3.0))
    out = [m for _ in range(12) for m in messages(d.tick())]
    assert [m.overruns for m in out] == [0] * 6 + [1, 2] + [3] * 4
    messages(d.handle(P.encode(P.Stop(), 9, 2)))
    (s,) = stats
    assert s["ticks"] == 12 and s["overruns"] == 3 and s["compute_max"] >= 0.015
    assert s["late_ticks"] == 0  # the emulator woke on time: nothing else to blame


def test_waking_late_is_the_emulators_latency_not_a_device_overrun():
    """The emulator woke 50 ms late for ticks 3..7 (its thread descheduled): no overrun;
    the latency is in the run's statistics, and the stamps are the clock's readings."""
    d, stats = _timed_device()
    late = {3: 0.05, 4: 0.041, 5: 0.032, 6: 0.023, 7: 0.014}
    out = []
    for k in range(10):
        stamp = k / 100.0 + late.get(k, 2e-5)
        out += messages(d.tick(stamp, late.get(k, 2e-5)))
    assert [m.overruns for m in out] == [0] * 10
    assert [m.timestamp for m in out] == pytest.approx(
        [k / 100 + late.get(k, 2e-5) for k in range(10)], abs=1e-6
    )
    messages(d.handle(P.encode(P.Stop(), 9, 2)))
    (s,) = stats
    assert s["overruns"] == 0 and s["late_ticks"] == 5 and s["latency_max"] == 0.05


def test_device_run_computation_delay():
    """A downloaded PID with a one-tick computation delay applies at tick k the output
    computed at k - 1 (hydrocli.control.pid.PID with delay=1, tick by tick)."""
    from hydrocli.control.pid import PID

    d, _ = _timed_device(ctrl=P.PidGains(0.5, 0.25, 0.0, 10.0, 0.0, 2.0**-10, delay=1))
    out = [m for _ in range(8) for m in messages(d.tick())]
    ref = PID(0.5, 0.25, 0.0, 0.01, 10.0, delay=1)
    kf = 2.0**-10
    assert out[0].valve == 0.0
    for m in out:
        assert m.valve == pytest.approx(ref.update(m.setpoint * kf, m.values[0] * kf))
    assert out[-1].valve != 0.0


def test_run_link_keeps_an_absolute_schedule_through_a_late_wake_up():
    """run_link over a pty with a clock that jumps 50 ms at tick 20 (as if the
    emulator's thread were descheduled): it catches the due ticks up, stamps them with the
    clock's readings, and counts no overrun (the computation is measured in CPU time)."""
    import os
    import time
    import tty

    from hydrocli.daq.emulator_link import _Link, run_link

    d, stats = _timed_device(mode=P.StartMode.HOST_RUN)
    jump = {"at": None}

    def clock():
        if jump["at"] is None and d.k >= 20:
            jump["at"] = time.perf_counter()
        return time.perf_counter() + (0.05 if jump["at"] is not None else 0.0)

    master, slave = os.openpty()
    tty.setraw(slave)
    guard = time.monotonic() + 60  # a hang guard only
    link = _Link(fd=master)
    try:
        d.streaming = False  # START again, under run_link's clock
        messages(d.handle(P.encode(P.Start(), 5, 2)))
        run_link(link, d, clock=clock, should_stop=lambda: d.k >= 40 or time.monotonic() > guard)
        os.set_blocking(slave, False)
        data = b""
        with contextlib.suppress(BlockingIOError):
            while chunk := os.read(slave, 1 << 16):
                data += chunk
    finally:
        link.close()
        os.close(slave)
    samples = [m for m in messages(data) if isinstance(m, P.Sample)]
    assert [m.sample_seq for m in samples] == list(range(40))
    lags = [m.timestamp - m.sample_seq / 100.0 for m in samples]
    assert min(lags) > -2e-6  # never early: an absolute schedule
    # the clock jumped after tick 19 ran, so tick 20 ran at least 40 ms late: stamped so
    assert lags[20] >= 0.04 - 2e-6
    d.end_run()
    s = stats[-1]
    assert s["overruns"] == 0 and s["late_ticks"] >= 3 and s["latency_max"] >= 0.04


def test_cpu_time_the_machine_charges_once_is_interference_not_an_overrun():
    """Tick 4's CPU time jumps by two periods once (an interrupt or hypervisor exit charged
    to the thread): re-timed, the computation is fast, so it is no overrun; the run says
    how many ticks that happened to."""
    d, stats = _timed_device()
    cpu = d.cpu_clock
    calls = {"n": 0}  # readings during tick 4

    def jumpy():
        calls["n"] += d.k == 4
        if calls["n"] == 2:  # inside tick 4's computation (its first reading is the start)
            cpu.t += 0.02
        return cpu()

    d.cpu_clock = jumpy
    out = [m for _ in range(8) for m in messages(d.tick())]
    assert [m.overruns for m in out] == [0] * 8
    messages(d.handle(P.encode(P.Stop(), 9, 2)))
    (s,) = stats
    assert s["overruns"] == 0 and s["interfered"] == 1 and s["compute_max"] >= 0.02


def test_device_limits_report_the_first_channel_over_as_the_firmware_does():
    """The emulator and the simulator's device-run share one check: force first, then the
    pressures in channel order (device.c), so p1 is reported though p_s is higher."""
    cfg = P.Configure(1000.0, force_limit=1e4, pressure_limit=2e7)
    fault = device_limits(cfg, (0.0, 2.1e7, 0.0, 2.5e7))
    assert fault is not None and fault.code == P.FaultCode.PRESSURE_LIMIT
    assert fault.value == 2.1e7 and "pressure 21.00 MPa beyond 20.00 MPa" in fault.text
    assert device_limits(cfg, (1.5e4, 2.1e7, 0.0, 0.0)).code == P.FaultCode.FORCE_LIMIT
    assert device_limits(cfg, (0.0, float("nan"), 0.0, 0.0)).code == P.FaultCode.SENSOR
    assert device_limits(cfg, (9e3, 1.9e7, 1.9e7, 1.9e7)) is None
