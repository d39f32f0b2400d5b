"""A CLI that starts at once: the stage parameter schemas, ``--help`` and ``validate`` load
no numerical library (not even numpy); ``status`` and a no-op ``run-all`` open (h5py) only the
artefacts that changed since they were last verified, and load nothing of the
simulation/plotting stack.  Import graphs, not timings (benchmarks/pipeline_speed.py measures
those)."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from hydrocli import units

#: What the stages compute and plot with.
STACK = ("matplotlib", "numba", "control", "scipy.linalg", "scipy.signal", "scipy.optimize",
         "scipy.stats", "scipy.integrate")  # fmt: skip
HEAVY = (*STACK, "scipy", "pint", "pyDOE3", "h5py", "dask")


def loaded_after(code: str, also: tuple[str, ...] = ()) -> list[str]:
    """The heavy (sub)packages (and ``also``) a fresh interpreter holds after running
    ``code``."""
    probe = f"{code}\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, check=True
    ).stdout
    modules = set(json.loads(out.splitlines()[-1]))
    return [m for m in (*HEAVY, "numpy", *also) if m in modules]


def test_stage_schemas_and_the_cli_import_without_the_numerical_stack():
    loaded = loaded_after(
        "import hydrocli.cli\nfrom hydrocli import stages\n"
        "for s in stages.NAMES: stages.params_class(s).model_json_schema()"
    )
    assert loaded == [], loaded


def test_help_loads_no_numerical_library_no_schema_and_no_rich():
    """Click's plain help formatter: rich (and markdown-it, pygments) load only for a
    progress bar; the manifest's schemas (pydantic, yaml) only when a manifest is read."""
    loaded = loaded_after(
        "import sys\nfrom hydrocli.cli import app\nsys.argv = ['hydrocli', '--help']\n"
        "try:\n    app()\nexcept SystemExit:\n    pass",
        also=("rich", "markdown_it", "pygments", "pydantic", "yaml", "hydrocli.manifest"),
    )
    assert loaded == [], loaded


def test_help_lists_each_command_with_its_whole_summary(cli):
    res = cli("--help")
    assert res.exit_code == 0
    text = " ".join(res.stdout.split())
    for name in ("status", "run-all", "sizing", "bench"):
        assert f"{name} " in text
    assert "Run every stage of the manifest in order, skipping those already up to date." in text
    commands = res.stdout.split("Commands:", 1)[1].splitlines()
    assert not [line for line in commands if line.rstrip().endswith("...")]  # none cut short


@pytest.mark.parametrize("name", ["paper", "quick"])
def test_validate_loads_no_simulation_or_plotting_library(name):
    """Not even numpy, scipy or pint: common units come from a table of pint's own factors,
    the orthogonal design is fitted from a static table of the arrays' column levels, and
    the stage modules import numpy inside the functions that compute; the bench's watchdog
    is checked against the wire's limits (daq.limits) without the protocol's codec."""
    loaded = loaded_after(
        "import sys\nfrom hydrocli.cli import app\n"
        f"sys.argv = ['hydrocli', 'validate', '{name}']\n"
        "try:\n    app()\nexcept SystemExit as e:\n    assert not e.code, e.code",
        also=("hydrocli.daq.protocol", "hydrocli.daq.framing", "hydrocli.daq.messages"),
    )
    assert loaded == [], loaded


def test_importing_the_schemas_builds_none_of_them():
    """Every section's schema is built when it is first used (``defer_build``), not when its
    module is imported: a default instance is made by ``manifest.defaults``, unvalidated."""
    probe = (
        "from hydrocli import manifest, stages\n"
        "for s in stages.NAMES: stages.params_class(s)\n"
        "def walk(c):\n    for k in c.__subclasses__():\n        yield k\n"
        "        yield from walk(k)\n"
        "print(sorted(c.__name__ for c in walk(manifest.Strict) if c.__pydantic_complete__))"
    )
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[]"


@pytest.mark.parametrize("command", ["status", "run-all"])
def test_up_to_date_check_loads_no_simulation_or_plotting_library(quick_run, tmp_path, command):
    """``status`` and a no-op ``run-all`` read the artefacts (h5py) and nothing heavier."""
    out = tmp_path / "out"
    shutil.copytree(quick_run.out, out)
    loaded = loaded_after(
        "import sys\nfrom hydrocli.cli import app\n"
        f"sys.argv = ['hydrocli', '{command}', 'quick', '-o', {str(out)!r}, '-q']\n"
        "try:\n    app()\nexcept SystemExit as e:\n    assert not e.code, e.code"
    )
    assert "h5py" in loaded  # it did read the artefacts
    assert not set(loaded) & {*STACK, "scipy", "pint", "pyDOE3", "dask"}, loaded


def test_units_of_the_shipped_manifests_read_without_pint():
    """Every quantity in the shipped experiments reads from the prefix/factor tables."""
    loaded = loaded_after(
        "from hydrocli import manifest, stages\n"
        "for name in ('paper', 'quick', 'small', 'large', 'low-pressure', 'slow-valve',"
        " 'soft-load', 'stiff-load'):\n    manifest.load(name)"
    )
    assert "pint" not in loaded and "scipy" not in loaded, loaded


@pytest.mark.parametrize(("text", "unit"), sorted(units._FACTORS))
def test_the_factor_table_gives_pint_s_numbers(text, unit):
    ureg = units.registry()
    numbers = np.concatenate(
        [np.round(np.random.default_rng(5).uniform(0, 1e4, 300), 3), [0.1, 0.3, 18, 20, 1440]]
    )
    for x in numbers:
        ref = float(ureg.Quantity(float(x), ureg.parse_units(text)).to(unit).magnitude)
        assert units.to_si(f"{float(x)!r} {text}", unit) == ref, (x, text)


@pytest.mark.parametrize("unit", ["Pa", "m", "N", "s", "V", "A", "W", "Hz"])
@pytest.mark.parametrize("prefix", ["", "k", "M", "G", "m", "u", "µ", "n"])
def test_si_prefixes_read_without_pint_give_pint_s_numbers(unit, prefix):
    ureg = units.registry()
    text = prefix + unit
    numbers = np.concatenate(
        [np.round(np.random.default_rng(3).uniform(0, 1e4, 300), 3), [0.1, 0.3, 63, 2155, 6.4]]
    )
    for x in numbers:
        got = units.to_si(f"{float(x)!r} {text}", unit)
        ref = float(ureg.Quantity(float(x), ureg.parse_units(text)).to(unit).magnitude)
        assert got == ref, (x, text)


def test_a_table_unit_with_a_prefix_letter_reads_without_pint(monkeypatch):
    """A centimetre looks like a prefixed metre ("c" is no entry of the prefix table): the
    factor table reads it, pint is not asked."""

    def no_pint():
        raise AssertionError("pint asked")

    monkeypatch.setattr(units, "registry", no_pint)
    assert units.to_si("63 cm", "m") == 63 * units._FACTORS[("cm", "m")]
    assert units.to_si("6 MPa", "Pa") == 6e6


def test_other_units_still_go_through_pint():
    assert units.to_si("20 L/min", "m^3/s") == pytest.approx(20e-3 / 60)
    assert units.to_si("1440 rpm", "rad/s") == pytest.approx(1440 * 2 * np.pi / 60)
    assert units.to_si("63 cm", "m") == pytest.approx(0.63)
    assert units.to_si("159 kg", "kg") == 159.0 and units.to_si("2 g", "kg") == 0.002
    with pytest.raises(ValueError, match="wrong unit"):
        units.to_si("6 MN", "Pa")
    with pytest.raises(ValueError, match="unknown unit"):
        units.to_si("5 mkg", "kg")  # as pint: no prefix on a prefixed unit


def test_stage_summaries_are_the_module_docstrings_first_lines():
    """The CLI reads each stage's one-line summary without parsing (or importing) the module."""
    import ast
    import importlib.util
    import re

    from hydrocli import stages

    for name in stages.NAMES:
        origin = importlib.util.find_spec(f"hydrocli.stages.{name}").origin
        doc = ast.get_docstring(ast.parse(open(origin, encoding="utf-8").read()))
        first = re.sub(r"^(Stage\s+)?``[a-z_]+``\s*:\s*", "", doc.strip().splitlines()[0])
        assert stages.summary(name) == first[:1].upper() + first[1:]


def _command_names() -> list[str]:
    from hydrocli import cli

    return [cli._command_name(c) for c in cli.app.registered_commands]


@pytest.mark.parametrize("name", _command_names())
def test_a_command_behaves_the_same_in_the_app_built_for_it_alone(name):
    """``hydrocli NAME ...`` builds only that command's parameters: its help, usage errors and
    exit codes are those of the whole app."""
    from typer.testing import CliRunner

    from hydrocli import cli

    alone = cli._app_for([name])
    assert [cli._command_name(c) for c in alone.registered_commands] == [name]
    for args in ([name, "--help"], [name, "--no-such-option"], [name, "a", "b", "c", "d"]):
        want = CliRunner().invoke(cli.app, args, prog_name="hydrocli")
        got = CliRunner().invoke(alone, args, prog_name="hydrocli")
        assert (got.exit_code, got.output) == (want.exit_code, want.output), args


@pytest.mark.parametrize("args", [[], ["--help"], ["--version"], ["no-such-command"], ["-q"]])
def test_without_a_command_name_it_is_the_whole_app(args):
    from hydrocli import cli

    assert cli._app_for(args) is cli.app
