"""Ctrl-C and SIGTERM: 130 from the first instant to the last, a second signal exits at once
with the lock released, and an interrupt swallowed by a finaliser still exits 130."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import h5py
import pytest
import yaml

from hydrocli import artefacts, manifest
from hydrocli.artefacts import OutputLock
from tests.conftest import load_builtin, without_swallowed_interrupts


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(Path(artefacts.__file__).resolve().parents[2])}


def _hydrocli(*args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "hydrocli", *args],
        env=_env(),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


SWALLOWED = r"""
import os, signal, sys, time
sys.argv = ["hydrocli", "validate", "quick"]
from hydrocli import interrupts
interrupts.install()
from hydrocli import manifest
real = manifest.load
class Finaliser:
    def __del__(self):  # a KeyboardInterrupt raised in here is only "Exception ignored"
        os.kill(os.getpid(), signal.SIGINT)
        time.sleep(0.2)
def load(*args, **kwargs):
    Finaliser()
    return real(*args, **kwargs)
manifest.load = load
from hydrocli.__main__ import main
main()
"""


def test_an_interrupt_swallowed_by_a_finaliser_still_exits_130():
    proc = subprocess.run(
        [sys.executable, "-c", SWALLOWED], env=_env(), capture_output=True, text=True, timeout=60
    )
    assert proc.returncode == 130, proc.stderr
    # Python swallowed it, and would print "Exception ignored" and a traceback: one line only
    assert proc.stderr.strip() == "hydrocli: error: interrupted", proc.stderr


BROKEN_IMPORT = r"""
import os, signal, sys
sys.argv = ["hydrocli", "validate", "quick"]
from hydrocli import interrupts
interrupts.install()
from hydrocli import manifest
def load(*args, **kwargs):  # what a C extension does when a signal lands in its init
    try:
        os.kill(os.getpid(), signal.SIGTERM)
    except KeyboardInterrupt:
        raise ImportError("initialization failed") from None
manifest.load = load
from hydrocli.__main__ import main
main()
"""


def test_an_error_caused_by_the_signal_is_the_interrupt_not_an_internal_error():
    proc = subprocess.run(
        [sys.executable, "-c", BROKEN_IMPORT],
        env=_env(),
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 130, proc.stderr
    assert proc.stderr.strip() == "hydrocli: error: interrupted", proc.stderr


def _catches(pid: int, sig: signal.Signals) -> bool:
    """Whether process ``pid`` has a handler for ``sig`` (its SigCgt mask in /proc)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    caught = next(ln.split()[1] for ln in status.splitlines() if ln.startswith("SigCgt:"))
    return bool(int(caught, 16) >> (sig - 1) & 1)


def _started(proc: subprocess.Popen) -> None:
    """Wait until hydrocli has installed its signal handlers (its first instant: before
    that the interpreter itself is starting, and SIGTERM's default action ends it)."""
    deadline = time.monotonic() + 60  # a hang guard only
    while not _catches(proc.pid, signal.SIGTERM) and proc.poll() is None:
        assert time.monotonic() < deadline, "hydrocli never installed its handlers"
        time.sleep(0.002)


@pytest.mark.parametrize("command", ["validate", "report"])
def test_sigterm_at_any_moment_is_130_or_done(tmp_path, command):
    args = [command, "quick"] + (["-o", str(tmp_path / "out")] if command == "report" else [])
    for delay in (0.15, 0.4, 0.8, 1.3):  # from the moment its handlers are in place
        proc = _hydrocli(*args)
        _started(proc)
        time.sleep(delay)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode in (0, 130), (delay, proc.returncode, err)
        assert "Traceback" not in err and len(err.strip().splitlines()) <= 1, err


def test_sigterm_at_20_moments_of_the_report_build_is_one_line_and_no_half_report(
    tmp_path, quick_run
):
    """The quick run's report rebuilt (--force) and SIGTERMed at 20 moments spread over the
    build: exit 130 and one line each time (or 0 if it had finished), and report.html and
    report.md are each the old file or the new one, never a part."""
    ref = tmp_path / "ref"
    shutil.copytree(quick_run.out, ref)
    names = ("report.html", "report.md")
    for name in names:  # the old report: told apart from the new one by a last line
        with open(ref / name, "a", encoding="utf-8") as f:
            f.write("\n<!-- the old report -->\n")
    old = {n: (ref / n).read_bytes() for n in names}
    build = ["report", "quick", "-o", str(ref), "--force", "-q"]
    proc = _hydrocli(*build)
    _started(proc)
    began = time.monotonic()
    assert proc.wait(timeout=300) == 0, proc.stderr.read() if proc.stderr else ""
    duration = time.monotonic() - began
    assert all((ref / n).read_bytes() != old[n] for n in names)
    interrupted = 0
    for i in range(20):
        out = tmp_path / f"run{i}"
        shutil.copytree(quick_run.out, out)
        for name in names:
            (out / name).write_bytes(old[name])
        proc = _hydrocli(*build[:3], str(out), *build[4:])
        _started(proc)
        time.sleep(duration * (i + 0.5) / 20)
        proc.send_signal(signal.SIGTERM)
        _, err = proc.communicate(timeout=300)
        assert proc.returncode in (0, 130), (i, proc.returncode, err)
        assert err.strip() == ("hydrocli: error: interrupted" if proc.returncode else ""), err
        interrupted += proc.returncode == 130
        left = {n: (out / n).read_bytes() for n in names}
        if left != old:  # the new report (it names its folder): whole, as built unhindered
            assert _hydrocli(*build[:3], str(out), *build[4:]).wait(timeout=300) == 0
        for name in names:
            assert left[name] in (old[name], (out / name).read_bytes()), (i, name)
        assert not list(out.rglob(artefacts.TMP_GLOB)), i
        shutil.rmtree(out)
    # most moments fell inside the build (on a loaded machine its length varies run to run: 14
    # of 20 were inside at load 4, so 15 would fail for timing, not for the behaviour tested)
    assert interrupted >= 10, interrupted


def test_a_second_signal_exits_at_once_with_the_lock_released(tmp_path):
    out = tmp_path / "out"
    proc = _hydrocli("run-all", "quick", "-q", "-o", str(out))
    deadline = time.monotonic() + 60
    while artefacts.lock_owner(out) is None and time.monotonic() < deadline:
        time.sleep(0.05)  # wait until the run holds the lock
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)  # a hang guard only
    assert proc.returncode == 130, err
    assert "Traceback" not in without_swallowed_interrupts(err), err
    assert artefacts.lock_owner(out) is None
    with OutputLock(out) as lock:
        assert lock.held
    assert manifest.load("quick").stages  # the manifest is untouched


def _bench_manifest(tmp_path: Path, quick_run) -> Path:
    """The session quick run copied, its bench paced to wall-clock time over a long profile."""
    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    data = load_builtin("quick")
    data["output"] = str(out)
    bench = data["stages"]["bench"]
    bench["realtime"] = True
    bench["profile"] = [
        {"force": "0 N", "duration": "0.05 s"},
        {"force": "5 kN", "duration": "30 s"},
    ]
    path = tmp_path / "bench.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_ctrl_c_during_bench_keeps_the_recording_and_leaves_the_valve_safe(tmp_path, quick_run):
    path = _bench_manifest(tmp_path, quick_run)
    m = manifest.load(path)
    recording = m.artefact_path("bench").with_suffix(".recording.h5")
    proc = _hydrocli("bench", str(path))
    deadline = time.monotonic() + 60
    size = None  # wait for the first flushed block: the file grows past its first size
    while time.monotonic() < deadline and proc.poll() is None:
        if recording.is_file():
            size = size or recording.stat().st_size
            if recording.stat().st_size > size:
                break
        time.sleep(0.02)
    assert proc.poll() is None, proc.communicate()[1]
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=30)  # a hang guard only
    assert proc.returncode == 130, err
    errors = [line for line in err.splitlines() if "error" in line or "interrupted" in line]
    assert len(errors) == 1 and "Traceback" not in without_swallowed_interrupts(err), err
    assert "interrupted by SIGINT" in errors[0] and "safe state: valve set to 0 V" in errors[0]
    assert artefacts.lock_owner(m.output_dir) is None
    with h5py.File(recording, "r") as f:  # complete and readable, up to the interrupt
        status, reason = (f.attrs[k].decode() for k in ("status", "reason"))
        samples = {g: int(f[g]["force"].shape[0]) for g in f if "force" in f[g]}
    assert status == "aborted" and "safe state: valve set to 0 V" in reason, reason
    ((_, n),) = samples.items()  # the first controller's run, cut short
    assert 0 < n < 30_000 and f"{n} samples saved in" in errors[0], (samples, errors[0])
