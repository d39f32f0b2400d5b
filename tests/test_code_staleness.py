"""Code-aware reruns (issue 18): a changed hydrocli source or library version makes a stage
stale, and ``--ignore-code`` opts out."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import hydrocli
from hydrocli import artefacts, manifest, runner, sourcecode, staleness


def _hydrocli(package_root: Path, *args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(package_root)}
    return subprocess.run(
        [sys.executable, "-m", "hydrocli", *args],
        env=env,
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=300,
    )


def test_editing_a_stage_module_makes_status_stale(tmp_path, write_manifest):
    """A temporary copy of the package, edited: status goes stale naming the file."""
    copy = tmp_path / "site"
    shutil.copytree(
        Path(hydrocli.__file__).parent,
        copy / "hydrocli",
        ignore=shutil.ignore_patterns("__pycache__"),
    )
    m = write_manifest()  # the quick manifest, sizing only
    res = _hydrocli(copy, "sizing", str(m), "--quiet", cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    res = _hydrocli(copy, "status", str(m), "--exit-code", cwd=tmp_path)
    assert res.returncode == 0 and "up-to-date" in res.stdout, res.stdout + res.stderr

    # a module the sizing stage does not import: still up to date
    (copy / "hydrocli" / "report" / "html.py").open("a").write("\n# unrelated edit\n")
    res = _hydrocli(copy, "status", str(m), "--exit-code", cwd=tmp_path)
    assert res.returncode == 0, res.stdout

    from hydrocli.stages.sizing import stage as sizing

    rel = Path(sizing.__file__).resolve().relative_to(Path(hydrocli.__file__).resolve().parent)
    stage = copy / "hydrocli" / rel  # stages/sizing.py, or stages/sizing/__init__.py
    stage.write_text(stage.read_text() + "\nEDITED = True\n")
    res = _hydrocli(copy, "status", str(m), "--exit-code", cwd=tmp_path)
    assert res.returncode == 1
    line = next(x for x in res.stdout.splitlines() if x.startswith("sizing"))
    assert "stale" in line and f"code changed: hydrocli source ({rel.as_posix()})" in line

    res = _hydrocli(copy, "status", str(m), "--exit-code", "--ignore-code", cwd=tmp_path)
    assert res.returncode == 0, res.stdout
    res = _hydrocli(copy, "run-all", str(m), "--dry-run", "--ignore-code", cwd=tmp_path)
    assert "skipped" in res.stdout and "would-run" not in res.stdout
    res = _hydrocli(copy, "run-all", str(m), "--dry-run", cwd=tmp_path)
    assert "would-run" in res.stdout and "code changed" in res.stdout


def test_library_version_change_is_named(tmp_path, write_manifest, monkeypatch):
    m = manifest.load(write_manifest()).with_output(tmp_path / "out")
    runner.run(m)
    assert [s.state for s in staleness.status(m)] == [staleness.UP_TO_DATE]
    real = sourcecode.library_versions()
    monkeypatch.setattr(sourcecode, "library_versions", lambda: {**real, "numpy": "0.0.1"})
    (st,) = staleness.status(m)
    assert st.state == staleness.STALE
    assert st.reason == f"code changed: numpy {real['numpy']} -> 0.0.1"
    assert staleness.status(m, ignore_code=True)[0].state == staleness.UP_TO_DATE


def test_code_record_is_in_the_provenance_and_bytes_stay_reproducible(tmp_path, write_manifest):
    path = write_manifest()
    outs = [tmp_path / "a", tmp_path / "deeper" / "b"]
    for out in outs:
        runner.run(manifest.load(path).with_output(out))
    a, b = (artefacts.read(o / "sizing.h5") for o in outs)
    code = a.provenance["code"]
    assert code == staleness.stage_code("sizing")
    assert (
        any(f.startswith("stages/sizing") for f in code["files"]) and "runner.py" in code["files"]
    )
    assert "report/html.py" not in code["files"]
    assert set(code["libraries"]) >= {"numpy", "scipy", "h5py"}
    assert (outs[0] / "sizing.h5").read_bytes() == (outs[1] / "sizing.h5").read_bytes()


def test_artefact_without_a_code_record_is_stale(tmp_path, write_manifest, monkeypatch):
    """An artefact from before code was recorded cannot be trusted to match this code."""
    m = manifest.load(write_manifest()).with_output(tmp_path / "out")
    monkeypatch.setattr(runner, "stage_code", lambda stage: {})
    runner.run(m)
    monkeypatch.undo()
    (st,) = staleness.status(m)
    assert st.state == staleness.STALE and "not recorded" in st.reason


def test_source_digest_follows_imports():
    files = {
        p.relative_to(sourcecode.PACKAGE).as_posix()
        for p in sourcecode.module_files(["hydrocli.stages.sizing.stage"])
    }
    assert {"__init__.py", "stages/__init__.py", "stages/sizing/stage.py"} <= files
    assert not any(f.startswith("report/") for f in files)
    d = sourcecode.source_digest(["hydrocli.stages.sizing.stage"])
    assert d == sourcecode.source_digest(["hydrocli.stages.sizing.stage"])
    assert d != sourcecode.source_digest(["hydrocli.stages.tune.stage"])


def test_a_stage_s_code_is_its_own_closure_not_every_stage_the_runner_registers():
    """The runner imports the registry, which imports every stage: the code record follows
    the runner's imports but not the registry's, so editing tune leaves sizing up to date."""
    files = staleness.stage_code("sizing")["files"]
    assert "runner.py" in files and "stages/sizing/stage.py" in files
    assert "stages/registry.py" not in files
    # its report rows lay out what it wrote: editing them rebuilds the report, reruns nothing
    assert "stages/sizing/report.py" not in files and "rows.py" not in files
    others = [f for f in files if f.startswith(("stages/tune/", "stages/bench/"))]
    # the manifest keys of every stage are part of every stage's start-up (hydrocli.stages)
    assert all(f.endswith(("/params.py", "/__init__.py")) for f in others), others
    assert "stages/tune/stage.py" in staleness.stage_code("tune")["files"]


def _ast_imports(path: Path) -> frozenset[str]:
    """The hydrocli modules ``path`` imports, by parsing it (the reference for the scanner)."""
    import ast

    package = sourcecode._module_of(path).split(".")
    if path.name != "__init__.py":
        package = package[:-1]
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_bytes())):
        if isinstance(node, ast.Import):
            names.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                head = package[: len(package) - node.level + 1]
                base = ".".join([*head, *([base] if base else [])])
            names.add(base)
            names.update(f"{base}.{a.name}" for a in node.names)
    return frozenset(n for n in names if n.startswith("hydrocli"))


def test_the_import_scanner_finds_every_import_ast_finds():
    """The fast (regex) import scanner never misses an import of any package module."""
    files = sourcecode._modules().values()
    assert len(files) > 50
    for f in files:
        missed = _ast_imports(f) - sourcecode._info(f)[1]
        assert not missed, (f, missed)


def test_the_import_scanner_reads_every_statement_form(tmp_path, monkeypatch):
    pkg = tmp_path / "hydrocli" / "stages"
    pkg.mkdir(parents=True)
    src = pkg / "fake.py"
    src.write_text(
        "import hydrocli.a, hydrocli.b as bee  # note\n"
        "from hydrocli.c import (\n    d,  # why\n    e as eee,\n)\n"
        "def f():\n    from . import g\n    from ..h import i; import hydrocli.j\n"
        "if True:\n    from hydrocli.k import l\n"
    )
    monkeypatch.setattr(sourcecode, "PACKAGE", tmp_path / "hydrocli")
    want = _ast_imports(src)
    assert sourcecode._file_info(src, (0,))[1] == want
    assert {"hydrocli.a", "hydrocli.b", "hydrocli.c.e", "hydrocli.stages.g", "hydrocli.h.i"} <= want


def _copy_package(site: Path) -> Path:
    shutil.copytree(Path(hydrocli.__file__).parent, site / "hydrocli",
                    ignore=shutil.ignore_patterns("__pycache__"))  # fmt: skip
    return site / "hydrocli"


def test_a_same_size_edit_or_a_new_module_changes_the_code_record(tmp_path):
    """Each process hashes the files it needs: an edit keeping the file's size, or a new
    module imported, is in the next record (nothing is kept between processes)."""
    package = _copy_package(tmp_path / "site")
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "site")}
    code = (
        "import json\nfrom hydrocli import staleness\n"
        "print(json.dumps(staleness.stage_code('sizing')['files'], sort_keys=True))"
    )

    def files() -> dict:
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                             text=True, cwd=tmp_path)  # fmt: skip
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout)

    first = files()
    units = package / "units.py"  # sizing imports it
    stat = units.stat()
    text = units.read_text()
    units.write_text(text.replace("Units are parsed once", "Units are parsed ONCE"))
    os.utime(units, ns=(stat.st_atime_ns, stat.st_mtime_ns))  # same size, same mtime
    edited = files()
    assert edited["units.py"] != first["units.py"]
    assert {k: v for k, v in edited.items() if k != "units.py"} == {
        k: v for k, v in first.items() if k != "units.py"
    }
    (package / "stages" / "sizing" / "extra.py").write_text("X = 1\n")
    (package / "stages" / "sizing" / "__init__.py").open("a").write(
        "\nfrom hydrocli.stages.sizing import extra  # noqa\n"
    )
    assert "stages/sizing/extra.py" in files()


def test_an_upgraded_library_is_named(tmp_path):
    site, cwd = tmp_path / "site", tmp_path / "cwd"
    (site / "fakelib-1.0.dist-info").mkdir(parents=True)
    (site / "fakelib-1.0.dist-info" / "METADATA").write_text("Name: fakelib\nVersion: 1.0\n")
    cwd.mkdir()
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(site), *sys.path])}
    code = (
        "from hydrocli import sourcecode\nsourcecode.LIBRARIES = ('fakelib', 'numpy')\n"
        "print(sourcecode.library_versions()['fakelib'])"
    )

    def version() -> str:
        out = subprocess.run([sys.executable, "-c", code], env=env,
                             capture_output=True, text=True, cwd=cwd)  # fmt: skip
        assert out.returncode == 0, out.stderr
        return out.stdout.strip()

    assert version() == "1.0"
    new = site / "fakelib-2.0.dist-info"
    (site / "fakelib-1.0.dist-info").rename(new)  # as pip does: the old folder goes
    (new / "METADATA").write_text("Name: fakelib\nVersion: 2.0\n")
    assert version() == "2.0"


def test_status_imports_no_stage_and_no_simulation_library(quick_run, tmp_path):
    """``hydrocli status`` reads artefacts and source files: no stage's code is imported (the
    code record is read from the files) and no simulation or control library."""
    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    probe = (
        "import json, sys\nfrom hydrocli.cli import app\n"
        f"sys.argv = ['hydrocli', 'status', 'quick', '-o', {str(out)!r}, '--exit-code']\n"
        "try:\n    app()\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
        "print(json.dumps(sorted(sys.modules)))"
    )
    res = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         cwd=tmp_path, timeout=300)  # fmt: skip
    assert res.returncode == 0, res.stderr
    loaded = set(json.loads(res.stdout.splitlines()[-1]))
    assert "up-to-date" in res.stdout and "h5py" in loaded  # it did read the artefacts
    stage_code = sorted(m for m in loaded if m.startswith("hydrocli.stages.") and "." in m[16:])
    assert all(m.endswith(".params") for m in stage_code), stage_code
    assert not loaded & {"hydrocli.runner", "hydrocli.stages.registry", "numba", "control",
                         "scipy.signal", "scipy.optimize"}, loaded  # fmt: skip
