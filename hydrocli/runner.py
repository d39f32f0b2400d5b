"""Running the chosen stages: status -> context -> run -> write, under the output-folder lock.

For each stage, in the manifest's order, the runner asks :mod:`hydrocli.staleness` whether it
is up to date; if not, it reads the stage's inputs, builds what the stage receives
(:func:`hydrocli.sources.stage_context`), runs it (collecting its
:class:`~hydrocli.errors.HydroWarning` s into ``results["warnings"]``), and writes the
summary, the figures and then the artefact, in that order and in this process: a kill at
any point never leaves an artefact without its figures, so the stage reruns whole.  Run
records (wall-clock times) live beside the artefacts, never inside them.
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

from hydrocli import __version__, artefacts, interrupts, stages
from hydrocli.artefacts import figures as figure_files
from hydrocli.errors import (
    ArtefactError,
    EnvironmentFailure,
    HydroError,
    InputError,
    Interrupted,
    StageError,
)
from hydrocli.manifest import Manifest
from hydrocli.outputs import StageOutput, null_progress
from hydrocli.sources import RunOptions, stage_context
from hydrocli.stages.base import Stage
from hydrocli.stages.plotting import ZOOMABLE
from hydrocli.stages.registry import STAGES
from hydrocli.staleness import (
    UP_TO_DATE,
    input_digests,
    stage_code,
    stage_params,
    stage_status,
    status,
)

__all__ = [
    "StageRun",
    "upstream",
    "take_inputs",
    "select",
    "Reporter",
    "run",
    "figure_dir",
    "wanted_formats",
    "FIGURE_FORMATS",
]

RUN_RECORD = "run-record.json"


@dataclass
class StageRun:
    """What the runner did with one stage.

    Parameters
    ----------
    stage : str
        Stage name.
    action, reason : str
        ``ran``, ``skipped``, ``failed`` or ``would-run`` (dry run); why (e.g. "up to date").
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
        """JSON-able form (seconds rounded to ms)."""
        return {
            "stage": self.stage,
            "action": self.action,
            "reason": self.reason,
            "seconds": round(self.seconds, 3),
            "artefact": self.artefact,
            "results": self.results,
        }


def select(
    manifest: Manifest,
    *,
    only: str | None = None,
    start: str | None = None,
    until: str | None = None,
) -> list[str]:
    """Stages to consider, in order: one stage (``only``) or the range ``start`` .. ``until``
    (``--from`` / ``--until``).

    InputError if a named stage is not in the manifest, or the range is empty (``--from`` after
    ``--until``: an error, not a silent no-op).

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    only, start, until : str, optional
        A single stage; the first and last stage of the range.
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
        stage, reason : str
            Stage name; why it runs.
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
        """A progress context for a long loop inside a stage, yielding a task with ``advance(n)``.

        Parameters
        ----------
        description, total : str, int
            What is being done; units of work.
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

    ArtefactError (exit 3) if a chosen stage's input is missing and no chosen stage writes it.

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
        for stage in chosen:
            interrupts.check()  # a Ctrl-C swallowed somewhere still stops the run
            # each stage is checked when its turn comes, after the earlier ones ran: those
            # are up to date then, so only the stale stages before the range propagate
            # (what status() would say now, without re-reading every artefact each time)
            st = stage_status(manifest, stage, changed, ignore_code)
            forced = _forced(force, stage)
            if st.state == UP_TO_DATE and not forced:
                _figures_if_missing(manifest, stage, figure_formats)
                r = StageRun(stage, "skipped", "up to date", artefact=str(st.artefact))
                reporter.stage_done(r)
                runs.append(r)
                continue
            reason = "forced" if forced and st.state == UP_TO_DATE else st.reason
            reporter.stage_start(stage, reason)
            runs.append(
                _run_stage(manifest, stage, reason, strict, options, reporter, figure_formats)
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
        if stage_status(manifest, stage, changed, ignore_code).state != UP_TO_DATE:
            changed.add(manifest.writes(stage))
    return changed


def upstream(manifest: Manifest, chosen: list[str]) -> list[str]:
    """Artefacts the chosen stages need but do not write, and all those depend on, in stage order.

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    chosen : list of str
        Stages that will run.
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
    """Copy the :func:`upstream` artefacts of ``chosen`` from another output folder; the
    artefacts copied (one already here and identical is left alone).

    Each comes byte for byte (its digest, and so the up-to-date check of its readers, unchanged)
    with its summary and figures.  ArtefactError if one is missing or corrupt in ``folder``, or
    here already with other bytes.

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest (its output folder receives the copies).
    chosen : list of str
        Stages that will run.
    folder : pathlib.Path
        The output folder to take them from.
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


def _forced(force: bool | set[str], stage: str) -> bool:
    return force is True or (isinstance(force, set) and stage in force)


def _plan(
    manifest: Manifest, chosen: list[str], force: bool | set[str], ignore_code: bool = False
) -> list[StageRun]:
    plan = []
    for st in status(manifest, ignore_code=ignore_code):
        if st.stage not in chosen:
            continue
        forced = _forced(force, st.stage)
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
) -> StageRun:
    """Read the stage's inputs, run it, write what it made; record how it went."""
    st = STAGES[stage]
    cfg = manifest.stages[stage]
    out_path = manifest.artefact_path(manifest.writes(stage))
    inputs = {
        manifest.producer(a): artefacts.read(manifest.artefact_path(a), manifest.producer(a))
        for a in cfg.reads
    }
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
        output = st.execute(cfg, ctx)  # its HydroWarnings in results['warnings']
        if st.records:  # a real bench's result is never overwritten
            artefacts.keep_real_bench_artefact(out_path, str(output.results.get("target")))
        if ctx.operating_point is not None:  # which operating point it ran at, and why
            for key, value in ctx.operating_point.as_results().items():
                output.results.setdefault(key, value)
        provenance = {
            "params": stage_params(manifest, stage),
            "seed": manifest.seed,
            "inputs": input_digests(manifest, stage),
            "code": stage_code(stage),
        }
        _write(manifest, st, output, provenance, figure_formats)
    except KeyboardInterrupt:
        _record(manifest, stage, wall, time.perf_counter() - started, "interrupted")
        raise Interrupted(f"{stage}: interrupted; earlier artefacts are intact") from None
    except HydroError:
        _record(manifest, stage, wall, time.perf_counter() - started, "failed")
        raise
    seconds = time.perf_counter() - started
    _record(manifest, stage, wall, seconds, "ran")
    result = StageRun(stage, "ran", reason, seconds, output.results, str(out_path))
    reporter.stage_done(result)
    failed = output.results.get("checks_failed") or []
    if strict and failed:
        raise StageError(f"{stage}: design check(s) failed under --strict: {', '.join(failed)}")
    return result


def _write(
    manifest: Manifest,
    st: Stage,
    output: StageOutput,
    provenance: dict[str, Any],
    formats: tuple[str, ...],
) -> None:
    """Summary, figures, then the artefact: a kill anywhere leaves no artefact without them.

    The figures are drawn only when the artefact's bytes change (a forced rerun that makes
    the same artefact keeps the figures drawn from it, unless some are missing).  When they
    change, the old artefact goes first: a kill while the new summary and figures are written
    must not leave it beside them (it would look up to date if the manifest went back).
    """
    path = manifest.artefact_path(manifest.writes(st.name))
    before = artefacts.digest(path) if path.is_file() else None
    written = artefacts.PendingArtefact(path, st.name, output, provenance)
    try:
        changed = before != artefacts.digest(written.tmp)
        if changed and not st.records:  # a bench's (perhaps real) result stays until replaced
            artefacts.remove(path)
        artefacts.write_text(path.with_suffix(".md"), st.summary(written.artefact))
        if changed or not _figures_complete(manifest, st.name, formats):
            _write_figures(manifest, st, written.artefact, formats)
        interrupts.check()
    except BaseException as exc:
        written.discard(exc)
        raise
    written.commit()


def figure_dir(manifest: Manifest, stage: str) -> Path:
    """Folder of a stage's figures: ``<output>/figures/<stage>``.

    Parameters
    ----------
    manifest : hydrocli.manifest.Manifest
        The loaded manifest.
    stage : str
        Stage name.
    """
    return manifest.output_dir / "figures" / stage


#: Figure formats ``--figure-format`` accepts (PNG is always written).
FIGURE_FORMATS = ("png", "svg", "pdf")


def wanted_formats(stage: str, names: Any, formats: tuple[str, ...] = ()) -> dict[str, tuple]:
    """Figure name -> the formats it is written in, PNG first.

    Parameters
    ----------
    stage : str
        Stage name (its zoomable figures get an SVG too: the report embeds it).
    names : iterable of str
        Its figures' names.
    formats : tuple of str, optional
        Formats asked for besides PNG (``--figure-format``).
    """
    zoomable = ZOOMABLE.get(stage, ())
    return {
        name: tuple(dict.fromkeys(("png", *formats, *(("svg",) if name in zoomable else ()))))
        for name in names
    }


def _write_figures(
    manifest: Manifest, st: Stage, art: artefacts.Artefact, formats: tuple[str, ...] = ()
) -> None:
    """Draw the stage's figures from its artefact and write each in its formats."""
    figs = st.figures(art)
    for name, fmts in wanted_formats(st.name, figs, formats).items():
        for fmt in fmts:
            data = figure_files.figure_bytes(figs[name], fmt, salt=name)
            artefacts.write_bytes(figure_dir(manifest, st.name) / f"{name}.{fmt}", data)


def _figures_complete(manifest: Manifest, stage: str, formats: tuple[str, ...] = ()) -> bool:
    """Whether the stage's figure folder has figures in PNG and in each of ``formats``."""
    folder = figure_dir(manifest, stage)
    return folder.is_dir() and all(any(folder.glob(f"*.{f}")) for f in ("png", *formats))


def _figures_if_missing(manifest: Manifest, stage: str, formats: tuple[str, ...] = ()) -> None:
    """An up-to-date stage whose figures are gone (deleted, or a copied artefact), or lack a
    format asked for now (``--figure-format``), gets them again; else nothing is touched."""
    if not _figures_complete(manifest, stage, formats):
        art = artefacts.read(manifest.artefact_path(manifest.writes(stage)), stage)
        _write_figures(manifest, STAGES[stage], art, formats)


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
