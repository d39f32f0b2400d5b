"""The host driver against a scripted device (expected request/response pairs, no timing):
handshake and version negotiation, the truthful safe sequence, NACKs and FAULTs mid-run, and
a device-run exchange."""

import numpy as np
import pytest
from conftest import PAPER_GAINS

from hydrocli.daq import protocol as P
from hydrocli.daq.loop import Interlocks, run_loop
from hydrocli.daq.scripted import ScriptedPort, ack, nack
from hydrocli.daq.serial_target import SerialTarget
from hydrocli.errors import DAQError

IDENT2 = P.Ident(2, 5000.0, "acme sn 1", 7, 4096, 1 << 16)
IDENT1 = P.Ident(1, 5000.0, "old acme")
CFG = P.Configure(100.0, valve_limit=24.0, watchdog=0.5)
LOCKS = Interlocks(force_limit=1.05e4, pressure_limit=9e6, force_range=1e4, sample_timeout=0.05)


def target(script, **kw) -> tuple[SerialTarget, ScriptedPort]:
    port = ScriptedPort(script, ignore=(P.Heartbeat,))
    return SerialTarget("scripted", transport=port, reply_timeout=0.3, **kw), port


def opened(*script, ident=IDENT2):
    return [(P.Stop(), []), (P.Hello(2), [ident]), *script]


def test_v2_handshake():
    t, port = target(opened())
    t.open()
    port.assert_done()
    assert t.version == 2 and t.identity == "acme sn 1" and t.buffer == 4096
    assert t.can_run_on_device


def test_a_v1_device_keeps_working():
    t, port = target(opened((CFG, [ack]), ident=IDENT1))
    t.open()
    t.configure(CFG)
    port.assert_done()
    assert t.version == 1 and not t.can_run_on_device
    assert port.inbox == b""
    with pytest.raises(DAQError, match="needs protocol v2; the device speaks v1"):
        t.start(P.StartMode.DEVICE_RUN)


def test_nack_to_hello_v2_falls_back_to_v1():
    script = [
        (P.Stop(), []),
        (P.Hello(2), [nack(P.NackReason.BAD_VERSION)]),
        (P.Hello(1), [IDENT1]),
    ]
    t, port = target(script)
    t.open()
    port.assert_done()
    assert t.version == 1


@pytest.mark.parametrize(
    "replies, message",
    [
        (
            [[nack(P.NackReason.BAD_VERSION)], [nack(P.NackReason.BAD_VERSION)]],
            r"device refused HELLO v1 \(bad version\)",
        ),
        ([[nack(P.NackReason.BAD_STATE)]], r"device refused HELLO v2 \(bad state\)"),
        (
            [[P.encode_frame(P.MsgType.IDENT, 0, b"\x01\x00\x00")]],
            r"malformed IDENT .*3 B.*at least 5 B",
        ),
        ([[P.Ident(3, 5000.0, "future")]], "answered HELLO v2 with protocol v3"),
        ([[]], r"no reply to HELLO within 0.3 s"),
    ],
)
def test_handshake_errors_say_what_happened(replies, message):
    """Before: a NACK to HELLO and a short IDENT were both 'no reply to HELLO'."""
    hellos = [P.Hello(2), P.Hello(1)]
    script = [(P.Stop(), [])] + [(hellos[i], r) for i, r in enumerate(replies)]
    t, _ = target(script)
    with pytest.raises(DAQError, match=message):
        t.open()


class DeadPort(ScriptedPort):
    """Every write fails, as on a port whose device has gone."""

    def write(self, data):
        raise OSError(5, "Input/output error")


def test_safe_tries_every_step_and_says_what_failed():
    """Before: VALVE, STOP and flush shared one suppress block (STOP never tried once VALVE
    failed) and the message claimed 'valve set to 0 V, stream stopped' regardless."""
    t = SerialTarget("dead", transport=DeadPort([]))
    report = t.safe()
    assert report.startswith("VALVE 0 V not sent (link lost while sending VALVE")
    assert "STOP not sent (link lost while sending STOP" in report


@pytest.mark.parametrize(
    "stop_replies, outcome",
    [
        ([ack], "VALVE 0 V sent, STOP acknowledged"),
        ([], "VALVE 0 V sent, STOP sent, not acknowledged within 0.05 s"),
        ([nack(P.NackReason.BAD_STATE)], "VALVE 0 V sent, STOP refused (bad state)"),
    ],
)
def test_safe_reports_the_stop_acknowledgement(stop_replies, outcome):
    script = opened((P.Valve(P.NO_SEQ, 0.0), []), (P.Stop(), stop_replies))
    t, port = target(script, safe_timeout=0.05)
    t.open()
    assert t.safe() == outcome
    port.assert_done()


def samples(n, start=0, rate=100.0, **kw):
    return [
        P.Sample(k, k / rate, k - 1, 0.0, kw.get("values", (100.0, 3e6, 3e6, 6e6)))
        for k in range(start, start + n)
    ]


def test_unsolicited_nack_mid_run_ends_the_run():
    """Before: a NACK while streaming was skipped; section 6 says it ends the run."""
    t, port = target(
        opened((CFG, [ack]), (P.Start(), [ack, *samples(1)]))
        + [(P.Valve(0, 0.0), [nack(P.NackReason.BAD_PAYLOAD)])],
    )
    t.open()
    t.configure(CFG)
    t.start()
    t.read(0.1)
    t.write_valve(0.0, 0)
    with pytest.raises(DAQError, match=r"device refused VALVE \(seq \d+\): bad payload"):
        t.read(0.1)


def test_non_finite_valve_is_never_sent():
    t, port = target(opened())
    t.open()
    with pytest.raises(DAQError, match="non-finite valve command"):
        t.write_valve(float("nan"), 3)
    assert not any(isinstance(m, P.Valve) for m in port.sent)


class Zero:
    gains = (0.0, 0.0, 0.0)

    def update(self, r, y):
        return 0.0


def test_host_reads_on_after_a_fault_so_the_trip_is_recorded():
    """Before: the host stopped reading at FAULT; section 5 says the device keeps streaming
    (valve 0 V) so the trip can be recorded."""
    trip = P.Sample(3, 0.03, 2, 0.0, (9000.0, 3e6, 3e6, 6e6))
    fault = P.Fault(int(P.FaultCode.FORCE_LIMIT), 9000.0, "force 9000 N beyond 8000 N")
    after = [P.Sample(k, k / 100, -1, 0.0, (8900.0, 3e6, 3e6, 6e6)) for k in (4, 5)]
    script = opened((CFG, [ack]), (P.Start(), [ack, *samples(1)]))
    script += [(P.Valve(k, 0.0), samples(1, k + 1)) for k in range(2)]
    script += [(P.Valve(2, 0.0), [trip, fault, *after])]
    script += [(P.Valve(3, 0.0), [])]  # the host answers the trip sample before the FAULT
    script += [(P.Valve(P.NO_SEQ, 0.0), []), (P.Stop(), [ack])]
    t, port = target(script)
    t.open()
    t.configure(CFG)
    t.start()
    with pytest.raises(DAQError, match="DAQ fault: force limit.*STOP acknowledged; 6 samples"):
        run_loop(t, Zero(), np.zeros(100), K_fF=1e-3, interlocks=LOCKS)
    port.assert_done()


def test_device_run_exchange():
    """Controller and profile downloaded, device-run START, DSAMPLEs recorded as sent."""
    pid = P.PidGains(2.0, 0.1, 0.0, 24.0, 0.0, 1e-3)
    profile = np.r_[np.zeros(2), np.full(200, 5000.0)]
    chunks = [
        (P.Setpoints(i, tuple(profile[i : i + P.MAX_SETPOINTS])), [ack])
        for i in range(0, profile.size, P.MAX_SETPOINTS)
    ]
    ds = [
        P.DSample(
            k, k / 100, profile[k], 0.5 * k, (2.0, 0.1, 0.0), 0, k // 3, (10.0 * k, 3e6, 3e6, 6e6)
        )
        for k in range(5)
    ]
    script = opened((CFG, [ack]), (pid, [ack]), *chunks, (P.Start(1), [ack, *ds]))
    t, port = target(script)
    t.open()
    t.configure(CFG)
    t.load_controller(pid)
    t.load_setpoints(0, profile)
    t.start(P.StartMode.DEVICE_RUN)
    res = run_loop(t, None, profile[:5], K_fF=1e-3, interlocks=LOCKS, device_run=True)
    port.assert_done()
    d = res.data
    assert d["seq"].tolist() == list(range(5)) and d["command"].tolist() == profile[:5].tolist()
    assert d["valve"].tolist() == [0.5 * k for k in range(5)] == d["valve_applied"].tolist()
    assert d["kp"].tolist() == [2.0] * 5
    assert d["overrun"].tolist() == [0, 0, 0, 1, 0]  # the device's own late ticks
    assert any(isinstance(m, P.Heartbeat) for m in port.sent)


def test_bench_closes_the_port_when_the_handshake_fails(tmp_path):
    """Before: target.open() sat outside bench.run's try/finally, so a failed handshake left
    the port open."""
    from hydrocli.manifest import Bench, ControllerConfig
    from hydrocli.stages.base import StageContext
    from hydrocli.stages.bench import stage as bench

    port = ScriptedPort([(P.Stop(), []), (P.Hello(2), [nack(P.NackReason.BAD_STATE)])])
    ctx = StageContext(
        stage="bench",
        bench=Bench(),
        controller=ControllerConfig(**PAPER_GAINS, sample_time=0.005),
        seed=0,
    )
    ctx.target = SerialTarget("scripted", transport=port, reply_timeout=0.2)
    with pytest.raises(DAQError, match=r"device refused HELLO v2 \(bad state\)"):
        bench.run(bench.Params(), ctx)
    assert port.closed
