"""One start-up boundary: the CLI imports typer, the manifest schemas and each stage's
``params.py`` at its top; a command that needs the heavy layers imports them in its body,
marked ``# start-up boundary``.  So ``--help`` and ``validate`` load none of the simulation
and plotting libraries.  Import graphs, not timings (benchmarks/startup.py measures those).
"""

from __future__ import annotations

import ast
import importlib.util
import json
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

import hydrocli
from hydrocli import stages

PACKAGE = Path(hydrocli.__file__).parent
#: What the stages simulate, plot and store with: never loaded to print help or check a manifest.
STACK = ("scipy.signal", "control", "numba", "matplotlib", "h5py")
BOUNDARY = "# start-up boundary:"


def loaded_after(*argv: str, also: tuple[str, ...] = ()) -> list[str]:
    """The :data:`STACK` modules (and ``also``) a fresh interpreter holds after
    ``hydrocli ARGV`` (run by :func:`hydrocli.cli.main`, as the installed command runs it)."""
    probe = (
        "import json, sys\n"
        "from hydrocli import cli\n"
        f"sys.argv = ['hydrocli', *{list(argv)!r}]\n"
        "try:\n    cli.main()\nexcept SystemExit as e:\n    code = e.code\n"
        "print(json.dumps([code, sorted(sys.modules)]), file=sys.stderr)"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    code, modules = json.loads(out.stderr.strip().splitlines()[-1])
    assert code == 0, out.stderr
    return [m for m in (*STACK, *also) if m in modules]


def test_help_loads_no_simulation_or_plotting_library_and_no_schema():
    """``--help`` reads the stages' names and docstrings: not even the manifest schemas."""
    schemas = ("hydrocli.manifest", "pydantic", "pint")
    assert loaded_after("--help", also=schemas) == []
    assert loaded_after("status", "--help") == []


@pytest.mark.parametrize("name", ["paper", "quick"])
def test_validate_loads_no_simulation_or_plotting_library(name):
    assert loaded_after("validate", name) == []


def test_status_loads_no_stage_computation(quick_run, tmp_path):
    """``status`` reads the artefacts (h5py) and imports no stage: no simulation library, no
    plotting, and not the table readers and writers (pandas, scipy.io): an imported recording
    is hashed, never parsed."""
    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    loaded = loaded_after("status", "quick", "-o", str(out), "-q", also=("pandas", "scipy.io"))
    assert loaded == ["h5py"], loaded


def _function_imports(path: Path) -> list[tuple[int, str]]:
    """``(line, the comment above it)`` of every import inside a function of ``path`` (a
    group of imports shares one comment, which may run over several lines)."""
    lines = path.read_text(encoding="utf-8").splitlines()
    found = set()
    for fn in ast.walk(ast.parse("\n".join(lines))):
        if isinstance(fn, ast.FunctionDef | ast.AsyncFunctionDef):
            for node in ast.walk(fn):
                if isinstance(node, ast.Import | ast.ImportFrom):
                    found.add(node.lineno)
    out = []
    for n in sorted(found):
        above = n - 2
        while above >= 0 and lines[above].lstrip().startswith(("from ", "import ")):
            above -= 1
        comment: list[str] = []
        while above >= 0 and lines[above].lstrip().startswith("#"):
            comment.insert(0, lines[above].strip())
            above -= 1
        out.append((n, " ".join(comment)))
    return out


#: the command line's modules: the ``cli`` package and ``__main__``
CLI_MODULES = [*sorted(f"cli/{p.name}" for p in (PACKAGE / "cli").glob("*.py")), "__main__.py"]


@pytest.mark.parametrize("module", CLI_MODULES)
def test_each_import_inside_a_command_is_a_marked_start_up_boundary(module):
    imports = _function_imports(PACKAGE / module)
    unmarked = [n for n, above in imports if not above.startswith(BOUNDARY)]
    assert not unmarked, f"{module}: unmarked function-local imports at lines {unmarked}"
    text = (PACKAGE / module).read_text(encoding="utf-8")
    assert "TYPE_CHECKING" not in text and "import_module" not in text


def test_the_cli_imports_the_light_layers_at_its_top():
    """typer, errors and the stages' names at the top; no other hydrocli module (the
    manifest schemas load when a command reads a manifest)."""
    allowed = ("hydrocli.errors.", "hydrocli.stages", "hydrocli.interrupts",
               "hydrocli.__version__", "hydrocli.cli.")  # fmt: skip
    every = set()
    for path in sorted((PACKAGE / "cli").glob("*.py")):
        top = set()
        for node in ast.parse(path.read_text(encoding="utf-8")).body:
            if isinstance(node, ast.ImportFrom) and node.module:
                top |= {f"{node.module}.{a.name}" for a in node.names}
            elif isinstance(node, ast.Import):
                top |= {a.name for a in node.names}
        ours = {m for m in top if m.startswith("hydrocli")}
        assert not [m for m in ours if not m.startswith(allowed)], (path.name, ours)
        every |= top
    assert "hydrocli.stages" in every
    assert "typer" in every


def test_help_lists_each_command_with_its_whole_summary(cli):
    res = cli("--help")
    assert res.exit_code == 0
    text = " ".join(res.stdout.split())
    for name in ("status", "run-all", "sizing", "bench"):
        assert f"{name} " in text
    assert "Run every stage of the manifest in order, skipping those already up to date." in text
    commands = res.stdout.split("Commands:", 1)[1].splitlines()
    assert not [line for line in commands if line.rstrip().endswith("...")]  # none cut short


def test_importing_the_schemas_builds_none_of_them():
    """Every section's schema is built when it is first used (``defer_build``), not when its
    module is imported: a default instance is made by ``manifest.defaults``, unvalidated."""
    probe = (
        "from hydrocli import manifest, stages\n"
        "from hydrocli.stages import params\n"
        "for s in stages.NAMES: params.params_class(s)\n"
        "def walk(c):\n    for k in c.__subclasses__():\n        yield k\n"
        "        yield from walk(k)\n"
        "print(sorted(c.__name__ for c in walk(manifest.Strict) if c.__pydantic_complete__))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


def test_stage_summaries_are_the_module_docstrings_first_lines():
    """A stage command's one-line help is its package docstring's first line."""
    for name in stages.NAMES:
        origin = importlib.util.find_spec(f"hydrocli.stages.{name}").origin
        doc = ast.get_docstring(ast.parse(open(origin, encoding="utf-8").read()))
        first = re.sub(r"^(Stage\s+)?``[a-z_]+``\s*:\s*", "", doc.strip().splitlines()[0])
        assert stages.summary(name) == first[:1].upper() + first[1:]
