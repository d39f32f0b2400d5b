"""The figure helper process: the same bytes as drawing here, a fallback on any failure, no
inherited lock, and gone when its parent's pipe closes."""

from __future__ import annotations

import os
from collections import deque
from pathlib import Path
from threading import Lock

import numpy as np
import pytest
from matplotlib.figure import Figure
from matplotlib.ticker import FuncFormatter

from hydrocli import artefacts, figure_helper


def _figure(k: int) -> Figure:
    fig = Figure(figsize=(5, 3), layout="constrained")
    ax = fig.subplots()
    t = np.linspace(0, 1, 500)
    ax.plot(t, np.sin(2 * np.pi * k * t), label=f"mode {k}")
    ax.set_xlabel("time [s]")
    ax.legend()
    return fig


@pytest.fixture
def helper():
    h = figure_helper._Helper()
    yield h
    h.stop()


def test_the_helper_draws_the_same_bytes_as_this_process(helper):
    formats = ("png", "svg")
    here = {fmt: artefacts.figure_bytes(_figure(3), fmt, salt="f") for fmt in formats}
    assert helper.draw(_figure(3), formats, "f") == here
    assert helper.draw(_figure(2), ("png",), "g")["png"] != here["png"]  # it drew that one


def test_render_gives_every_figure_in_order_with_or_without_the_helper(monkeypatch):
    figs = {f"f{k}": _figure(k) for k in range(1, 5)}
    wanted = {n: ("png",) for n in figs}
    monkeypatch.setattr(figure_helper, "ENABLED", False)
    alone = figure_helper.render(figs, wanted)
    monkeypatch.setattr(figure_helper, "ENABLED", True)
    both = figure_helper.render({n: _figure(int(n[1])) for n in figs}, wanted)
    assert list(both) == list(figs) and both == alone


def test_a_figure_the_helper_cannot_take_is_left_to_this_process(helper, monkeypatch):
    monkeypatch.setattr(figure_helper, "_FAILED", [])
    fig = _figure(1)
    fig.axes[0].xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x:g} s"))  # no pickle
    todo, done = deque(["odd"]), {}
    figure_helper._feed(helper, {"odd": fig}, {"odd": ("png",)}, todo, done, Lock())
    assert list(todo) == ["odd"] and not done  # handed back, to be drawn here
    assert figure_helper._FAILED and figure_helper._helper() is None  # not used again


def test_the_helper_holds_no_lock_and_leaves_when_its_pipe_closes(helper, tmp_path: Path):
    with artefacts.OutputLock(tmp_path) as lock:
        assert lock.held
        helper.draw(_figure(1), ("png",), "f")  # it runs: started, imported, served
        assert helper.ready()
        fds = os.listdir(f"/proc/{helper.proc.pid}/fd")
        targets = {os.readlink(f"/proc/{helper.proc.pid}/fd/{fd}") for fd in fds}
        assert not any(str(tmp_path) in t for t in targets), targets
    helper.proc.stdin.close()  # what the kernel does when the parent dies
    assert helper.proc.wait(timeout=60) == 0


def test_render_never_waits_for_a_helper_that_is_still_starting(monkeypatch):
    """A helper not yet through its imports gets no figure: all are drawn here."""

    class Starting:
        def ready(self) -> bool:
            return False

        def draw(self, *args):
            raise AssertionError("a starting helper was given a figure")

    monkeypatch.setattr(figure_helper, "_helper", lambda: Starting())
    figs = {"a": _figure(1), "b": _figure(2)}
    out = figure_helper.render(figs, {"a": ("png",), "b": ("png",)})
    assert list(out) == ["a", "b"] and out["a"]["png"] != out["b"]["png"]


def test_no_helper_while_the_machine_is_busy(monkeypatch):
    monkeypatch.delenv(figure_helper.MODE_VARIABLE, raising=False)  # auto
    monkeypatch.setattr(figure_helper, "_HELPERS", [])
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1})
    monkeypatch.setattr(os, "getloadavg", lambda: (1.6, 1.0, 1.0))  # 2 cores, ~2 busy
    assert not figure_helper.idle_core() and figure_helper._helper() is None
    monkeypatch.setattr(os, "getloadavg", lambda: (1.2, 1.0, 1.0))  # this process + a bit
    assert figure_helper.idle_core()
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0})
    assert not figure_helper.idle_core()  # one core: nothing to share


def test_figures_the_helper_draws_beside_the_next_stages_have_the_same_bytes(
    quick_run, tmp_path: Path, monkeypatch
):
    """Every stage's figures drawn by the helper process from the artefact's temporary file,
    while this process runs the next stages: the same files as the shared quick run."""
    from hydrocli import manifest, runner

    monkeypatch.setenv(figure_helper.MODE_VARIABLE, "always")
    monkeypatch.setattr(figure_helper, "_FAILED", [])
    monkeypatch.setattr(figure_helper.StageJob, "take_back", lambda self: False)  # all to it
    monkeypatch.setattr(figure_helper, "backlog", lambda: 0)  # even with a stage waiting
    jobs: list = []
    submit = figure_helper.submit
    monkeypatch.setattr(figure_helper, "submit", lambda *a: jobs.append(submit(*a)) or jobs[-1])
    out = tmp_path / "out"
    runner.run(manifest.load("quick").with_output(out), until="datagen")
    assert len(jobs) == 4 and all(j is not None and j.files for j in jobs)  # it drew them all
    made = sorted(
        p.relative_to(out)
        for p in out.rglob("*")
        if p.suffix in (".h5", ".png", ".svg", ".md") and not p.name.endswith(".recording.h5")
    )
    assert any(p.suffix == ".svg" for p in made) and len(made) > 10
    for rel in made:
        assert (out / rel).read_bytes() == (quick_run.out / rel).read_bytes(), rel


def test_the_helper_can_be_switched_off_or_used_whatever_the_load(monkeypatch):
    class Started:  # stands for the started process
        pass

    monkeypatch.setattr(figure_helper, "_HELPERS", [Started()])
    monkeypatch.setattr(figure_helper, "_FAILED", [])
    monkeypatch.setattr(figure_helper, "idle_core", lambda: False)  # a busy machine
    monkeypatch.setenv(figure_helper.MODE_VARIABLE, "always")
    assert isinstance(figure_helper._helper(), Started)
    monkeypatch.setattr(figure_helper, "idle_core", lambda: True)
    monkeypatch.setenv(figure_helper.MODE_VARIABLE, "never")
    assert (
        figure_helper._helper() is None and figure_helper.submit("sizing", Path(), Path()) is None
    )
