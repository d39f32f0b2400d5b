"""Stage order, up-to-date checks, the output-folder lock, progress and run records.

A stage is up to date when its artefact exists, is a valid artefact of that stage, and was made
from the same resolved parameters, the same input digests, the same hydrocli version and the
same code: the source of the stage's module and of every hydrocli module it imports, the runner,
and the versions of numpy, scipy, control, numba and h5py (:mod:`hydrocli.sourcecode`;
``ignore_code`` / ``--ignore-code`` leaves the code out).
"""

from __future__ import annotations

import contextlib
import signal
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from hydrocli import __version__, artefacts, figure_helper, interrupts, sourcecode, stages
from hydrocli.errors import (
    ArtefactError,
    EnvironmentFailure,
    HydroError,
    InputError,
    Interrupted,
    StageError,
)
from hydrocli.manifest import Manifest
from hydrocli.outputs import null_progress
from hydrocli.sources import RunOptions, stage_context
from hydrocli.stages.registry import STAGES

__all__ = [
    "StageStatus",
    "StageRun",
    "stage_params",
    "stage_code",
    "upstream",
    "take_inputs",
    "status",
    "select",
    "Reporter",
    "run",
    "figure_dir",
]

UP_TO_DATE, STALE, MISSING, INVALID = "up-to-date", "stale", "missing", "invalid"
RUN_RECORD = "run-record.json"


@dataclass
class StageStatus:
    """Where one stage stands: its state, the reason, and its artefact path.

    Parameters
    ----------
    stage : str
        Stage name.
    state : str
        ``up-to-date``, ``stale``, ``missing`` or ``invalid``.
    reason : str
        Why, in a few words (e.g. which input changed).
    artefact : pathlib.Path
        Where its artefact is (or would be) written.
    """

    stage: str
    state: str
    reason: str
    artefact: Path

    def as_dict(self) -> dict[str, str]:
        """JSON-able form (the artefact path as a string).

        Returns
        -------
        dict of str to str
        """
        return {
            "stage": self.stage,
            "state": self.state,
            "reason": self.reason,
            "artefact": str(self.artefact),
        }


@dataclass
class StageRun:
    """What the runner did with one stage.

    Parameters
    ----------
    stage : str
        Stage name.
    action : str
        ``ran``, ``skipped``, ``failed`` or ``would-run`` (dry run).
    reason : str
        Why (e.g. "parameters changed", "up to date").
    seconds : float, optional
        Wall-clock time the stage took [s].
    results : dict, optional
        The stage's ``results`` (when it ran).
    artefact : str, optional
        Path of the artefact written.
    """

    stage: str
    action: str  # ran | skipped | failed | would-run
    reason: str
    seconds: float = 0.0
    results: dict[str, Any] = field(default_factory=dict)
    artefact: str = ""

    def as_dict(self) -> dict[str, Any]:
        """JSON-able form (seconds rounded to ms).

        Returns
        -------
        dict
        """
        return {
            "stage": self.stage,
            "action": self.action,
            "reason": self.reason,
            "seconds": round(self.seconds, 3),
            "artefact": self.artefact,
            "results": self.results,
        }


def stage_params(manifest: Manifest, stage: str) -> dict[str, Any]:
    """Everything the stage's output depends on besides its inputs (hashed into the artefact).

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    stage : str
        Stage name.

    Returns
    -------
    dict
        JSON-able ``stage`` (its parameters), ``bench`` and ``controller`` sections, and the
        manifest's ``operating_pressure`` for the stages that run at it.
    """
    out: dict[str, Any] = {
        "stage": manifest.stages[stage].model_dump(mode="json"),
        "bench": manifest.bench.model_dump(mode="json"),
        "controller": manifest.controller.model_dump(mode="json"),
    }
    if stage in stages.OPERATING_STAGES:
        out["operating_pressure"] = manifest.model.operating_pressure
    return out


def _input_digests(
    manifest: Manifest, stage: str, pending: dict[str, Path] | None = None
) -> dict[str, str | None]:
    """Digests of the input artefacts and of any outside file the stage reads (a recording).

    ``pending`` maps an artefact written this run but not yet renamed into place (its figures
    are still being drawn) to its temporary file: the same bytes it will have.
    """
    out: dict[str, str | None] = {}
    for name in manifest.stages[stage].reads:
        p = (pending or {}).get(name) or manifest.artefact_path(name)
        out[name] = artefacts.digest(p) if p.exists() else None
    external = STAGES[stage].external_files
    for rel in external(manifest.stages[stage]) if external else []:
        p = manifest.path.parent / rel
        out[f"file:{rel}"] = artefacts.digest(p) if p.is_file() else None
    return out


def status(manifest: Manifest, *, ignore_code: bool = False) -> list[StageStatus]:
    """State of every stage, in execution order; staleness propagates downstream.

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    ignore_code : bool, optional
        Do not count a change of hydrocli's source or of a library version
        (:mod:`hydrocli.sourcecode`) as a reason to rerun (``--ignore-code``).

    Returns
    -------
    list of StageStatus
    """
    result: list[StageStatus] = []
    changed: set[str] = set()
    for stage in manifest.stages:
        st = _stage_status(manifest, stage, changed, ignore_code)
        if st.state != UP_TO_DATE:
            changed.add(manifest.writes(stage))
        result.append(st)
    return result


def stage_code(stage: str) -> dict[str, Any]:
    """The code record of a stage: its module, what it imports, and the runner that writes it.

    Parameters
    ----------
    stage : str
        Stage name.

    Returns
    -------
    dict
        See :func:`hydrocli.sourcecode.stage_code`.
    """
    return sourcecode.stage_code([STAGES[stage].module, __name__])


def _stage_status(
    manifest: Manifest,
    stage: str,
    changed: set[str],
    ignore_code: bool = False,
    pending: dict[str, Path] | None = None,
) -> StageStatus:
    path = manifest.artefact_path(manifest.writes(stage))
    if not path.exists():
        return StageStatus(stage, MISSING, "no artefact yet", path)
    try:
        prov = artefacts.provenance(path, stage)  # verified; not re-read while unchanged
    except ArtefactError as exc:
        return StageStatus(stage, INVALID, exc.message, path)
    upstream = [a for a in manifest.stages[stage].reads if a in changed]
    if upstream:
        return StageStatus(stage, STALE, f"input {upstream[0]!r} will change", path)
    if prov["hydrocli_version"] != __version__:
        return StageStatus(stage, STALE, f"made by hydrocli {prov['hydrocli_version']}", path)
    if prov["params_hash"] != artefacts.params_hash(stage_params(manifest, stage)):
        reason = _changed_key(prov["params"], stage_params(manifest, stage))
        return StageStatus(stage, STALE, reason, path)
    if prov["seed"] != manifest.seed:
        return StageStatus(stage, STALE, "seed changed", path)
    code = None if ignore_code else sourcecode.code_change(prov.get("code"), stage_code(stage))
    if code:
        return StageStatus(stage, STALE, code, path)
    if prov["inputs"] != _input_digests(manifest, stage, pending):
        return StageStatus(stage, STALE, "an input artefact changed", path)
    return StageStatus(stage, UP_TO_DATE, "artefact matches parameters and inputs", path)


def _changed_key(old: dict, new: dict, prefix: str = "") -> str:
    """Name the first parameter that differs (why a stage reruns)."""
    for key in sorted(set(old) | set(new)):
        a, b = old.get(key), new.get(key)
        if a != b:
            if isinstance(a, dict) and isinstance(b, dict):
                return _changed_key(a, b, f"{prefix}{key}.")
            label = f"{prefix}{key}".removeprefix("stage.")
            return f"parameter {label} changed ({a!r} -> {b!r})"
    return "parameters changed"


def select(
    manifest: Manifest,
    *,
    only: str | None = None,
    start: str | None = None,
    until: str | None = None,
) -> list[str]:
    """Stages to consider, in order, honouring ``--from`` / ``--until`` / a single stage.

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    only : str, optional
        Run this stage only.
    start : str, optional
        First stage of the range (``--from``).
    until : str, optional
        Last stage of the range (``--until``).

    Returns
    -------
    list of str

    Raises
    ------
    hydrocli.errors.InputError
        If a named stage is not in the manifest, or ``--from`` comes after ``--until`` (an
        empty range runs nothing: it is an error, not a silent no-op).
    """
    order = list(manifest.stages)
    listed = ", ".join(map(stages.cli_name, order))
    for name, opt in ((only, "stage"), (start, "--from"), (until, "--until")):
        if name is not None and name not in order:
            raise InputError(
                f"{manifest.path}: {opt} {stages.cli_name(name)!r} is not a stage of this manifest "
                f"(stages: {listed})"
            )
    if only is not None:
        return [only]
    i = order.index(start) if start else 0
    j = order.index(until) + 1 if until else len(order)
    if start is not None and until is not None and i >= j:
        raise InputError(
            f"{manifest.path}: --from {stages.cli_name(start)!r} comes after --until "
            f"{stages.cli_name(until)!r}: no stage to run (order: {listed})"
        )
    return order[i:j]


class Reporter:
    """Receives progress events; the CLI supplies one that prints (or stays quiet)."""

    def stage_start(self, stage: str, reason: str) -> None:
        """A stage is about to run.

        Parameters
        ----------
        stage : str
            Stage name.
        reason : str
            Why it runs.
        """
        ...

    def stage_done(self, run: StageRun) -> None:
        """A stage finished (ran, was skipped or failed).

        Parameters
        ----------
        run : StageRun
            What happened.
        """
        ...

    def progress(self, description: str, total: int) -> Any:
        """A progress context for a long loop inside a stage.

        Parameters
        ----------
        description : str
            What is being done.
        total : int
            Units of work.

        Returns
        -------
        contextlib.AbstractContextManager
            Yields a task with ``advance(n)``.
        """
        return null_progress(description, total)


def run(
    manifest: Manifest,
    *,
    only: str | None = None,
    start: str | None = None,
    until: str | None = None,
    force: bool | set[str] = False,
    dry_run: bool = False,
    strict: bool = False,
    options: RunOptions | None = None,
    reporter: Reporter | None = None,
    ignore_code: bool = False,
    figure_formats: tuple[str, ...] = (),
    inputs_from: Path | None = None,
) -> list[StageRun]:
    """Run the selected stages in order, skipping those already up to date.

    Parameters
    ----------
    manifest : Manifest
    only, start, until : str, optional
        One stage only, or the first / last stage of the range.
    force : bool or set of str
        Rerun everything (True) or the named stages even when up to date.
    dry_run : bool
        Report what would run without running or locking anything.
    strict : bool
        Make a failed design check (``results["checks_failed"]``) an error.
    options : RunOptions, optional
        Command-line choices (executor, bench target) that are no stage's parameters.
    reporter : Reporter, optional
    ignore_code : bool, optional
        A changed hydrocli source or library version alone does not rerun a stage.
    figure_formats : tuple of str, optional
        Formats written beside each figure's PNG: ``"svg"``, ``"pdf"`` (the PNG is always
        written: the report embeds it).
    inputs_from : pathlib.Path, optional
        Another output folder: the artefacts the chosen stages read but do not write (and
        those they depend on) are copied from it first, with their figures and summaries
        (``--inputs-from``; an artefact already here must be the same file).

    Raises
    ------
    hydrocli.errors.ArtefactError
        If a chosen stage's input is missing and no chosen stage writes it (exit 3).

    Returns
    -------
    list of StageRun
    """
    reporter = reporter or Reporter()
    chosen = select(manifest, only=only, start=start, until=until)
    if dry_run:
        return _plan(manifest, chosen, force, ignore_code)
    if inputs_from is not None and not dry_run:
        with _output_lock(manifest, chosen, True):
            take_inputs(manifest, chosen, Path(inputs_from))
    _check_inputs(manifest, chosen, inputs_from)
    with _output_lock(manifest, chosen, force, ignore_code), _sigterm_as_interrupt():
        runs: list[StageRun] = []
        changed = _stale_before(manifest, chosen[0], ignore_code) if chosen else set()
        queue = _Commits(manifest)
        with queue:
            for stage in chosen:
                interrupts.check()  # a Ctrl-C swallowed somewhere still stops the run
                queue.commit_drawn()
                # each stage is checked when its turn comes, after the earlier ones ran: those
                # are up to date then, so only the stale stages before the range propagate
                # (what status() would say now, without re-reading every artefact each time)
                st = _stage_status(manifest, stage, changed, ignore_code, queue.pending())
                forced = force is True or (isinstance(force, set) and stage in force)
                if st.state == UP_TO_DATE and not forced:
                    _figures_if_missing(manifest, stage, figure_formats)
                    r = StageRun(stage, "skipped", "up to date", artefact=str(st.artefact))
                    reporter.stage_done(r)
                    runs.append(r)
                    continue
                reason = "forced" if forced and st.state == UP_TO_DATE else st.reason
                reporter.stage_start(stage, reason)
                runs.append(
                    _run_stage(
                        manifest, stage, reason, strict, options, reporter, figure_formats, queue
                    )
                )
        return runs


def _stale_before(manifest: Manifest, first: str, ignore_code: bool) -> set[str]:
    """Artefacts of the stages before ``first`` (outside the range) that are not up to date.

    No stage of the range can change them (a stage reads only earlier stages' artefacts).
    """
    changed: set[str] = set()
    for stage in manifest.stages:
        if stage == first:
            break
        if _stage_status(manifest, stage, changed, ignore_code).state != UP_TO_DATE:
            changed.add(manifest.writes(stage))
    return changed


def upstream(manifest: Manifest, chosen: list[str]) -> list[str]:
    """Artefacts the chosen stages need but do not write, and everything those depend on.

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    chosen : list of str
        Stages that will run.

    Returns
    -------
    list of str
        Artefact names, in stage order.
    """
    made = {manifest.writes(s) for s in chosen}
    need: set[str] = set()
    todo = [a for s in chosen for a in manifest.stages[s].reads if a not in made]
    while todo:
        name = todo.pop()
        if name in need:
            continue
        need.add(name)
        todo += list(manifest.stages[manifest.producer(name)].reads)
    return [manifest.writes(s) for s in manifest.stages if manifest.writes(s) in need]


def take_inputs(manifest: Manifest, chosen: list[str], folder: Path) -> list[Path]:
    """Copy the :func:`upstream` artefacts of ``chosen`` from another output folder.

    Each artefact comes with its Markdown summary and figure folder; the copy is byte for
    byte, so its digest (and the up-to-date check of the stages reading it) is unchanged.

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest (its output folder receives the copies).
    chosen : list of str
        Stages that will run.
    folder : pathlib.Path
        The output folder to take them from.

    Returns
    -------
    list of pathlib.Path
        The artefacts copied (those already here and identical are left alone).

    Raises
    ------
    hydrocli.errors.ArtefactError
        If one is missing or corrupt in ``folder``, or here already with other bytes.
    """

    copied = []
    for name in upstream(manifest, chosen):
        here = manifest.artefact_path(name)
        rel = here.relative_to(manifest.output_dir)
        there = folder / rel
        stage = manifest.producer(name)
        artefacts.check_inside(there, folder, "artefact")  # a regular file, no link out
        artefacts.read(there, stage)  # exists, is whole, is of that stage
        if here.exists():
            if artefacts.digest(here) != artefacts.digest(there):
                raise ArtefactError(
                    f"{here}: exists and differs from {there}; remove it, or drop --inputs-from"
                )
            continue
        artefacts.confine(here, manifest.output_dir)
        data = artefacts.read_inside(there, folder, "artefact")
        summary = there.with_suffix(".md")
        text = artefacts.read_inside(summary, folder, "summary") if _present(summary) else None
        figs = folder / "figures" / stage
        if figs.is_dir() and not figure_dir(manifest, stage).exists():
            artefacts.copy_folder(figs, figure_dir(manifest, stage), folder, manifest.output_dir)
        if text is not None:
            artefacts.write_bytes(
                artefacts.confine(here.with_suffix(".md"), manifest.output_dir), text
            )
        artefacts.write_bytes(here, data)
        copied.append(here)
    return copied


def _present(path: Path) -> bool:
    """Whether anything is at ``path`` (a dangling link too: it is refused, not skipped)."""
    return path.exists() or path.is_symlink()


def _check_inputs(manifest: Manifest, chosen: list[str], inputs_from: Path | None) -> None:
    """A chosen stage whose input no chosen stage writes needs that artefact here already."""
    made = {manifest.writes(s) for s in chosen}
    for stage in chosen:
        for name in manifest.stages[stage].reads:
            path = manifest.artefact_path(name)
            if name in made or path.exists():
                continue
            first = stages.cli_name(manifest.producer(name))
            raise ArtefactError(
                f"{path}: {stages.cli_name(stage)} reads artefact {name!r}, which is not in "
                f"this output folder; run from an earlier stage (--from {first}) or take it "
                "from another output folder (--inputs-from DIR)"
            )


def _plan(
    manifest: Manifest, chosen: list[str], force: bool | set[str], ignore_code: bool = False
) -> list[StageRun]:
    plan = []
    for st in status(manifest, ignore_code=ignore_code):
        if st.stage not in chosen:
            continue
        forced = force is True or (isinstance(force, set) and st.stage in force)
        if st.state == UP_TO_DATE and not forced:
            plan.append(StageRun(st.stage, "skipped", "up to date", artefact=str(st.artefact)))
        else:
            plan.append(
                StageRun(
                    st.stage,
                    "would-run",
                    "forced" if forced else st.reason,
                    artefact=str(st.artefact),
                )
            )
    return plan


def _run_stage(
    manifest: Manifest,
    stage: str,
    reason: str,
    strict: bool,
    options: RunOptions | None,
    reporter: Reporter,
    figure_formats: tuple[str, ...],
    queue: _Commits,
) -> StageRun:
    st = STAGES[stage]
    cfg = manifest.stages[stage]
    out_path = manifest.artefact_path(manifest.writes(stage))
    inputs = {manifest.producer(a): queue.read(a) for a in cfg.reads}
    writes = [out_path, out_path.with_suffix(".md"), figure_dir(manifest, stage) / "x"]
    if st.records:  # written while it runs (the bench)
        writes.append(out_path.with_suffix(".recording.h5"))
    for target in writes:
        artefacts.confine(target, manifest.output_dir)
    started = time.perf_counter()
    wall = datetime.now(UTC).isoformat(timespec="seconds")
    try:
        # the runner opens what the stage reads (recordings) and builds what it drives (the
        # bench target, the recording sink, the executor): the stage itself stays pure
        ctx = stage_context(manifest, stage, st, inputs, options, reporter.progress)
        figure_helper.start()  # it starts while the stage computes, ready for its figures
        output = st.run(cfg, ctx)
        if st.records:  # a real bench's result is never overwritten
            artefacts.keep_real_bench_artefact(out_path, str(output.results.get("target")))
        if ctx.operating_point is not None:  # which operating point it ran at, and why
            for key, value in ctx.operating_point.as_results().items():
                output.results.setdefault(key, value)
        provenance = {
            "params": stage_params(manifest, stage),
            "seed": manifest.seed,
            "inputs": _input_digests(manifest, stage, queue.pending()),
            "code": stage_code(stage),
        }
        # summary and figures first, the artefact last: a kill anywhere leaves no artefact
        # without them, so the stage reruns whole.  The figures may be drawn by the helper
        # process while the next stage computes: the artefact waits in its temporary file
        # (which the next stage reads) until they are written (_Commits)
        written = artefacts.PendingArtefact(out_path, stage, output, provenance)
        queue.add(stage, st, written, figure_formats, wall, started)
        artefacts.write_text(out_path.with_suffix(".md"), st.summary(written.artefact))
        interrupts.check()
        queue.start_figures(stage)
    except KeyboardInterrupt:
        queue.discard(stage)
        _record(manifest, stage, wall, time.perf_counter() - started, "interrupted")
        raise Interrupted(f"{stage}: interrupted; earlier artefacts are intact") from None
    except HydroError:
        queue.discard(stage)
        _record(manifest, stage, wall, time.perf_counter() - started, "failed")
        raise
    except BaseException:
        queue.discard(stage)
        raise
    seconds = time.perf_counter() - started
    result = StageRun(stage, "ran", reason, seconds, output.results, str(out_path))
    reporter.stage_done(result)
    failed = output.results.get("checks_failed") or []
    if strict and failed:
        raise StageError(f"{stage}: design check(s) failed under --strict: {', '.join(failed)}")
    return result


@dataclass
class _Waiting:
    """A stage's artefact in its temporary file, waiting for its figures."""

    stage: str
    module: Any
    written: artefacts.PendingArtefact
    formats: tuple[str, ...]
    wall: str
    started: float
    job: Any = None  # figure_helper.StageJob: the helper process draws them
    files: dict[str, dict[str, bytes]] | None = None  # drawn here


class _Commits:
    """The artefacts written this run that are not yet in place, renamed in stage order.

    A stage's artefact is renamed into place only after its figures and summary are written,
    and only after every earlier stage's: an interrupted run leaves only complete artefacts
    (it discards the waiting ones), a failed stage leaves the earlier ones committed.  While
    the helper process draws a stage's figures (:func:`hydrocli.figure_helper.submit`), the
    next stages read the artefact from its temporary file (the same bytes).
    """

    def __init__(self, manifest: Manifest) -> None:
        self.manifest = manifest
        self.waiting: list[_Waiting] = []

    def __enter__(self) -> _Commits:
        return self

    def __exit__(self, kind: Any, exc: BaseException | None, tb: Any) -> None:
        if isinstance(exc, Interrupted):
            self.discard_all()
            return
        first = self.waiting[0].stage if self.waiting else "run"
        try:
            if isinstance(exc, KeyboardInterrupt):
                raise exc
            self.commit_all()  # done, or a later stage failed: the earlier ones ran well
        except KeyboardInterrupt:
            self.discard_all()
            raise Interrupted(f"{first}: interrupted; earlier artefacts are intact") from None
        except BaseException:
            self.discard_all()
            raise

    def pending(self) -> dict[str, Path]:
        """Artefact name -> its temporary file, for the artefacts not yet in place."""
        return {self.manifest.writes(w.stage): w.written.tmp for w in self.waiting}

    def read(self, name: str) -> artefacts.Artefact:
        """An input artefact: the one written this run if it is still waiting, else the file.

        Parameters
        ----------
        name : str
            Artefact name.

        Returns
        -------
        hydrocli.artefacts.Artefact
        """
        stage = self.manifest.producer(name)
        w = self._entry(stage)
        if w is None:
            return artefacts.read(self.manifest.artefact_path(name), stage)
        art = artefacts.read(w.written.tmp, stage)  # read afresh, as from its final file
        art.path = w.written.artefact.path
        return art

    def add(
        self,
        stage: str,
        module: Any,
        written: artefacts.PendingArtefact,
        formats: tuple[str, ...],
        wall: str,
        started: float,
    ) -> None:
        """Queue a stage's artefact (its figures are started by :meth:`start_figures`)."""
        self.waiting.append(_Waiting(stage, module, written, formats, wall, started))

    def start_figures(self, stage: str) -> None:
        """Hand the stage's figures to the helper process, or draw them here now; then commit
        what is complete."""
        w = self._entry(stage)
        assert w is not None
        if _helper_can_make(stage, w.module) and not figure_helper.backlog():
            # the helper takes them unless it has a stage waiting already: then this
            # process draws them, and both draw while the computation goes on
            w.job = figure_helper.submit(stage, w.written.tmp, w.written.artefact.path, w.formats)
        if w.job is None and w.files is None:
            w.files = figure_helper.stage_files(stage, w.module, w.written.artefact, w.formats)
        self.commit_drawn()

    def commit_drawn(self) -> None:
        """Commit, in order, the leading artefacts whose figures are drawn (never waits)."""
        while self.waiting and (
            self.waiting[0].files is not None
            or (self.waiting[0].job is not None and self.waiting[0].job.done.is_set())
        ):
            self._commit(self.waiting[0])

    def commit_all(self) -> None:
        """Commit every waiting artefact, in order.  This process draws, last first, the
        figures the helper has not started (it would only wait for them)."""
        for w in reversed(self.waiting):
            if w.job is not None and w.files is None and w.job.take_back():
                w.files = self._draw_here(w)
        while self.waiting:
            self._commit(self.waiting[0])

    def discard(self, stage: str) -> None:
        """Drop a stage's waiting artefact (its run failed or was interrupted)."""
        w = self._entry(stage)
        if w is not None:
            self.waiting.remove(w)
            if w.job is not None and not w.job.take_back():
                figure_helper.close()  # it is drawing them: stop it, they are not wanted
            w.written.discard()

    def discard_all(self) -> None:
        """Drop every waiting artefact (the run was interrupted): none is left in place."""
        for w in reversed(list(self.waiting)):
            self.discard(w.stage)
            _record(self.manifest, w.stage, w.wall, time.perf_counter() - w.started, "interrupted")

    def _entry(self, stage: str) -> _Waiting | None:
        return next((w for w in self.waiting if w.stage == stage), None)

    def _draw_here(self, w: _Waiting) -> dict[str, dict[str, bytes]]:
        return figure_helper.stage_files(w.stage, w.module, w.written.artefact, w.formats)

    def _commit(self, w: _Waiting) -> None:
        try:
            files = w.files
            if files is None and w.job is not None:
                files = w.job.result()
            if files is None:  # the helper did not draw them
                files = self._draw_here(w)
            _write_figure_files(self.manifest, w.stage, files)
            interrupts.check()
            w.written.commit()
        except HydroError:
            self.discard(w.stage)
            _record(self.manifest, w.stage, w.wall, time.perf_counter() - w.started, "failed")
            raise
        self.waiting.remove(w)
        _record(self.manifest, w.stage, w.wall, time.perf_counter() - w.started, "ran")


def _helper_can_make(stage: str, module: Any) -> bool:
    """Whether the helper process, importing ``hydrocli.stages.<stage>``, makes the same
    figures: the stage is hydrocli's own, its ``figures`` its module's (not replaced)."""
    origin = getattr(module.figures, "__module__", "") or ""
    return module is STAGES.get(stage) and origin.startswith(f"hydrocli.stages.{stage}.")


def figure_dir(manifest: Manifest, stage: str) -> Path:
    """Folder of a stage's PNG figures: ``<output>/figures/<stage>``.

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    stage : str
        Stage name.

    Returns
    -------
    pathlib.Path
    """
    return manifest.output_dir / "figures" / stage


#: Figure formats ``--figure-format`` accepts (PNG is always written).
FIGURE_FORMATS = ("png", "svg", "pdf")


def _write_figures(
    manifest: Manifest,
    stage: str,
    mod: Any,
    art: artefacts.Artefact,
    formats: tuple[str, ...] = (),
) -> None:
    """PNG of every figure, SVG of the zoomable ones (the report embeds it), and ``formats``."""
    _write_figure_files(manifest, stage, figure_helper.stage_files(stage, mod, art, formats))


def _write_figure_files(manifest: Manifest, stage: str, files: dict[str, dict[str, bytes]]) -> None:
    for name, by_format in files.items():
        for fmt, data in by_format.items():
            artefacts.write_bytes(figure_dir(manifest, stage) / f"{name}.{fmt}", data)


def _figures_if_missing(manifest: Manifest, stage: str, formats: tuple[str, ...] = ()) -> None:
    """Figures are made when the stage runs; an up-to-date stage whose figure folder is gone
    (deleted, or a copied artefact), or lacks a format asked for now (``--figure-format``),
    gets them again, else nothing is touched."""
    mod = STAGES[stage]
    folder = figure_dir(manifest, stage)
    if folder.is_dir() and all(any(folder.glob(f"*.{f}")) for f in ("png", *formats)):
        return
    art = artefacts.read(manifest.artefact_path(manifest.writes(stage)), stage)
    _write_figures(manifest, stage, mod, art, formats)


def _record(manifest: Manifest, stage: str, started: str, seconds: float, outcome: str) -> None:
    """Wall-clock run records live beside the artefacts, never inside them."""
    path = manifest.output_dir / RUN_RECORD
    try:
        record = artefacts.read_json(path) or {"runs": []}
    except ArtefactError:
        record = {"runs": []}
    record["runs"] = (
        record.get("runs", [])
        + [
            {
                "stage": stage,
                "started": started,
                "seconds": round(seconds, 3),
                "outcome": outcome,
                "hydrocli_version": __version__,
                "manifest": str(manifest.path),
            }
        ]
    )[-500:]
    artefacts.write_json(path, record)


@contextlib.contextmanager
def _output_lock(
    manifest: Manifest, chosen: list[str], force: bool | set[str], ignore_code: bool = False
) -> Iterator[None]:
    """The output-folder lock; a complete archive on a read-only disk needs none to be read.

    When the lock cannot be created (read-only file system, no permission) and every chosen
    stage is up to date, the run goes on without it: it writes nothing.
    """
    try:
        lock = artefacts.OutputLock(manifest.output_dir).__enter__()
    except EnvironmentFailure:
        if any(r.action != "skipped" for r in _plan(manifest, chosen, force, ignore_code)):
            raise
        yield
        return
    try:
        yield
    finally:
        lock.__exit__(None, None, None)


@contextlib.contextmanager
def _sigterm_as_interrupt() -> Iterator[None]:
    """SIGTERM (cron timeouts, CI cancels) unwinds like Ctrl-C, so cleanup code runs.

    The CLI installs :mod:`hydrocli.interrupts` first thing; then this does nothing.
    """
    if interrupts.installed():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    try:
        previous: Callable | int | None = signal.signal(signal.SIGTERM, handler)
    except ValueError:  # not in the main thread
        previous = None
    try:
        yield
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
