"""The emulator's device logic, driven tick by tick (no port, no clock)."""

import numpy as np
import pytest

from hydrocli.daq import protocol as P
from hydrocli.daq.emulator import Device, FaultSpec, parse_fault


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
