"""The reference firmware (hydrocli/firmware): its host build as a device for ``hydrocli
bench`` in both loop modes and through the fault scenarios, its bit-compatibility with the
compiled controller kernels, the document's example frames, the STM32F4 board port
(cross-compiled, and run under QEMU's netduinoplus2 with the plant compiled in) and the
export command.

The C builds are made once per session (file-locked for pytest-xdist's workers) with the
system C compiler; runs are short (under 0.5 s of device time at 200 Hz).
"""

import contextlib
import copy
import os
import shutil
import socket
import subprocess
import time
import types

import numpy as np
import pytest
from conftest import shared_folder
from test_daq_protocol import _doc_examples
from test_daq_serial import CTRL, RATE, N, _replay, context, params, recording

from hydrocli import firmware
from hydrocli.control import kernels
from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID
from hydrocli.daq import protocol as P
from hydrocli.daq.emulator import Device
from hydrocli.daq.serial_target import SerialTarget, start_on_device
from hydrocli.daq.target import SimulatorTarget
from hydrocli.errors import DAQError
from hydrocli.manifest import Bench
from hydrocli.plant.nonlinear import NonlinearPlant
from hydrocli.stages.bench import stage as bench
from hydrocli.stages.physics import from_bench

CC = shutil.which("cc") or shutil.which("gcc")
ARM_CC = shutil.which("arm-none-eabi-gcc")
QEMU = shutil.which("qemu-system-arm")
K_FF = 1e-3
#: What the firmware's device-run force may differ from the simulator target's by [N]: the
#: controller runs on the float32 readings it reports (measured: 4.4e-4 N, 2.5e-3 N with the
#: computation delay, on a 5000 N step).
FORCE_AGREEMENT = 0.05


def _make(folder, board, plant=0):
    firmware.export(Bench(), folder, board=board, rate=RATE)
    target = "host" if board == "host" else "stm32f4"
    cc = CC if board == "host" else ARM_CC
    subprocess.run(
        ["make", "-s", "-C", str(folder), target, f"CC={cc}", f"PLANT={plant}"],
        check=True,
        capture_output=True,
        timeout=120,
    )


@pytest.fixture(scope="session")
def host_build(tmp_path_factory):
    if CC is None:
        pytest.skip("no C compiler (cc/gcc) on PATH: the firmware's host build needs one")
    if shutil.which("make") is None:
        pytest.skip("no make on PATH")
    folder = shared_folder(tmp_path_factory, "firmware-host", lambda f: _make(f, "host"))
    return folder / "build" / "hydrocli-fw-host"


@pytest.fixture(scope="session")
def qemu_build(tmp_path_factory):
    if ARM_CC is None:
        pytest.skip("no arm-none-eabi-gcc (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi)")
    folder = shared_folder(
        tmp_path_factory, "firmware-stm32f4-plant", lambda f: _make(f, "stm32f4", plant=1)
    )
    return folder / "build" / "hydrocli-fw-stm32f4.elf"


@contextlib.contextmanager
def device(binary, *faults):
    """The firmware's host build on a fresh pty (its own process, as a device would be)."""
    args = [str(binary), "--pty"]
    for f in faults:
        args += ["--fault", f]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, text=True)
    try:
        yield proc.stdout.readline().strip()
    finally:
        proc.terminate()
        proc.wait(10)


def ctrl(delay=0):
    return types.SimpleNamespace(**CTRL.model_dump(), delay=delay)


def _f32(x):
    return float(np.float32(x))


def replay(controller, setpoint, force, valve_limit=24.0):
    """The kernel (float64) run offline on what the device reports, with the settings as
    the CONTROLLER carried them (float32): the valve it would have applied at each tick."""
    cp, cs, w, vel = kernels.pack(controller)
    for i in (1, 2, 3, 4, 5, 6, 12, 13, 14, 15, 16, 17):  # limit, alpha, gains, scale, ranges
        cp[i] = _f32(cp[i])
    cp[1] = min(cp[1], valve_limit)
    w = w.astype(np.float32).astype(float)
    kf, scratch = _f32(K_FF), np.zeros(max(1, w.size))
    return np.array(
        [
            kernels.controller_step(cp, cs, w, vel, scratch, float(r) * kf, float(y) * kf)
            for r, y in zip(setpoint, force, strict=True)
        ]
    )


# --------------------------------------------------------------------------- bench
@pytest.mark.parametrize("delay", [0, 1])
def test_bench_device_run_matches_the_simulator(host_build, tmp_path, delay):
    sim_ctx = context(tmp_path / "sim")
    sim_ctx.controller = ctrl(delay)
    sim = bench.run(params(force_noise=0.0, loop="device"), sim_ctx)
    with device(host_build) as port:
        ctx = context(tmp_path, target="serial", port=port)
        ctx.controller = ctrl(delay)
        out = bench.run(params(loop="device", force_noise=0.0), ctx)
    r = out.results["controllers"]["pid"]
    assert r["loop"] == "device" and r["missed"] == 0
    assert "reference-fw host" in out.results["identity"]
    assert recording(tmp_path)["attrs"]["status"] == "complete"
    force, ref = out.datasets["pid/force"].data, sim.datasets["pid/force"].data
    assert force.shape == ref.shape == (N,)
    assert np.abs(force - ref).max() < FORCE_AGREEMENT
    # bit for bit: the kernel offline on the device's float32 readings gives its valve
    pid = PID(CTRL.kp, CTRL.ki, CTRL.kd, CTRL.sample_time, 24.0, delay=delay)
    u = replay(pid, out.datasets["pid/command"].data, force)
    assert (u.astype(np.float32) == out.datasets["pid/valve_applied"].data.astype(np.float32)).all()


def test_bench_host_run_matches_the_simulator(host_build, tmp_path):
    sim = bench.run(params(force_noise=0.0), context(tmp_path / "sim"))
    with device(host_build) as port:
        out = bench.run(params(force_noise=0.0), context(tmp_path, target="serial", port=port))
    r = out.results["controllers"]["pid"]
    assert r["loop"] == "host" and r["missed"] == 0
    force, ref = out.datasets["pid/force"].data, sim.datasets["pid/force"].data
    # open loop: the simulator target fed the commands the firmware applied gives its forces
    replay = _replay(out.datasets["pid/valve_applied"].data)
    assert np.abs(replay - force).max() < FORCE_AGREEMENT
    if r["timing"]["overruns"] == 0:  # every command in time: the simulator's closed loop
        assert np.abs(force - ref).max() < FORCE_AGREEMENT


def _bppid(delay=0):
    rng = np.random.default_rng(7)
    h = 5
    weights = {
        "W1": rng.normal(0, 0.5, (h, 4)),
        "b1": rng.normal(0, 0.1, h),
        "W2": rng.normal(0, 0.5, (3, h)),
        "b2": rng.normal(0, 0.1, 3),
    }
    return BPPID(
        1 / RATE, h, (1.0, 4.0), (0.1, 0.6), (0.0, 0.2), output_limit=24.0,
        signal_scale=10.0, weights=weights, learning=False, delay=delay,
    )  # fmt: skip


def _readings(target, n):
    out = []
    while len(out) < n:
        out.append(target.read(1.0))
        if hasattr(target, "heartbeat"):
            target.heartbeat()
    return out


@pytest.mark.parametrize("delay", [0, 1])
def test_frozen_bppid_on_the_firmware_is_the_kernel(host_build, delay):
    """The BP-PID downloaded to the firmware: its force follows the simulator target's
    device-run, and its valve is the kernel's (float64) on the readings it reported."""
    command = np.r_[np.zeros(8), np.full(N - 8, 5000.0)]
    cfg = P.Configure(RATE, valve_limit=24.0, watchdog=0.5, force_limit=1.05e4)
    sim = SimulatorTarget(NonlinearPlant(from_bench(Bench())), np.random.default_rng(0))
    sim.configure(cfg)
    sim.start_device_run(_bppid(delay), command, K_FF)
    ref = _readings(sim, N)
    with device(host_build) as port:
        t = SerialTarget(port)
        try:
            t.open()
            t.configure(cfg)
            start_on_device(t, _bppid(delay), command, K_FF)
            got = _readings(t, N)
        finally:
            t.safe()
            t.close()
    force = np.array([g.force for g in got])
    assert [g.seq for g in got] == list(range(N))
    assert np.abs(force - [r.force for r in ref]).max() < FORCE_AGREEMENT
    u = replay(_bppid(delay), [g.setpoint for g in got], force)
    valve = np.array([g.valve for g in got])
    assert np.abs(u - valve).max() <= 2.0**-22 * np.abs(valve).max()  # float32 rounding
    gains = np.array([g.gains for g in got])
    assert (gains[:, 0] >= 1.0).all() and (gains[:, 0] <= 4.0).all()


FAULTS = [
    ("drop@0.1:20", "consecutive samples lost"),
    ("crc@0.1:20", r"consecutive samples lost .*crc \d+"),
    ("truncate@0.1:20", "consecutive samples lost"),
    ("fakelen@0.1:20", "consecutive samples lost"),
    ("stall@0.1", "stream stalled"),
    ("disconnect@0.1", "link lost"),
    ("stuck@0.02:0", "force stuck at 0.0 N"),
    ("overshoot@0.1:11000", r"interlock: force 11000 N beyond"),
    ("overshoot@0.1", r"sensor: force reads 12600 N, beyond 1.2 x its 10000 N range"),
    ("nan@0.1:2", r"sensor: p2 reads nan"),
    ("range@0.1", r"sensor: p1 reads -5.00 MPa"),
    ("loss@0.1", r"link: \d+ of \d+ samples lost \(\d+\.\d %"),
    ("fault@0.1:5", r"DAQ fault: overrun"),
    ("fault@0.1:6", r"DAQ fault: internal"),
]


@pytest.mark.parametrize("loop", ["host", "device"])
@pytest.mark.parametrize("fault, message", FAULTS)
def test_each_fault_ends_safe_with_the_data_saved(host_build, tmp_path, fault, message, loop):
    with device(host_build, fault) as port, pytest.raises(DAQError, match=message) as e:
        bench.run(params(loop=loop), context(tmp_path, target="serial", port=port))
    if "disconnect" in fault:
        assert "STOP not sent (link lost" in str(e.value)
    elif "stall" in fault:  # the device's transmitter is dead: no ACK comes back either
        assert "safe state: VALVE 0 V sent, STOP sent, not acknowledged" in str(e.value)
    else:
        assert "safe state: VALVE 0 V sent, STOP acknowledged" in str(e.value)
    rec = recording(tmp_path)
    assert rec["attrs"]["status"] == "aborted"
    seq = rec["groups"]["pid"]["seq"]
    assert seq.size > 0 and seq[-1] >= (0.05 if "disconnect" in fault else 0.1) * RATE - 1


def test_garbage_on_the_link_costs_nothing(host_build, tmp_path):
    with device(host_build, "garbage@0.1:5") as port:
        out = bench.run(params(loop="device"), context(tmp_path, target="serial", port=port))
    r = out.results["controllers"]["pid"]
    assert r["missed"] == 0 and out.datasets["pid/seq"].data.tolist() == list(range(N))


# --------------------------------------------------------------------------- document
def _exchange(port, frames, settle=0.3):
    """Send ``frames`` to the device; the frames it answered with (raw bytes, decoded)."""
    with socket.socket() if port.startswith("socket") else open(port, "r+b", buffering=0) as f:
        for raw in frames:
            f.write(raw)
            time.sleep(0.02)
        time.sleep(settle)
        os.set_blocking(f.fileno(), False)
        data = f.read(1 << 16) or b""
    frames_out, _ = P.Decoder().feed(data)
    return frames_out, data


EXAMPLE_ORDER = [
    "HELLO v2 (seq 0)",
    "CONFIGURE 1 kHz, all channels, 10.5 kN, 9 MPa, 24 V, 50 ms (seq 1)",
    "CONTROLLER PID kp 2, ki 0.1, kd 0, 24 V, no filter, 1 mV/N (seq 2)",
    "SETPOINTS from tick 0: 0 N, 5000 N (seq 3)",
    "START device-run (seq 4)",
    "HEARTBEAT (seq 5)",
]


def test_the_documents_example_frames_drive_the_firmware(host_build):
    """The host frames of docs/daq-protocol.md section 8, sent as they are: the device
    answers each as the document says, and every frame it sends is the reference codec's
    encoding of what it decodes to, byte for byte."""
    ex = _doc_examples()
    with device(host_build) as port:
        frames, data = _exchange(port, [ex[k] for k in EXAMPLE_ORDER], settle=0.02)
        _exchange(port, [P.encode(P.Stop(), 6, 2)])
    msgs = [P.decode(f) for f in frames]
    ident = msgs[0]
    assert isinstance(ident, P.Ident) and ident.version == 2 and ident.capabilities == 7
    assert ident.buffer / 1000.0 >= 2.0  # 2 s at the example's 1 kHz
    acks = [(m.ref_seq, m.ref_type) for m in msgs if isinstance(m, P.Ack)]
    assert acks[:4] == [(1, 0x10), (2, 0x13), (3, 0x14), (4, 0x11)]
    ds = [m for m in msgs if isinstance(m, P.DSample)]
    assert ds and ds[0].sample_seq == 0 and ds[0].setpoint == 0.0 and ds[0].gains[0] == 2.0
    assert ds[1].setpoint == 5000.0 and all(m.flags & P.FLAG_HELD for m in ds[2:])
    for f in frames:
        assert P.encode(P.decode(f), f.seq, 2) in data


def _replies(msgs):
    """What a device answered, without what differs by design (identity, sizes, stamps)."""
    out = []
    for m in msgs:
        if isinstance(m, P.Ident):
            out.append(("IDENT", m.version, m.capabilities))
        elif isinstance(m, P.Ack | P.Nack):
            out.append((type(m).__name__, m.ref_seq, m.ref_type, getattr(m, "reason", 0)))
        elif isinstance(m, P.DSample):
            out.append(("DSAMPLE", m.sample_seq, m.setpoint, m.gains, m.flags & P.FLAG_HELD))
    return out


def test_the_emulator_and_the_firmware_answer_the_example_frames_alike(host_build):
    """The document's host frames (HELLO, CONFIGURE, CONTROLLER, SETPOINTS, START): the
    emulator (its protocol logic, ticked by hand) and the firmware give the same replies."""
    ex = _doc_examples()
    frames = [ex[k] for k in EXAMPLE_ORDER[:5]]
    dev = Device(NonlinearPlant(from_bench(Bench())), np.random.default_rng(0))
    emu = b"".join(dev.handle(f) for f in frames)
    emu += b"".join(dev.tick() for _ in range(3))
    with device(host_build) as port:
        got, _ = _exchange(port, frames, settle=0.0)
        time.sleep(0.01)
        _exchange(port, [P.encode(P.Stop(), 6, 2)])
    fw = _replies(P.decode(f) for f in got)
    emulated = _replies(P.decode(f) for f in P.Decoder().feed(emu)[0])
    assert len(emulated) == 8 and len(fw) >= 8  # IDENT, 4 ACKs, the first 3 samples
    assert fw[:8] == emulated


def test_the_firmware_refuses_what_the_document_refuses(host_build):
    enc = P.encode
    with device(host_build) as port:
        frames, _ = _exchange(
            port,
            [
                enc(P.Hello(2), 0, 1),
                enc(P.Start(), 1, 2),  # before CONFIGURE
                enc(P.Configure(1e4), 2, 2),  # above max_rate
                enc(P.Configure(RATE), 3, 2),
                enc(P.Start(P.StartMode.DEVICE_RUN), 4, 2),  # no controller
                enc(P.Setpoints(5, (1.0,)), 5, 2),  # a gap
                enc(P.Valve(0, float("nan")), 6, 2),
                P.encode_frame(0x55, 7, b"", 2),  # unknown type
                enc(P.Hello(0), 8, 1),
            ],
        )
    nacks = [(m.ref_seq, m.reason) for m in map(P.decode, frames) if isinstance(m, P.Nack)]
    R = P.NackReason
    assert nacks == [
        (1, R.NOT_CONFIGURED), (2, R.BAD_CONFIG), (4, R.NOT_CONFIGURED), (5, R.BAD_PAYLOAD),
        (6, R.BAD_PAYLOAD), (7, R.UNKNOWN_TYPE), (8, R.BAD_VERSION),
    ]  # fmt: skip


# --------------------------------------------------------------------------- board port
def test_the_board_port_cross_compiles_and_fits(tmp_path):
    if ARM_CC is None:
        pytest.skip("no arm-none-eabi-gcc (Debian: gcc-arm-none-eabi libnewlib-arm-none-eabi)")
    _make(tmp_path, "stm32f4")
    elf = tmp_path / "build" / "hydrocli-fw-stm32f4.elf"
    size = subprocess.run(
        [ARM_CC.replace("gcc", "size"), str(elf)], capture_output=True, text=True, check=True
    )
    text, data, bss = (int(v) for v in size.stdout.splitlines()[1].split()[:3])
    assert data + bss + 4096 <= 128 * 1024 and text + data <= 1024 * 1024


@pytest.mark.skipif(QEMU is None, reason="no qemu-system-arm (Debian: qemu-system-arm)")
def test_the_board_port_runs_under_qemu_against_the_bench(qemu_build, tmp_path):
    """netduinoplus2 (an STM32F405): the board port with the plant compiled in, its USART1
    on a TCP socket, driven by ``hydrocli bench`` in device-run."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        tcp = s.getsockname()[1]
    qemu = subprocess.Popen(
        [QEMU, "-M", "netduinoplus2", "-nographic", "-monitor", "none", "-kernel",
         str(qemu_build), "-serial", f"tcp:127.0.0.1:{tcp},server=on,wait=off"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            with contextlib.suppress(OSError), socket.create_connection(("127.0.0.1", tcp), 1):
                break
            time.sleep(0.1)
        time.sleep(0.5)
        port = f"socket://127.0.0.1:{tcp}"
        ctx = context(tmp_path, port=port, target="serial")
        out = bench.run(params(loop="device", force_noise=0.0), ctx)
    finally:
        qemu.terminate()
        qemu.wait(10)
    sim = bench.run(params(force_noise=0.0, loop="device"), context(tmp_path / "sim"))
    force, ref = out.datasets["pid/force"].data, sim.datasets["pid/force"].data
    assert "reference-fw stm32f4" in out.results["identity"]
    assert np.abs(force - ref).max() < FORCE_AGREEMENT


# --------------------------------------------------------------------------- export
def test_export_writes_the_sources_and_the_config(cli, tmp_path, write_manifest):
    m = write_manifest()
    res = cli("firmware-export", str(m), "--to", str(tmp_path / "fw"), "--board", "stm32f4")
    assert res.exit_code == 0, res.output
    header = (tmp_path / "fw" / "hydrocli_config.h").read_text()
    assert "#define HYDROCLI_FIFO_BYTES (2048 * 50)" in header
    assert (tmp_path / "fw" / "src" / "hal.h").is_file()
    assert (tmp_path / "fw" / "hal" / "stm32f4" / "hal_stm32f4.c").is_file()


def test_a_fifo_too_small_for_the_rate_is_refused():
    with pytest.raises(Exception, match="holds 1.02 s at 2000 Hz; the protocol needs 2 s"):
        firmware.FirmwareConfig(Bench(), "stm32f4", 2000.0)


def test_the_shipped_header_is_the_generated_one():
    shipped = firmware.sources()["hydrocli_config.h"].decode()
    assert shipped == firmware.config_header(firmware.FirmwareConfig(Bench()))


def test_the_tuned_controllers_parse_with_the_firmwares_own_parser(tmp_path):
    if CC is None:
        pytest.skip("no C compiler (cc/gcc) on PATH")
    pid = PID(3.0, 0.5, 0.1, 1 / RATE, 24.0, 0.002, delay=1)
    cfg = firmware.FirmwareConfig(Bench(), rate=RATE, controllers={"pid": pid, "bp": _bppid()})
    firmware.export(Bench(), tmp_path, rate=RATE)
    (tmp_path / "hydrocli_config.h").write_text(firmware.config_header(cfg))
    subprocess.run(["make", "-s", "-C", str(tmp_path), "host", f"CC={CC}"], check=True)
    out = subprocess.run(
        [str(tmp_path / "build" / "hydrocli-fw-host"), "--check-tuned"],
        capture_output=True, text=True, check=True,
    )  # fmt: skip
    assert out.stdout.splitlines() == ["pid: PID hidden 0 delay 1", "bp: BP-PID hidden 5 delay 0"]


def test_tuned_controllers_become_controller_payloads():
    pid = PID(3.0, 0.5, 0.0, 1 / RATE, 24.0)
    learning = copy.copy(_bppid())
    learning.learning = True
    text = firmware.config_header(
        firmware.FirmwareConfig(Bench(), rate=RATE, controllers={"pid": pid, "bp": learning})
    )
    assert '#define HYDROCLI_TUNED_NAMES {"pid"}' in text  # learning: host-run only
    assert "#define HYDROCLI_TUNED_SIZES {25}" in text


def test_a_device_whose_stamps_claim_the_rate_it_does_not_keep(host_build, tmp_path):
    """A crystal at half its frequency times the ticks and the stamps alike (stamps claim
    200 Hz, the device runs at 100 Hz): the host's own clock catches it."""
    longer = params(profile=[{"force": 0, "duration": 0.04}, {"force": 5000, "duration": 1.5}])
    with device(host_build, "crystal@0:0.5") as port, pytest.raises(DAQError) as e:
        bench.run(longer, context(tmp_path, target="serial", port=port))
    assert "device clock:" in str(e.value) and "of the host's clock" in str(e.value)
    assert "configured 200 Hz" in str(e.value)
