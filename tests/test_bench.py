"""The bench stage on the simulator target: controllers from a tune artefact, results,
reproducible artefact bytes, figures, the summary table and parameter validation."""

import numpy as np
import pytest
from conftest import PAPER_GAINS
from pydantic import ValidationError

from hydrocli import artefacts, sources
from hydrocli.control.bppid import BPPID
from hydrocli.control.pid import PID
from hydrocli.control.store import to_datasets
from hydrocli.errors import DAQError, InputError, StageError
from hydrocli.manifest import Bench, ControllerConfig
from hydrocli.sources import RunOptions
from hydrocli.stages.base import StageContext, StageOutput
from hydrocli.stages.bench import stage as bench

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]

TS = 0.002
PROFILE = [
    {"force": 0, "duration": 0.02},
    {"force": 5000, "duration": 0.3},
    {"force": 3000, "duration": 0.2},
]


@pytest.fixture(scope="module")
def tune(tmp_path_factory):
    """A tune artefact holding a PID and a BP-PID (as the tune stage stores them)."""
    ds = {
        **to_datasets("pid", PID(9.0, 0.9, 0.2, TS)),
        **to_datasets(
            "bppid",
            BPPID(
                TS,
                kp_range=(0, 12),
                ki_range=(0, 1.2),
                kd_range=(0, 0.3),
                rng=np.random.default_rng(1),
            ),
        ),
    }
    path = tmp_path_factory.mktemp("tune") / "tune.h5"
    artefacts.write(path, "tune", StageOutput(ds, {}), {"seed": 0})
    return artefacts.read(path, "tune")


def ctx(tune=None, params=None, recorder=None, **options):
    """What the runner hands the bench stage: a simulator (or serial) target, a recorder."""
    c = StageContext(
        stage="bench",
        bench=Bench(),
        controller=ControllerConfig(**PAPER_GAINS, sample_time=TS),
        seed=7,
        inputs={"tune": tune} if tune else {},
        recorder=recorder,
    )
    p = params or bench.Params(profile=PROFILE)
    c.target = sources.bench_target(p, c.bench, c.inputs, c.rng("noise"), RunOptions(**options))
    return c


def test_runs_every_tuned_controller_with_metrics(tune):
    out = bench.run(bench.Params(profile=PROFILE), ctx(tune))
    r = out.results
    assert set(r["controllers"]) == {"pid", "bppid"} and r["target"] == "simulator"
    assert r["rate"] == pytest.approx(500.0) and r["samples_per_run"] == 260
    for name in ("pid", "bppid"):
        c = r["controllers"][name]
        assert [lv["to"] for lv in c["levels"]] == [5000.0, 3000.0]
        assert c["step"]["from"] == 0.0 and "settling_time_2" in c["step"]
        assert c["timing"]["overruns"] == 0 and c["missed"] == 0
        assert out.datasets[f"{name}/force"].units == "N"
    assert r["controllers"]["pid"]["step"]["rise_time"] > 0
    kp = out.datasets["bppid/kp"].data
    assert np.ptp(kp) > 0  # BP-PID keeps learning online on the bench
    assert np.ptp(out.datasets["pid/kp"].data) == 0
    table = {row["controller"]: row for row in r["table"]}
    assert set(table) == {"pid", "bppid"} and "paper" not in r
    for name, row in table.items():
        step = r["controllers"][name]["step"]
        assert (row["settling_time_2"], row["overshoot"]) == (
            step["settling_time_2"],
            step["overshoot"],
        )


def test_same_manifest_same_artefact_bytes(tune, tmp_path):
    params = bench.Params(profile=PROFILE, force_noise=20.0)
    paths = []
    for i in range(2):
        out = bench.run(params, ctx(tune, params))  # the target carries the noise
        paths.append(tmp_path / f"b{i}.h5")
        artefacts.write(paths[-1], "bench", out, {"seed": 7})
    assert paths[0].read_bytes() == paths[1].read_bytes()


def test_figures_and_summary(tune, tmp_path):
    out = bench.run(bench.Params(profile=PROFILE, controllers=["pid"]), ctx(tune))
    artefacts.write(tmp_path / "bench.h5", "bench", out, {"seed": 7})
    art = artefacts.read(tmp_path / "bench.h5", "bench")
    figs = bench.figures(art)
    assert set(figs) == {"response", "tracking_error", "valve_command"}  # no host timing
    md = bench.summary_markdown(art)
    assert "| pid |" in md and "overruns" in md and "paper" not in md.lower()


def test_without_a_tune_artefact_uses_the_manifest_controller():
    out = bench.run(bench.Params(profile=PROFILE), ctx())
    assert list(out.results["controllers"]) == ["pid"]


def test_recorder_gets_every_sample(tune, tmp_path):
    path = tmp_path / "bench.recording.h5"
    c = ctx(tune, recorder=lambda attrs=None: artefacts.Recording(path, attrs))
    out = bench.run(bench.Params(profile=PROFILE, flush_every=50), c)
    rec = artefacts.read_recording(path)
    assert rec["attrs"]["status"] == "complete" and rec["attrs"]["target"] == "simulator"
    for name in ("pid", "bppid"):
        assert np.array_equal(rec["groups"][name]["force"], out.datasets[f"{name}/force"].data)


def test_unknown_controller_and_rate_mismatch(tune):
    with pytest.raises(StageError, match="optimised.*not in the tune artefact"):
        bench.run(bench.Params(profile=PROFILE, controllers=["optimised"]), ctx(tune))
    with pytest.raises(StageError, match="rate 100 Hz differs"):
        bench.run(bench.Params(profile=PROFILE, rate="100 Hz"), ctx(tune))
    with pytest.raises(InputError, match="needs a port"):
        bench.run(bench.Params(profile=PROFILE), ctx(tune, target="serial"))


@pytest.mark.parametrize(
    "bad",
    [
        {"target": "usb"},
        {"profile": [{"force": 5000, "duration": 1}]},
        {"profile": [{"force": "5 kN", "duration": "-1 s"}, {"force": 0, "duration": 1}]},
        {"force_limit": "5 MPa"},
        {"max_missed": -1},
        {"typo": 1},
    ],
)
def test_bad_params_are_rejected(bad):
    with pytest.raises(ValidationError):
        bench.Params(**bad)


def test_command_profile():
    cmd, starts = bench.command_profile(bench.Params(profile=PROFILE).profile, TS)
    assert cmd.size == 10 + 150 + 100 and starts.tolist() == [0, 10, 160]
    assert cmd[9] == 0.0 and cmd[10] == 5000.0 and cmd[-1] == 3000.0


@pytest.mark.parametrize("watchdog", ["70 s", "0.4 ms", "10.5 ms"])
def test_a_watchdog_the_wire_cannot_carry_is_a_manifest_error(watchdog):
    """Before: '70 s' passed validation and died with 'ushort format'; '0.4 ms' was sent as 0."""
    with pytest.raises(ValidationError, match="whole milliseconds 1 .. 65535 ms"):
        bench.Params(watchdog=watchdog)
    assert bench.Params(watchdog="65.535 s").watchdog == pytest.approx(65.535)


def test_cli_watchdog_out_of_range_is_exit_2(tmp_path):
    import yaml
    from typer.testing import CliRunner

    from hydrocli.cli import app

    m = yaml.safe_load((ROOT / "experiments" / "quick.yaml").read_text())
    m.setdefault("stages", {}).setdefault("bench", {})["watchdog"] = "70 s"
    (tmp_path / "m.yaml").write_text(yaml.safe_dump(m))
    res = CliRunner().invoke(app, ["validate", str(tmp_path / "m.yaml")])
    assert res.exit_code == 2
    assert "stages.bench.watchdog" in res.output and "whole milliseconds" in res.output


def test_cli_port_means_the_serial_target(tmp_path):
    """Before: `bench --port /dev/ttyUSB0` without --target ran the simulator."""
    import yaml
    from typer.testing import CliRunner

    from hydrocli.cli import app

    out = tmp_path / "out"
    out.mkdir()
    ds = to_datasets("pid", PID(3.0, 0.5, 0.0, 0.005))
    artefacts.write(out / "tune.h5", "tune", StageOutput(ds, {}), {"seed": 0})
    # pinned: the bench stage then reads no pressure sweep (operating_pressure: sweep would)
    m = yaml.safe_load((ROOT / "experiments" / "quick.yaml").read_text())
    m["operating_pressure"] = "6 MPa"
    quick = tmp_path / "quick.yaml"
    quick.write_text(yaml.safe_dump(m))
    res = CliRunner().invoke(
        app, ["bench", str(quick), "-o", str(out), "--port", "/nonexistent/tty"]
    )
    assert res.exit_code == 5 and "cannot open DAQ port /nonexistent/tty" in res.output
    res = CliRunner().invoke(
        app, ["bench", str(quick), "-o", str(out), "--port", "/dev/x", "--target", "simulator"]
    )
    assert res.exit_code == 2 and "--port '/dev/x' names a DAQ" in res.output


class _DeadLink:
    """A serial-like target whose handshake fails: the stage must still close it."""

    name, identity, link_errors = "serial", "", {}
    is_simulator, records_real_hardware = False, True

    def __init__(self):
        self.calls = []

    def open(self):
        self.calls.append("open")
        raise DAQError("/dev/ttyX: no reply to HELLO within 2 s")

    def safe(self):
        self.calls.append("safe")
        return "nothing reached the device"

    def close(self):
        self.calls.append("close")


def test_a_failed_handshake_still_closes_the_target(tune, tmp_path):
    c = ctx(tune, recorder=sources.recorder(tmp_path / "bench.recording.h5"))
    c.target = link = _DeadLink()
    with pytest.raises(DAQError, match="no reply to HELLO"):
        bench.run(bench.Params(profile=PROFILE), c)
    assert link.calls == ["open", "safe", "close"]
    assert not (tmp_path / "bench.recording.h5").exists()  # nothing recorded, nothing opened


def test_a_fault_between_runs_after_a_simulator_trip_is_the_fault(tune, monkeypatch):
    """The pid trips (a result on the simulator), then the bppid's start fails: the error is
    the fault with the safe state and the samples kept, not a KeyError over the trip."""
    c = ctx(tune)
    starts = []

    def start():
        starts.append(1)
        if len(starts) > 1:
            raise DAQError("DAQ link lost while sending START")
        real_start()

    real_start = c.target.start
    monkeypatch.setattr(c.target, "start", start)
    with pytest.raises(DAQError, match=r"link lost .*; safe state: valve set to 0 V.*; no samples"):
        bench.run(bench.Params(profile=PROFILE, force_limit=1000.0), c)


def test_the_stage_opens_no_target_of_its_own(tune):
    c = ctx(tune)
    c.target = None
    with pytest.raises(StageError, match="no target given"):
        bench.run(bench.Params(profile=PROFILE), c)


# --------------------------------------------------------------------------- device-run (r3)
def test_simulator_device_run_is_the_host_run_loop_on_the_same_kernel(tune):
    """loop: device on the simulator runs the emulator's device loop (the compiled kernel
    on the target's side); the PID gives the same samples as host-run, bit for bit, and a
    learning BP-PID stays host-run (said in the results)."""
    host = bench.run(bench.Params(profile=PROFILE), ctx(tune))
    dev = bench.run(bench.Params(profile=PROFILE, loop="device"), ctx(tune))
    loops = {n: c["loop"] for n, c in dev.results["controllers"].items()}
    assert loops == {"pid": "device", "bppid": "host"}
    for col in ("force", "valve", "p1", "kp"):
        a, b = host.datasets[f"pid/{col}"].data, dev.datasets[f"pid/{col}"].data
        assert np.array_equal(a, b), col
    # as a DSAMPLE: the output applied from this tick on (host-run: over the last period)
    assert np.array_equal(dev.datasets["pid/valve_applied"].data, dev.datasets["pid/valve"].data)
    assert dev.results["checks_failed"] == []


def test_simulator_device_run_honours_the_computation_delay():
    """A PID with delay=1: device-run and host-run agree, and differ from delay=0."""
    from hydrocli.daq import protocol as P
    from hydrocli.daq.loop import Interlocks, run_loop
    from hydrocli.daq.target import SimulatorTarget
    from hydrocli.plant.nonlinear import NonlinearPlant
    from hydrocli.stages.physics import from_bench

    lock = Interlocks(1.05e4, 9e6, 1e4, sample_timeout=0.05)
    command = np.r_[np.zeros(10), np.full(190, 4000.0)]

    def loop(delay, device):
        t = SimulatorTarget(NonlinearPlant(from_bench(Bench())), np.random.default_rng(4), 5.0)
        t.configure(P.Configure(500.0, valve_limit=24.0))
        ctrl = PID(3.0, 0.5, 0.0, TS, delay=delay)
        if device:
            t.start_device_run(ctrl, command, 1e-3)
        else:
            t.start()
        res = run_loop(
            t, None if device else ctrl, command, K_fF=1e-3, interlocks=lock,
            host_timing=False, device_run=device,
        )  # fmt: skip
        return res.data

    d1, h1, d0 = loop(1, True), loop(1, False), loop(0, True)
    assert np.array_equal(d1["force"], h1["force"]) and np.array_equal(d1["valve"], h1["valve"])
    # the step's output (kp x 4 V) waits a tick with the delay
    assert abs(d1["valve"][10]) < 0.1 < 1.0 < abs(d0["valve"][10]) and abs(d1["valve"][11]) > 1
    assert not np.array_equal(d1["force"], d0["force"])


def test_simulator_device_run_trip_is_a_device_fault_with_the_tail_recorded():
    """The target's own force limit (CONFIGURE) trips: 0 V latched, FAULT at the next read,
    the host records the tail and reports the device fault."""
    from hydrocli.daq import protocol as P
    from hydrocli.daq.loop import Interlocks, run_loop
    from hydrocli.daq.target import SimulatorTarget
    from hydrocli.plant.nonlinear import NonlinearPlant
    from hydrocli.stages.physics import from_bench

    t = SimulatorTarget(NonlinearPlant(from_bench(Bench())), np.random.default_rng(0))
    t.configure(P.Configure(500.0, force_limit=3000.0, valve_limit=24.0))
    t.start_device_run(PID(3.0, 0.5, 0.0, TS), np.full(300, 5000.0), 1e-3)
    lenient = Interlocks(1e5, 1e9, 1e5, sample_timeout=0.05, fault_tail=0.0)
    with pytest.raises(DAQError, match=r"DAQ fault: force limit \(force \d+ N beyond 3000 N\)"):
        run_loop(t, None, np.full(300, 5000.0), K_fF=1e-3, interlocks=lenient, device_run=True,
                 host_timing=False)  # fmt: skip
    with pytest.raises(DAQError, match="online-learning"):
        t.start_device_run(BPPID(TS, rng=np.random.default_rng(1)), np.zeros(3), 1e-3)
