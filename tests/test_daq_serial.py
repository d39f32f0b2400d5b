"""The bench stage over a real serial link: the emulator on a pty (in a thread or a
subprocess) and on a loopback socket, every injected fault, and SIGTERM mid-run.

Runs are short (under 0.5 s of device time at 200 Hz, a rate that a loaded CI machine keeps
without many late commands) and every wait is bounded.
"""

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
import tty
import types

import numpy as np
import pytest

from hydrocli import artefacts, sources
from hydrocli.daq.emulator import Device, parse_fault
from hydrocli.daq.emulator_link import _Link, run_link, serve
from hydrocli.errors import DAQError, Interrupted
from hydrocli.manifest import Bench, ControllerConfig, builtin_path
from hydrocli.plant.nonlinear import NonlinearPlant
from hydrocli.sources import RunOptions
from hydrocli.stages.base import StageContext
from hydrocli.stages.bench import stage as bench
from hydrocli.stages.physics import from_bench

RATE = 200.0
PROFILE = [{"force": 0, "duration": 0.04}, {"force": 5000, "duration": 0.4}]
N = round(0.44 * RATE)
# modest gains: robust to the odd command that arrives one sample late
CTRL = ControllerConfig(kp=3, ki=0.5, kd=0.0, sample_time=1 / RATE, output_limit=24.0)


def params(**kw) -> bench.Params:
    # generous watchdogs: CI machines are loaded, and a false stall would be a flaky test
    kw = {"sample_timeout": 0.25, "watchdog": 0.5, "profile": PROFILE, **kw}
    return bench.Params(**kw)


def context(tmp_path, p=None, **options) -> StageContext:
    """What the runner hands the bench stage: the target (built, not opened), a recorder."""
    recorder = sources.recorder(tmp_path / "bench.recording.h5")
    ctx = StageContext(stage="bench", bench=Bench(), controller=CTRL, seed=3, recorder=recorder)
    opts = RunOptions(**options)
    ctx.target = sources.bench_target(p or params(), ctx.bench, {}, ctx.rng("noise"), opts)
    return ctx


@contextlib.contextmanager
def emulator_pty(*faults: str, **kw):
    """The emulator's device on a fresh pty, served in real time by a thread (``kw``: Device
    options)."""
    dev = Device(
        NonlinearPlant(from_bench(Bench())),
        np.random.default_rng(0),
        faults=tuple(parse_fault(f) for f in faults),
        **kw,
    )
    master, slave = os.openpty()
    tty.setraw(slave)
    stop = threading.Event()

    def serve():
        link = _Link(fd=master)
        try:
            run_link(link, dev, should_stop=stop.is_set)
        finally:
            link.close()
            os.close(slave)

    th = threading.Thread(target=serve, daemon=True)
    th.start()
    try:
        yield os.ttyname(slave), dev
    finally:
        stop.set()
        th.join(5)


def eventually(cond, timeout=2.0) -> bool:
    """The emulator thread handles the host's last bytes asynchronously: wait for it."""
    deadline = time.monotonic() + timeout
    while not cond() and time.monotonic() < deadline:
        time.sleep(0.01)
    return cond()


def device_safe(dev) -> bool:
    return eventually(lambda: not dev.streaming and dev.u == 0.0)


def recording(tmp_path) -> dict:
    return artefacts.read_recording(tmp_path / "bench.recording.h5")


def test_serial_matches_simulator_within_noise(tmp_path):
    sim = bench.run(params(), context(tmp_path / "sim"))
    with emulator_pty() as (port, dev):
        out = bench.run(params(), context(tmp_path, target="serial", port=port))
    r = out.results
    assert r["target"] == "serial" and "emulator" in r["identity"]
    assert recording(tmp_path)["attrs"]["status"] == "complete"
    assert device_safe(dev)
    timing = r["controllers"]["pid"]["timing"]
    assert {"period_p50", "period_p99", "latency_max", "overruns"} <= set(timing)
    # the device clock, from the emulator's stamps (real clock readings at each tick)
    assert {"device_period_p50", "device_jitter_p99", "device_jitter_max"} <= set(timing)
    assert "pid_device_rate" in {c["name"] for c in r["checks"]}
    assert "pid/period" in out.datasets and "pid/period" not in sim.datasets
    force = out.datasets["pid/force"].data
    applied = out.datasets["pid/valve_applied"].data
    assert force.shape == sim.datasets["pid/force"].data.shape == (N,)
    # Open loop: the simulator target fed the valve commands the emulator applied gives the
    # same forces (float32 on the wire) -- the two targets are the same plant.
    replay = _replay(applied)
    assert np.abs(replay - force).max() < 1.0
    # Closed loop: the same response, unless many commands arrived late (a loaded machine);
    # those are counted, and each late command delays the loop by a sample.
    if timing["overruns"] <= 0.05 * N:
        a = sim.datasets["pid/force"].data
        assert np.sqrt(np.mean((a - force) ** 2)) < 0.05 * 5000.0


def _replay(applied: np.ndarray) -> np.ndarray:
    from hydrocli.daq import protocol as P
    from hydrocli.daq.target import SimulatorTarget

    t = SimulatorTarget(NonlinearPlant(from_bench(Bench())), np.random.default_rng(0))
    t.configure(P.Configure(RATE, valve_limit=24.0))
    t.start()
    out = []
    for k in range(applied.size):
        out.append(t.read(1.0).force)
        if k + 1 < applied.size:
            t.write_valve(applied[k + 1], k)  # what the device held over (k, k+1]
    return np.array(out)


@pytest.mark.parametrize(
    "fault, message",
    [
        ("drop@0.1:20", "consecutive samples lost"),
        ("crc@0.1:20", r"consecutive samples lost .*crc \d+"),
        ("stall@0.1", "stream stalled"),
        ("disconnect@0.1", "link lost"),
        ("stuck@0.02:0", "force stuck at 0.0 N"),
        ("overshoot@0.1:11000", r"interlock: force 11000 N beyond"),
        ("overshoot@0.1", r"sensor: force reads 12600 N, beyond 1.2 x its 10000 N range"),
        ("nan@0.1:2", r"sensor: p2 reads nan"),
        ("range@0.1", r"sensor: p1 reads -5.00 MPa"),
        ("loss@0.1", r"link: \d+ of \d+ samples lost \(\d+\.\d %"),
        ("fault@0.1:5", r"DAQ fault: overrun \(injected fault 5\)"),
        ("fault@0.1:6", r"DAQ fault: internal"),
        (
            "slowclock@0:0.5",
            r"device clock: sample \d+ stamped .*\(late, as every stamp for "
            r"100 samples\): the device runs at (9\d|10\d)(\.\d+)? Hz, configured 200 Hz",
        ),
        ("nack-valve@0.1", r"device refused VALVE \(seq \d+\): bad payload"),
    ],
)
def test_each_fault_ends_safe_with_the_data_saved(tmp_path, fault, message):
    # a slow clock shows once every stamp of a clock window (2 x the 0.25 s host watchdog)
    # lags: the run must be longer than that
    longer = {"profile": [*PROFILE[:1], {"force": 5000, "duration": 0.8}]}
    p = params(**longer) if fault.startswith("slowclock") else params()
    with emulator_pty(fault) as (port, dev):
        with pytest.raises(DAQError, match=message) as e:
            bench.run(p, context(tmp_path, target="serial", port=port))
        if "disconnect" not in fault:
            assert device_safe(dev)  # the host put the device in the safe state
    # each step of the safe sequence is reported as it went, in the message and the file
    if "disconnect" in fault:
        truth = "safe state: VALVE 0 V not sent (link lost"
        assert "STOP not sent (link lost" in str(e.value)
    else:
        truth = "safe state: VALVE 0 V sent, STOP acknowledged"
    assert truth in str(e.value) and "valve set to 0 V" not in str(e.value)
    rec = recording(tmp_path)
    assert rec["attrs"]["status"] == "aborted" and rec["attrs"]["reason"].startswith("pid: ")
    assert truth in rec["attrs"]["reason"]
    seq = rec["groups"]["pid"]["seq"]
    start = 0 if fault.startswith("slowclock") else 0.1 * RATE - 1
    if "disconnect" in fault:  # frames still in the pty when the link drops are lost with it
        start = 0.05 * RATE  # (the emulator may send the last few in a catch-up burst)
    assert seq.size > 0 and seq[-1] >= start  # all samples up to the fault
    assert f"{seq.size} samples saved" in str(e.value)


class MemorySink:
    where = "memory"

    def __init__(self):
        self.blocks = []

    def append(self, group, block, units):
        self.blocks.append(block)

    def close(self, status, reason=""):
        self.status, self.reason = status, reason

    def column(self, name):
        return np.concatenate([b[name] for b in self.blocks])


def test_nack_on_a_rate_the_device_cannot_do(tmp_path):
    with emulator_pty() as (port, _), pytest.raises(DAQError, match="exceeds the device"):
        ctx = context(tmp_path, target="serial", port=port)
        ctx.controller = ControllerConfig(
            kp=9, ki=0.9, kd=0.2, sample_time=1e-4, output_limit=24.0
        )  # 10 kHz
        bench.run(params(), ctx)


def test_no_device_is_a_clear_error(tmp_path):
    with pytest.raises(DAQError, match="cannot open DAQ port /nonexistent"):
        bench.run(params(), context(tmp_path, target="serial", port="/nonexistent/tty"))


def test_socket_emulator(tmp_path):
    """The emulator on a loopback TCP socket, reached through pyserial's socket:// URL."""
    dev = Device(NonlinearPlant(from_bench(Bench())), np.random.default_rng(0))
    urls, stop = [], threading.Event()
    th = threading.Thread(
        target=serve,
        args=(dev,),
        daemon=True,
        kwargs={"tcp": "127.0.0.1:0", "announce": urls.append, "should_stop": stop.is_set},
    )
    th.start()
    try:
        for _ in range(100):
            if urls:
                break
            time.sleep(0.05)
        assert urls and urls[0].startswith("socket://127.0.0.1:")
        small = [{"force": 0, "duration": 0.04}, {"force": 1000, "duration": 0.4}]
        out = bench.run(params(profile=small), context(tmp_path, target="serial", port=urls[0]))
        assert out.datasets["pid/force"].data.shape == (N,)
        assert recording(tmp_path)["attrs"]["status"] == "complete"
    finally:
        stop.set()
        th.join(5)


def _tune_artefact(folder) -> str:
    """A tune artefact in ``folder``; returns a quick manifest with a pinned operating pressure.

    Pinned, so the bench stage reads no pressure sweep (``operating_pressure: sweep`` would).
    """
    import yaml

    from hydrocli.control.pid import PID
    from hydrocli.control.store import to_datasets
    from hydrocli.stages.base import StageOutput

    ds = to_datasets("pid", PID(CTRL.kp, CTRL.ki, CTRL.kd, CTRL.sample_time))
    artefacts.write(folder / "tune.h5", "tune", StageOutput(ds, {}), {"seed": 0})
    m = yaml.safe_load(builtin_path("quick").read_text())
    m["operating_pressure"] = "6 MPa"
    manifest = folder.parent / f"{folder.name}-quick.yaml"
    manifest.write_text(yaml.safe_dump(m))
    return str(manifest)


@pytest.mark.slow  # long end-to-end run: CI runs it (python -m pytest), -m 'not slow' skips
def test_cli_bench_over_a_pty_to_the_emulator_subprocess(tmp_path):
    """`hydrocli daq-emulator --pty` in its own process; `hydrocli bench --target serial`."""
    from typer.testing import CliRunner

    from hydrocli.cli import app

    quick = _tune_artefact(tmp_path)
    proc = subprocess.Popen(
        [sys.executable, "-m", "hydrocli", "daq-emulator", quick, "--pty"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = _first_line(proc, 60)
        assert port.startswith("/dev/")
        res = CliRunner().invoke(
            app,
            ["bench", quick, "-o", str(tmp_path), "--target", "serial", "--port", port, "--json"],
        )
    finally:
        proc.terminate()
        proc.wait(10)
    assert res.exit_code == 0, res.output
    art = artefacts.read(tmp_path / "bench.h5", "bench")
    assert art.results["target"] == "serial" and "emulator" in art.results["identity"]
    assert art["pid/seq"].size == round(0.85 * RATE)  # quick's profile: 0.05 + 0.5 + 0.3 s
    assert (
        artefacts.read_recording(tmp_path / "bench.recording.h5")["attrs"]["status"] == "complete"
    )


def test_cli_fault_is_one_line_and_exit_5(tmp_path):
    from typer.testing import CliRunner

    from hydrocli.cli import app

    quick = _tune_artefact(tmp_path)
    with emulator_pty("stall@0.1") as (port, dev):
        res = CliRunner().invoke(
            app, ["bench", quick, "-o", str(tmp_path), "--target", "serial", "--port", port]
        )
        assert device_safe(dev)
    assert res.exit_code == DAQError.exit_code
    err = [line for line in res.output.splitlines() if "error" in line]
    assert len(err) == 1 and "stream stalled" in err[0] and "samples saved" in err[0]
    rec = artefacts.read_recording(tmp_path / "bench.recording.h5")
    assert rec["attrs"]["status"] == "aborted"
    assert not (tmp_path / "bench.h5").exists()  # no artefact that looks complete


def _first_line(proc: subprocess.Popen, timeout: float) -> str:
    box: list[str] = []
    th = threading.Thread(target=lambda: box.append(proc.stdout.readline()), daemon=True)
    th.start()
    th.join(timeout)
    if not box or not box[0]:
        proc.kill()
        pytest.fail(f"emulator did not start: {proc.stderr.read() if proc.poll() else ''}")
    return box[0].strip()


def test_sigterm_mid_run_saves_and_stops(tmp_path):
    """SIGTERM arrives during the run (sent from the progress callback, so exactly mid-run)."""
    blocks = []

    @contextlib.contextmanager
    def progress(description, total):
        class Task:
            def advance(self, n=1):
                blocks.append(n)
                if len(blocks) == 2:
                    os.kill(os.getpid(), signal.SIGTERM)

        yield Task()

    p = params(flush_every=20, realtime=True)
    ctx = context(tmp_path, p)
    ctx.progress = progress
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(
        Interrupted, match="pid: interrupted by SIGTERM; safe state: valve set to 0 V"
    ) as e:
        bench.run(p, ctx)
    assert signal.getsignal(signal.SIGTERM) is before  # handler restored
    rec = recording(tmp_path)
    assert rec["attrs"]["status"] == "aborted" and "SIGTERM" in rec["attrs"]["reason"]
    n = rec["groups"]["pid"]["seq"].size
    assert n >= 40 and f"{n} samples saved" in str(e.value)
    assert Interrupted.exit_code != 0


def test_device_side_fault_report_reaches_the_host():
    """The device's own force limit (tighter than the host's) trips: FAULT -> DAQError."""
    from hydrocli.control.pid import PID
    from hydrocli.daq import protocol as P
    from hydrocli.daq.loop import Interlocks, run_loop
    from hydrocli.daq.serial_target import SerialTarget

    with emulator_pty() as (port, dev):
        t = SerialTarget(port)
        t.open()
        try:
            t.configure(P.Configure(RATE, force_limit=3000.0, valve_limit=24.0, watchdog=0.5))
            t.start()
            lenient = Interlocks(
                force_limit=1e5, pressure_limit=1e9, force_range=1e5, sample_timeout=0.25
            )
            sink = MemorySink()
            with pytest.raises(
                DAQError,
                match=r"DAQ fault: force limit \(force \d+ N beyond "
                r"3000 N\); safe state: VALVE 0 V sent, STOP acknowledged",
            ):
                run_loop(
                    t,
                    PID(CTRL.kp, CTRL.ki, CTRL.kd, CTRL.sample_time),
                    np.full(N, 5000.0),
                    K_fF=1e-3,
                    interlocks=lenient,
                    sink=sink,
                )
            assert dev.safe
            # the host read on after the FAULT: the latched safe state (0 V) is recorded
            force, applied = sink.column("force"), sink.column("valve_applied")
            trip = int(np.argmax(force > 3000.0))
            assert applied.size > trip + 3 and (applied[trip + 1 :] == 0.0).all()
        finally:
            t.close()


@pytest.mark.parametrize("delay", [0, 1])
def test_device_run_loop_matches_the_simulator(tmp_path, delay):
    """loop: device downloads the PID (with its computation delay) and the profile; the
    emulator closes the loop with the compiled kernel the simulator target's device loop
    runs, so the two force traces agree (float32 on the wire only)."""
    ctrl = types.SimpleNamespace(**CTRL.model_dump(), delay=delay)  # PID.from_settings reads it
    sim_ctx = context(tmp_path / "sim")
    sim_ctx.controller = ctrl
    sim = bench.run(params(force_noise=0.0, loop="device"), sim_ctx)
    assert sim.results["controllers"]["pid"]["loop"] == "device"
    with emulator_pty() as (port, dev):
        ctx = context(tmp_path, target="serial", port=port)
        ctx.controller = ctrl
        out = bench.run(params(loop="device"), ctx)
        assert device_safe(dev) and dev.mode == 1 and dev.download.delay == delay
    r = out.results["controllers"]["pid"]
    assert r["loop"] == "device" and r["missed"] == 0 and r["timing"]["overruns"] >= 0
    rec = recording(tmp_path)
    assert rec["attrs"]["status"] == "complete"
    force, ref = out.datasets["pid/force"].data, sim.datasets["pid/force"].data
    assert force.shape == ref.shape == (N,)
    assert np.abs(force - ref).max() < 1e-3 * 5000.0  # float32 on the wire only
    assert np.allclose(out.datasets["pid/valve"].data, out.datasets["pid/valve_applied"].data)
    assert out.datasets["pid/kp"].data.tolist() == [pytest.approx(CTRL.kp)] * N


def test_a_slow_device_computation_is_counted_as_an_overrun(tmp_path):
    """Three device-run ticks compute for 1.5 periods (the emulator busy on its CPU): the
    device counts them (DSAMPLE) and the host reports them; waking late would not count."""
    with emulator_pty("slow@0.1:3") as (port, dev):
        out = bench.run(params(loop="device"), context(tmp_path, target="serial", port=port))
        assert device_safe(dev)
    r = out.results["controllers"]["pid"]
    assert r["loop"] == "device" and r["timing"]["overruns"] >= 3
    over = out.datasets["pid/overrun"].data
    assert over.sum() >= 3  # the ticks the device was late for, in the recording


@pytest.mark.slow
def test_device_run_survives_a_host_stall(tmp_path):
    """The host stops for 0.6 s (SIGSTOP from another process) mid-run: device-run loses no
    sample and the loop never waits (the device's own watchdog is the 3 s supervisor).  The
    emulator runs in its own process, as a device would."""
    stopper = (
        "import os, signal, sys, time; pid = int(sys.argv[1]); time.sleep(float(sys.argv[2]));"
        "os.kill(pid, signal.SIGSTOP); time.sleep(0.6); os.kill(pid, signal.SIGCONT)"
    )
    profile = [{"force": 0, "duration": 0.04}, {"force": 5000, "duration": 2.0}]
    emu = subprocess.Popen(
        [sys.executable, "-m", "hydrocli", "daq-emulator", "--pty"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        port = _first_line(emu, 60)
        proc = subprocess.Popen([sys.executable, "-c", stopper, str(os.getpid()), "1.0"])
        try:
            out = bench.run(
                params(loop="device", profile=profile),
                context(tmp_path, target="serial", port=port),
            )
        finally:
            proc.wait(10)
            os.kill(os.getpid(), signal.SIGCONT)
    finally:
        emu.terminate()
        emu.wait(10)
    r = out.results["controllers"]["pid"]
    n = round(2.04 * RATE)
    assert out.datasets["pid/seq"].data.tolist() == list(range(n))
    assert r["missed"] == 0 and r["loop"] == "device"
    assert np.nanmax(out.datasets["pid/period"].data) > 0.5  # the host really was stopped


def test_a_v1_device_still_works_and_refuses_device_run_clearly(tmp_path):
    with emulator_pty(max_version=1) as (port, dev):
        out = bench.run(params(), context(tmp_path / "v1", target="serial", port=port))
        assert dev.version == 1 and out.results["controllers"]["pid"]["loop"] == "host"
        with pytest.raises(DAQError, match="cannot run the loop itself \\(protocol v1"):
            bench.run(params(loop="device"), context(tmp_path, target="serial", port=port))
    assert recording(tmp_path)["attrs"]["status"] == "aborted"


@pytest.mark.parametrize(
    "fault, message",
    [
        ("nack-hello", r"device refused HELLO v1 \(bad version\)"),
        ("short-ident", r"malformed IDENT"),
        ("version@0:3", r"answered HELLO v2 with protocol v3"),
    ],
)
def test_handshake_faults_over_a_pty(tmp_path, fault, message):
    with emulator_pty(fault) as (port, _), pytest.raises(DAQError, match=message) as e:
        bench.run(params(), context(tmp_path, target="serial", port=port))
    assert "safe state:" in str(e.value)
