"""Executors: same results in order whichever engine runs the batches; faults handled."""

from __future__ import annotations

import os
import signal
import socket
import time
from functools import partial

import numpy as np
import pytest

from hydrocli import executors
from hydrocli.errors import InputError
from hydrocli.executors import ExecutorError, get_executor, merge, settings, split
from hydrocli.manifest import Bench, ControllerConfig, ExecutorSettings
from hydrocli.plant import nonlinear
from hydrocli.stages.physics import from_bench
from tests.conftest import PAPER_GAINS, without_swallowed_interrupts

N_SAMPLES = 200


def sweep_batch(params, controller, batch: np.ndarray) -> np.ndarray:
    """IAE of force steps: one (p_relief, force) scenario per row, on the numba simulator."""
    ref = np.repeat(batch[:, 1:2], N_SAMPLES, axis=1)
    res = nonlinear.simulate_closed_loop(params, controller, ref, p_relief=batch[:, 0])
    return np.abs(res.force - ref).sum(axis=1) * controller.sample_time


def slow_batch(batch: np.ndarray, delay: float = 0.15) -> np.ndarray:
    time.sleep(delay)  # long enough that a worker can be killed while others are busy
    return np.sin(batch) * batch.sum()


def _items(n_p: int = 5, n_f: int = 6) -> np.ndarray:
    P, F = np.meshgrid(np.linspace(4.3e6, 6.4e6, n_p), np.linspace(1e3, 1e4, n_f), indexing="ij")
    return np.column_stack([P.ravel(), F.ravel()])


@pytest.fixture(scope="module")
def cluster():
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None, silence_logs=50
    ) as c:
        yield c
        executors.shutdown()  # close our cached client before its scheduler goes away


@pytest.fixture(scope="module")
def sweep_fn():
    return partial(sweep_batch, from_bench(Bench()), ControllerConfig(**PAPER_GAINS))


def _dask(cluster, **kw) -> dict:
    return {"executor": {"kind": "dask", "scheduler": cluster.scheduler_address, **kw}}


# --------------------------------------------------------------------------- batching
def test_split_covers_in_order():
    parts = split(10, 4)
    assert parts == [slice(0, 4), slice(4, 8), slice(8, 10)]
    with pytest.raises(ValueError):
        split(3, 0)


def test_automatic_batch_size_balances_workers():
    ex = get_executor({"executor": {"kind": "processes", "workers": 2}})
    assert ex.batch_size(100) == 13  # 4 batches per worker
    assert get_executor({}).batch_size(100) == 100  # serial: one batch
    assert get_executor({"executor": {"kind": "serial", "batch_size": 7}}).batch_size(100, 50) == 7
    assert ex.batch_size(3, suggested=50) == 3


def test_empty_items():
    assert get_executor({}).map_batches(np.sum, np.zeros((0, 2))) == []


# --------------------------------------------------------------------------- same results
def test_every_executor_gives_identical_results(cluster, sweep_fn):
    items = _items()
    ref = np.concatenate(get_executor({}).map_batches(sweep_fn, items))
    assert ref.shape == (30,) and np.all(np.isfinite(ref)) and np.ptp(ref) > 0
    runs = {
        "serial/batch 4": ({"executor": {"kind": "serial", "batch_size": 4}}, None),
        "processes/2": ({"executor": {"kind": "processes", "workers": 2}}, None),
        "processes/2 batch 7": ({"executor": {"kind": "processes", "workers": 2}}, 7),
        "dask/2": (_dask(cluster), None),
        "dask batch 3": (_dask(cluster, batch_size=3), None),
    }
    for name, (opts, bs) in runs.items():
        out = np.concatenate(get_executor(opts).map_batches(sweep_fn, items, batch_size=bs))
        assert out.tobytes() == ref.tobytes(), name


def test_results_come_back_in_batch_order_when_batches_finish_out_of_order(cluster):
    # the first batch is slowest, so it finishes last on a 2-worker engine
    items = np.arange(6.0)
    fn = partial(_delay_first)
    expect = [_delay_first(items[i : i + 1], sleep=False) for i in range(6)]
    for opts in (
        {"executor": {"kind": "processes", "workers": 2, "batch_size": 1}},
        _dask(cluster, batch_size=1),
    ):
        got = get_executor(opts).map_batches(fn, items)
        assert [g.tolist() for g in got] == [e.tolist() for e in expect]


def _delay_first(batch: np.ndarray, sleep: bool = True) -> np.ndarray:
    if sleep and batch[0] == 0:
        time.sleep(0.5)
    return batch * 10


def _numba_threads(batch: np.ndarray) -> np.ndarray:
    import numba

    return np.full(len(batch), numba.get_num_threads())


def test_numba_threads_are_pinned_per_batch_and_restored():
    import numba

    before = numba.get_num_threads()
    pinned = get_executor({"executor": {"kind": "serial", "threads": 1}})
    assert np.concatenate(pinned.map_batches(_numba_threads, np.arange(3))).tolist() == [1] * 3
    assert numba.get_num_threads() == before
    workers = get_executor({"executor": {"kind": "processes", "workers": 2}})
    assert set(np.concatenate(workers.map_batches(_numba_threads, np.arange(4.0)))) == {1}


def test_progress_advances_by_items():
    class P:
        n = 0

        def advance(self, k: int = 1) -> None:
            self.n += k

    p = P()
    get_executor({"executor": {"kind": "serial", "batch_size": 4}}).map_batches(
        np.sum, np.arange(10), progress=p
    )
    assert p.n == 10


# --------------------------------------------------------------------------- faults
class _KillOnFirstResult:
    """A progress sink that kills one worker process as soon as the first batch is back."""

    def __init__(self, pids):
        self.pids, self.killed = pids, None

    def advance(self, n: int = 1) -> None:
        if self.killed is None:
            self.killed = self.pids()[-1]
            os.kill(self.killed, signal.SIGKILL)


def test_dask_worker_killed_mid_run_does_not_change_result(cluster):
    from distributed import Client

    items = np.arange(24.0)
    expect = np.concatenate(get_executor({}).map_batches(slow_batch, items, batch_size=2))
    with Client(cluster.scheduler_address, set_as_default=False) as c:
        killer = _KillOnFirstResult(lambda: sorted(c.run(os.getpid).values()))
        got = get_executor(_dask(cluster, batch_size=2)).map_batches(
            slow_batch, items, progress=killer
        )
        assert killer.killed is not None
        assert np.concatenate(got).tobytes() == expect.tobytes()
        c.wait_for_workers(2, timeout=30)  # the nanny restarts it for the next tests


def test_process_worker_killed_mid_run_is_resubmitted():
    items = np.arange(16.0)
    expect = np.concatenate(get_executor({}).map_batches(slow_batch, items, batch_size=2))
    ex = get_executor({"executor": {"kind": "processes", "workers": 2, "batch_size": 2}})
    killer = _KillOnFirstResult(
        lambda: sorted(p.pid for p in executors._POOLS[(2,)]._processes.values())
    )
    got = ex.map_batches(slow_batch, items, progress=killer)
    assert killer.killed is not None
    assert np.concatenate(got).tobytes() == expect.tobytes()


def test_process_worker_dying_every_time_is_one_error():
    ex = get_executor({"executor": {"kind": "processes", "workers": 1, "retries": 1}})
    with pytest.raises(ExecutorError, match="died 2 times"):
        ex.map_batches(_die, np.arange(2.0))


def _die(batch):
    os._exit(1)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_scheduler_is_one_line_naming_the_address():
    address = f"tcp://127.0.0.1:{_free_port()}"
    ex = get_executor({"executor": {"kind": "dask", "scheduler": address, "timeout": "1 s"}})
    with pytest.raises(ExecutorError) as err:
        ex.map_batches(np.sum, np.arange(4))
    assert address in err.value.message and "\n" not in err.value.message
    assert err.value.exit_code == 1


class _InterruptOnFirstResult:
    def advance(self, n: int = 1) -> None:
        raise KeyboardInterrupt


def test_ctrl_c_cancels_outstanding_dask_batches(cluster):
    from distributed import Client

    ex = get_executor(_dask(cluster, batch_size=1))
    with pytest.raises(KeyboardInterrupt):
        ex.map_batches(slow_batch, np.arange(20.0), progress=_InterruptOnFirstResult())
    with Client(cluster.scheduler_address, set_as_default=False) as c:
        deadline = time.monotonic() + 10
        while any(c.processing().values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(c.processing().values())  # nothing left running or queued


def test_ctrl_c_terminates_process_workers():
    ex = get_executor({"executor": {"kind": "processes", "workers": 2, "batch_size": 1}})
    ex.map_batches(slow_batch, np.arange(2.0))  # start the pool
    procs = list(executors._POOLS[(2,)]._processes.values())
    with pytest.raises(KeyboardInterrupt):
        ex.map_batches(slow_batch, np.arange(20.0), progress=_InterruptOnFirstResult())
    assert (2,) not in executors._POOLS
    for p in procs:
        p.join(timeout=5)
        assert not p.is_alive()


# --------------------------------------------------------------------------- settings
def test_settings_from_kind_dict_or_model():
    assert settings({}).kind == "serial"
    assert settings({"executor": "processes"}).kind == "processes"
    s = ExecutorSettings(kind="dask", scheduler="tcp://h:8786")
    assert settings({"executor": s}) is s
    with pytest.raises(InputError, match="executor.kind"):
        settings({"executor": "threads"})
    with pytest.raises(InputError, match="executor.scheduler"):
        settings({"executor": {"kind": "dask", "scheduler": "not an address"}})


def test_dask_without_scheduler_is_an_input_error():
    with pytest.raises(InputError, match="--scheduler"):
        get_executor({"executor": "dask"})


def test_command_line_overrides_manifest():
    base = ExecutorSettings(kind="dask", scheduler="tcp://h:8786", batch_size=50)
    assert merge(base) is base
    s = merge(base, kind="processes")
    assert (s.kind, s.scheduler, s.batch_size) == ("processes", None, 50)
    s = merge(ExecutorSettings(), scheduler="tcp://other:1")
    assert (s.kind, s.scheduler) == ("dask", "tcp://other:1")
    assert merge(base, kind="dask").scheduler == "tcp://h:8786"


# --------------------------------------------------------------------------- stages and CLI
SWEEP = {
    "writes": "pressure_sweep",
    "pressures": ["4.3 MPa", "5.2 MPa", "6.2 MPa"],
    "forces": ["3 kN", "6 kN", "9.5 kN"],
    "duration": "0.3 s",
    "late_window": "0.1 s",
    "fit_degrees": [2],
    "degree": 2,
}
ORTHO = {
    "writes": "orthogonal",
    "factors": {"K_q": {"scale": [0.8, 1.0, 1.2]}, "omega_h": {"scale": [0.9, 1.0, 1.1]}},
    "duration": "0.3 s",
    "select": 1,
}


def _sweep_manifest(**extra) -> dict:
    return {
        "experiment": "exec",
        "output": "out",
        "seed": 3,
        "bench": {"sensor": {"noise": "5 N"}},
        "artefacts": {"pressure_sweep": "pressure_sweep.h5", "orthogonal": "orthogonal.h5"},
        "stages": {"pressure_sweep": SWEEP, "orthogonal": ORTHO},
        **extra,
    }


@pytest.mark.slow  # long end-to-end run: CI runs it (python -m pytest), -m 'not slow' skips
def test_stage_artefacts_are_byte_identical_on_every_executor(cluster, write_manifest, tmp_path):
    from hydrocli import artefacts, manifest, staleness
    from hydrocli.stages.base import StageContext
    from hydrocli.stages.physics import study_controller
    from hydrocli.stages.registry import STAGES

    m = manifest.load(write_manifest(_sweep_manifest()))
    controller, _ = study_controller(m.controller, m.bench)  # as the runner hands it over
    kinds = {
        "serial": {"kind": "serial"},
        "processes": {"kind": "processes", "workers": 2, "batch_size": 2},
        "dask": {"kind": "dask", "scheduler": cluster.scheduler_address, "batch_size": 1},
    }
    blobs = {}
    for name, opts in kinds.items():
        blobs[name] = []
        for stage in ("pressure_sweep", "orthogonal"):  # what the runner does, minus figures
            ctx = StageContext(
                stage, m.bench, controller, m.seed, executor=get_executor({"executor": opts})
            )
            out = STAGES[stage].execute(m.stages[stage], ctx)
            path = tmp_path / name / f"{stage}.h5"
            artefacts.write(
                path,
                stage,
                out,
                {"params": staleness.stage_params(m, stage), "seed": m.seed, "inputs": {}},
            )
            blobs[name].append(path.read_bytes())
    assert blobs["processes"] == blobs["serial"]
    assert blobs["dask"] == blobs["serial"]


def test_cli_unreachable_scheduler_exits_1_naming_it(cli, write_manifest):
    address = f"tcp://127.0.0.1:{_free_port()}"
    path = write_manifest(_sweep_manifest(executor={"timeout": "1 s"}))
    res = cli("pressure-sweep", str(path), "-q", "--scheduler", address)
    assert res.exit_code == 1
    lines = res.output.strip().splitlines()
    assert len(lines) == 1 and address in lines[0] and lines[0].startswith("hydrocli: error:")
    assert not (path.parent / "out" / "pressure_sweep.h5").exists()


def test_cli_bad_executor_exits_2(cli, write_manifest):
    path = write_manifest(_sweep_manifest())
    res = cli("run-all", str(path), "-q", "--executor", "threads")
    assert res.exit_code == 2 and "executor.kind" in res.output


def test_manifest_executor_section_is_used_and_cli_overrides_it(cli, write_manifest):
    path = write_manifest(_sweep_manifest(executor={"kind": "processes", "workers": 2}))
    res = cli("pressure-sweep", str(path), "-q", "--executor", "serial")
    assert res.exit_code == 0, res.output
    first = (path.parent / "out" / "pressure_sweep.h5").read_bytes()
    res = cli("pressure-sweep", str(path), "-q", "--force")  # the manifest's processes
    assert res.exit_code == 0, res.output
    assert (path.parent / "out" / "pressure_sweep.h5").read_bytes() == first


def test_ctrl_c_during_a_process_sweep_writes_nothing_and_leaves_no_workers(write_manifest):
    import subprocess
    import sys
    import uuid

    big = {
        **SWEEP,
        "pressures": [f"{4.3 + 0.1 * i:.1f} MPa" for i in range(20)],
        "forces": [f"{k} kN" for k in range(1, 11)],
        "duration": "20 s",
    }
    path = write_manifest(_sweep_manifest(stages={"pressure_sweep": big}))
    mark = uuid.uuid4().hex
    env = {**os.environ, "HYDROCLI_TEST_MARK": mark}
    proc = subprocess.Popen(
        [sys.executable, "-m", "hydrocli", "pressure-sweep", str(path), "--executor", "processes"],
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        cwd=path.parent,
    )
    head = [proc.stderr.readline() for _ in range(1)]
    while "running" not in head[-1] and head[-1] and len(head) < 50:
        head.append(proc.stderr.readline())
    assert "running" in head[-1], head  # the stage has started
    # the pool is up (a worker process carries the mark): interrupt now, while its batches run
    # (an event, not a fixed sleep: under load the sweep could finish first, or not yet start)
    deadline = time.monotonic() + 60
    while len(_marked(mark)) < 2 and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert proc.poll() is None and len(_marked(mark)) >= 2, "no worker started"
    proc.send_signal(signal.SIGINT)
    err = proc.communicate(timeout=60)[1]
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in without_swallowed_interrupts(err), err
    assert not (path.parent / "out" / "pressure_sweep.h5").exists()
    deadline = time.monotonic() + 10
    while _marked(mark) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not _marked(mark)  # no worker or fork server outlives the run


def _marked(mark: str) -> list[int]:
    pids = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/environ", "rb") as f:
                    if mark.encode() in f.read():
                        pids.append(int(d))
            except OSError:
                continue
    return pids
