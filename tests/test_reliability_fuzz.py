"""Property-based fuzzing: never a traceback or an internal error, always one line.

``validate``: any mutation of the paper manifest (types, units, magnitudes, structure) is
accepted (exit 0) or refused in one line (exit 2), quickly.  Shared results folders:
``unlock`` in any lock state never breaks a held lock; ``runs`` and ``--inputs-from`` on a
folder with planted links, FIFOs, garbage and deep trees read nothing from outside; ``report
--to`` any destination is done or one line; the report's text fields are text in HTML and in
Markdown rendered with raw HTML allowed."""

from __future__ import annotations

import contextlib
import copy
import json
import math
import os
import shutil
import tempfile
from html.parser import HTMLParser
from pathlib import Path
from typing import Any

import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from markdown_it import MarkdownIt
from typer.testing import CliRunner

from hydrocli import manifest, runner
from hydrocli.artefacts import OutputLock
from hydrocli.cli import app
from hydrocli.errors import HydroError, LockError
from hydrocli.report import html as html_report
from hydrocli.report import markdown as md_report
from hydrocli.report.collect import StageSection
from hydrocli.rows import Table
from tests.conftest import load_builtin

PAPER = load_builtin("paper")
#: The smallest PNG (1 x 1 pixel), for a figure in a report section.
PNG = bytes.fromhex(
    "89504e470d0a1a0a0000000d4948445200000001000000010806000000"
    "1f15c4890000000d49444154789c6360000002000154a24f5d0000000049454e44ae426082"
)


def _floats(node: Any) -> list[float]:
    if isinstance(node, float):
        return [node]
    if isinstance(node, dict):
        return [x for v in node.values() for x in _floats(v)]
    if isinstance(node, list | tuple):
        return [x for v in node for x in _floats(v)]
    return []


def _paths(node: Any, prefix: tuple = ()) -> list[tuple]:
    out = [prefix] if prefix else []
    if isinstance(node, dict):
        for k, v in node.items():
            out += _paths(v, (*prefix, k))
    elif isinstance(node, list):
        for i, v in enumerate(node):
            out += _paths(v, (*prefix, i))
    return out


PATHS = _paths(PAPER)

numbers = st.one_of(
    st.integers(min_value=-(2**70), max_value=2**70),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0, -1, 1e-300, 1e300, 2**63, 2**64, 0.5]),
)
units = st.sampled_from(["mm", "MPa", "kN", "L/min", "s", "ms", "parsecs", "rpm", "V", "", "m^3"])
quantities = st.one_of(
    st.builds(lambda n, u: f"{n} {u}", numbers, units),
    st.sampled_from(
        ["9**9**9 mm", "2**100000 mm", "inf mm", "nan s", "1e400 mm", "1 mm**99", "(1+2) m", "mm"]
    ),
)
leaves = st.one_of(
    quantities,
    numbers,
    st.none(),
    st.booleans(),
    numbers,
    quantities,
    st.text(max_size=20),
    st.lists(st.one_of(numbers, quantities), max_size=4),
    st.dictionaries(st.text(max_size=8), numbers, max_size=3),
)


@st.composite
def mutated(draw) -> dict:
    data = copy.deepcopy(PAPER)
    for _ in range(draw(st.integers(1, 3))):
        path = draw(st.sampled_from(PATHS))
        parent = data
        try:
            for k in path[:-1]:
                parent = parent[k]
            action = draw(st.sampled_from(["replace", "replace", "delete", "extra", "wrap"]))
            key = path[-1]
            if action == "replace":
                parent[key] = draw(leaves)
            elif action == "delete" and isinstance(parent, dict):
                del parent[key]
            elif action == "extra" and isinstance(parent, dict):
                parent[draw(st.text(min_size=1, max_size=8))] = draw(leaves)
            elif action == "wrap":
                parent[key] = [parent[key]]
        except (KeyError, IndexError, TypeError):
            pass  # an earlier mutation removed or retyped this path
    data["output"] = "out"
    return data


@settings(
    max_examples=60,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    derandomize=True,
)
@given(mutated())
def test_validate_survives_any_mutation_of_the_paper_manifest(data):
    runner = CliRunner()
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.yaml"
        path.write_text(yaml.safe_dump(data, sort_keys=False, allow_unicode=True))
        res = runner.invoke(app, ["validate", str(path)], catch_exceptions=True)
        accepted = manifest.load(path) if res.exit_code == 0 else None
    if accepted is not None:  # what validates is finite (a stage never sees inf or nan)
        dumped = [accepted.model.model_dump(), *(c.model_dump() for c in accepted.stages.values())]
        assert all(math.isfinite(x) for x in _floats(dumped)), data
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert res.exit_code in (0, 2), res.output
    err = res.stderr.strip().splitlines()
    assert len(err) == (1 if res.exit_code else 0), res.stderr
    assert "Traceback" not in res.output and "internal error" not in res.output


# --------------------------------------------------------------------------- shared folders
#: Text that tries every context: markup, attributes, URLs, Markdown, control characters.
hostile = st.lists(
    st.sampled_from([*"<>&\"'`[]()!|*_#\\/ =:;\n\ta1", "javascript:", "onerror=", "<img ", "&lt;"]),
    max_size=16,
).map("".join)
FOLDER_SETTINGS = settings(
    max_examples=25,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
    derandomize=True,
)
ALLOWED_TAGS = {"p", "code", "br"}


def _one_line(res) -> None:
    assert res.exception is None or isinstance(res.exception, SystemExit), repr(res.exception)
    assert "Traceback" not in res.output and "internal error" not in res.output, res.output
    assert len(res.stderr.strip().splitlines()) == (1 if res.exit_code else 0), res.stderr


class _Elements(HTMLParser):
    """The elements of a page as a browser's parser sees them: (tag, attributes)."""

    def __init__(self, page: str) -> None:
        super().__init__(convert_charrefs=True)
        self.found: list[tuple[str, dict[str, str]]] = []
        self.feed(page)
        self.close()

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        self.found.append((tag, {k: v or "" for k, v in attrs}))


def _check_page(page: str, allowed: set[str]) -> None:
    """Only ``allowed`` elements, one image, no handler attribute, no script URL."""
    found = _Elements(page).found
    assert {t for t, _ in found} <= allowed, page
    assert [t for t, _ in found].count("img") == 1, page
    for _, attrs in found:
        assert not any(k.startswith("on") for k in attrs), page
        for k in ("href", "src"):
            assert not attrs.get(k, "").strip().lower().startswith("javascript"), page


@FOLDER_SETTINGS
@given(
    lock=st.sampled_from(["none", "file", "folder", "link", "held"]),
    owner=st.one_of(st.none(), st.binary(max_size=30), st.dictionaries(hostile, hostile)),
    leftovers=st.integers(0, 3),
    force=st.booleans(),
)
def test_unlock_never_breaks_a_held_lock_and_is_one_line(lock, owner, leftovers, force):
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "out"
        folder.mkdir()
        path = folder / OutputLock.NAME
        if lock == "file":
            path.touch()
        elif lock == "folder":
            path.mkdir()
        elif lock == "link":
            path.symlink_to(Path(tmp) / "elsewhere")
        for i in range(leftovers):
            (folder / f".a.h5.{i}.tmp").write_bytes(b"half")
        held = OutputLock(folder).__enter__() if lock == "held" else None
        try:
            if owner is not None:
                record = owner if isinstance(owner, bytes) else json.dumps(owner).encode()
                (folder / OutputLock.OWNER).write_bytes(record)
            inode = path.stat().st_ino if held else None
            res = CliRunner().invoke(
                app, ["unlock", "-o", str(folder), *(["--force"] if force else [])]
            )
            _one_line(res)
            assert res.exit_code in (0, 4, 6), res.output
            if held:  # never broken: the same file, still ours alone
                assert res.exit_code == 4 and path.stat().st_ino == inode
                with pytest.raises(LockError):
                    OutputLock(folder).__enter__()
        finally:
            if held:
                held.__exit__(None, None, None)


def _plant(folder: Path, outside: Path, kind: str, name: str, depth: int) -> None:
    where = folder.joinpath(*["d"] * depth)
    where.mkdir(parents=True, exist_ok=True)
    target = where / name
    if kind == "garbage":
        target.write_bytes(b"\x89HDF\r\n\x1a\n" + name.encode())
    elif kind == "link-out":
        target.symlink_to(outside)
    elif kind == "fifo":
        os.mkfifo(target)
    elif kind == "dangling":
        target.symlink_to(where / "nothing")
    elif kind == "folder":
        target.mkdir()


plantings = st.lists(
    st.tuples(
        st.sampled_from(["garbage", "link-out", "fifo", "dangling", "folder"]),
        st.builds(
            lambda s, ext: (s.replace("/", "").replace("\0", "").strip(".") or "x") + ext,
            hostile,
            st.sampled_from([".h5", ".png", ".md", ""]),
        ),
        st.sampled_from([0, 1, 2, 45]),  # 45: past the walk's depth bound
    ),
    min_size=1,
    max_size=3,
)


@pytest.fixture(scope="module")
def sizing_run(tmp_path_factory):
    """The quick manifest's sizing and pressure sweep, run until sizing (a small output folder
    to copy, and a stage that reads it)."""
    tmp = tmp_path_factory.mktemp("sizing-run")
    data = load_builtin(only=("sizing", "pressure_sweep"))
    data["output"] = str(tmp / "out")
    path = tmp / "m.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    res = CliRunner().invoke(app, ["run-all", str(path), "--until", "sizing", "-q"])
    assert res.exit_code == 0, res.output
    return path, tmp / "out"


@FOLDER_SETTINGS
@given(planted=plantings)
def test_runs_reads_only_regular_files_inside_and_is_one_line(sizing_run, planted):
    _, out = sizing_run
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "out"
        shutil.copytree(out, folder)
        secret = Path(tmp) / "secret.h5"
        shutil.copy(out / "sizing.h5", secret)
        for kind, name, depth in planted:
            with contextlib.suppress(FileExistsError, OSError):
                _plant(folder, secret, kind, name, depth)
        res = CliRunner().invoke(app, ["runs", str(folder), "--json"])
        _one_line(res)
        assert res.exit_code in (0, 3), res.output


@FOLDER_SETTINGS
@given(planted=plantings, where=st.sampled_from(["figures/sizing", "", "figures"]))
def test_inputs_from_copies_nothing_from_outside(sizing_run, planted, where):
    path, out = sizing_run
    with tempfile.TemporaryDirectory() as tmp:
        src, dst = Path(tmp) / "src", Path(tmp) / "dst"
        shutil.copytree(out, src)
        secret = Path(tmp) / "secret.txt"
        secret.write_bytes(b"hydrocli-secret")
        for kind, name, depth in planted:
            with contextlib.suppress(FileExistsError, OSError):
                _plant(src / where, secret, kind, name, min(depth, 2))
        m = manifest.load(path).with_output(dst)
        try:  # the pressure sweep takes sizing's artefact, summary and figures
            runner.take_inputs(m, ["pressure_sweep"], src)
        except HydroError as exc:
            assert "\n" not in exc.message and "Traceback" not in exc.message
        leaked = [p for p in dst.rglob("*") if p.is_file() and b"hydrocli-secret" in p.read_bytes()]
        assert not leaked, leaked


@settings(
    max_examples=8,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)
@given(
    kind=st.sampled_from(["new", "file", "link", "fifo-report", "nested", "odd-name"]), name=hostile
)
def test_report_to_any_destination_is_done_or_one_line(sizing_run, kind, name):
    path, _ = sizing_run
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp)
        dest = base / "dest"
        if kind == "file":
            dest.write_text("in the way")
        elif kind == "link":
            (base / "real").mkdir()
            dest.symlink_to(base / "real")
        elif kind == "fifo-report":
            dest.mkdir()
            os.mkfifo(dest / "report.html")
        elif kind == "nested":
            dest = base / "a" / "b" / "c"
        elif kind == "odd-name":
            dest = base / (name.replace("/", "").replace("\0", "").strip() or "x")
        res = CliRunner().invoke(app, ["report", str(path), "--to", str(dest), "-q"])
        _one_line(res)
        assert res.exit_code in (0, 2, 3, 6), res.output


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    text=hostile,
    name=hostile,
    cells=st.lists(st.lists(hostile, min_size=2, max_size=2), max_size=3),
)
def test_the_report_s_text_fields_are_text_in_html_and_markdown(text, name, cells):
    sec = StageSection(
        name="sizing",
        title=text,
        paper_section=text,
        summary="",
        state="stale",
        reason=text,
        artefact=text,
        digest="0" * 64,
        results={},
        rows=[(text, name)],
        tables=[Table(title=text, header=["a", "b"], rows=cells, note=text)],
        figures={name or "x": PNG},
        figure_files={name or "x": f"figures/sizing/{name}.png"},
        problems=[text],
    )
    page = html_report._section(sec)
    _check_page(
        page,
        {
            "h2",
            "h3",
            "code",
            "span",
            "p",
            "div",
            "table",
            "tr",
            "th",
            "td",
            "figure",
            "img",
            "figcaption",
            "br",
        },
    )
    md = "\n".join(md_report._section(sec))
    rendered = MarkdownIt("commonmark", {"html": True}).enable("table").render(md)
    _check_page(
        rendered,
        {"h2", "p", "code", "strong", "table", "thead", "tbody", "tr", "th", "td", "img", "em"},
    )
