"""The error hierarchy: Python base classes, exit codes named in one place, stage ranges."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import pytest
from conftest import load_builtin

from hydrocli import cli as cli_module
from hydrocli import errors, manifest, runner
from hydrocli.errors import (
    EXIT_CODES,
    ArtefactError,
    DAQError,
    EnvironmentFailure,
    HydroError,
    InputError,
    LockError,
    ManifestError,
)
from hydrocli.executors import ExecutorError


def test_user_value_errors_are_value_errors():
    for exc in (ManifestError("m.yaml", "seed", "expected an integer"), InputError("bad")):
        assert isinstance(exc, ValueError) and isinstance(exc, HydroError)
        with pytest.raises(ValueError, match="bad|seed"):
            raise exc


def test_os_refusals_are_os_errors_and_content_faults_are_not():
    for cls in (LockError, EnvironmentFailure):
        exc = cls("out: held by pid 1")
        assert isinstance(exc, OSError) and str(exc) == "out: held by pid 1"
        assert exc.errno is None  # not an errno of ours: the message says it all
    for cls in (ArtefactError, DAQError):
        assert not issubclass(cls, OSError), cls  # a corrupt file or a tripped interlock


def _error_classes() -> list[type[HydroError]]:
    found = {ExecutorError}
    for _, obj in inspect.getmembers(errors, inspect.isclass):
        if issubclass(obj, HydroError):
            found.add(obj)
    return sorted(found, key=lambda c: c.__name__)


def test_every_exit_code_is_named_in_errors():
    codes = [v for k, v in vars(errors).items() if k.startswith("EXIT_") and isinstance(v, int)]
    assert sorted(codes) == sorted(EXIT_CODES) and len(set(codes)) == len(codes)
    for cls in _error_classes():
        assert cls.exit_code in EXIT_CODES, cls
    assert ManifestError.exit_code == InputError.exit_code == errors.EXIT_USAGE == 2
    assert errors.Interrupted.exit_code == errors.EXIT_INTERRUPTED == 130


def test_cli_writes_no_literal_exit_code():
    paths = sorted(Path(inspect.getfile(cli_module)).parent.glob("*.py"))
    assert len(paths) > 1  # the package's modules, not its __init__ alone
    literal = []
    for path in paths:
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and node.args:
                name = ast.unparse(node.func)
                if name.endswith(("Exit", "exit", "SystemExit")) and isinstance(
                    node.args[0], ast.Constant
                ):
                    literal.append(f"cli/{path.name}:{node.lineno}: {ast.unparse(node)}")
    assert not literal, literal


# --------------------------------------------------------------------------- stage ranges
@pytest.fixture
def two(write_manifest):
    return write_manifest(load_builtin(only=("sizing", "pressure_sweep")))


@pytest.mark.parametrize("opt", ["--from", "--until"])
def test_unknown_from_or_until_is_exit_2_listing_the_stages(cli, two, opt):
    res = cli("run-all", str(two), opt, "tune")
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert "\n" not in line and f"{opt} 'tune' is not a stage of this manifest" in line
    assert line.endswith("(stages: sizing, pressure-sweep)")
    assert not (two.parent / "out").exists()  # nothing ran, nothing locked


def test_reversed_range_is_an_error_not_a_silent_no_op(cli, two):
    res = cli("run-all", str(two), "--from", "pressure-sweep", "--until", "sizing")
    assert res.exit_code == 2, res.output
    line = res.stderr.strip()
    assert "\n" not in line and "--from 'pressure-sweep' comes after --until 'sizing'" in line
    assert "no stage to run (order: sizing, pressure-sweep)" in line
    assert not (two.parent / "out").exists()


def test_a_range_of_one_stage_and_open_ranges(two):
    m = manifest.load(two)
    assert runner.select(m, start="sizing", until="sizing") == ["sizing"]
    assert runner.select(m, start="pressure_sweep") == ["pressure_sweep"]
    assert runner.select(m, until="sizing") == ["sizing"]
    assert runner.select(m) == ["sizing", "pressure_sweep"]
    with pytest.raises(InputError, match="comes after"):
        runner.select(m, start="pressure_sweep", until="sizing")


def test_a_stage_command_for_a_stage_the_manifest_lacks_is_exit_2(cli, write_manifest):
    res = cli("tune", str(write_manifest()))  # the default test manifest has sizing only
    assert res.exit_code == 2 and "stage 'tune' is not a stage of this manifest" in res.stderr
