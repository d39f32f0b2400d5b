"""Hostile or absurd manifests: every one is exit 2 with one line, quickly, at validation."""

from __future__ import annotations

import time

import pytest
import yaml

from tests.conftest import load_builtin


def _check(cli, *args: str, match: str | None = None) -> None:
    started = time.monotonic()
    res = cli("validate", *args)
    elapsed = time.monotonic() - started
    assert res.exit_code == 2, (res.exit_code, res.output)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.output, res.stderr
    assert match is None or match in lines[0], lines[0]
    assert elapsed < 5, elapsed


def _text_with(key_path: tuple[str, ...], value) -> str:
    data = load_builtin("quick")
    data["output"] = "out"
    node = data
    for k in key_path[:-1]:
        node = node[k]
    node[key_path[-1]] = value
    return yaml.safe_dump(data, sort_keys=False)


BAD_VALUES = [
    (("bench", "cylinder", "bore"), "9**9**9 mm", "number and a unit"),
    (("bench", "cylinder", "bore"), "2**100000 mm", "number and a unit"),
    (("bench", "cylinder", "bore"), "inf mm", "number and a unit"),
    (("bench", "cylinder", "bore"), "1e400 mm", "finite"),
    (("bench", "cylinder", "bore"), float("inf"), "finite"),
    (("bench", "cylinder", "bore"), "12 parsecs", "<= 100"),
    (("bench", "fluid", "bulk_modulus"), 1e300, "<= 1e+10"),
    (("controller", "kp"), float("inf"), "finite"),
    (("controller", "ki"), float("nan"), "finite"),
    (("stages", "datagen", "duration"), "1e9 s", "<= 1e+06"),
    (("stages", "datagen", "duration"), "1e5 s", "samples"),
    (("stages", "datagen", "sample_time"), "1 ps", "samples"),
    (("seed",), 2**64, "seed"),
    (("artefacts", "pressure_sweep"), "./sizing.h5", "same file as artefact 'sizing'"),
    (("artefacts", "pressure_sweep"), "sub/../sizing.h5", "same file"),
    (("artefacts", "tune"), "bench.recording.h5", "reserved for bench recordings"),
]


@pytest.mark.parametrize(("key", "value", "match"), BAD_VALUES, ids=lambda x: str(x)[:30])
def test_absurd_values_are_rejected_at_validation(cli, write_manifest, key, value, match):
    _check(cli, str(write_manifest(text=_text_with(key, value))), match=match)


def test_alias_bomb_is_bounded(cli, write_manifest):
    levels = ["a0: &a0 [x, x, x, x, x, x, x, x, x]"]
    for i in range(1, 10):
        levels.append(f"a{i}: &a{i} [{', '.join([f'*a{i - 1}'] * 9)}]")
    text = "experiment: bomb\n" + "\n".join(levels) + "\n"
    _check(cli, str(write_manifest(text=text)), match="aliases")


def test_recursive_alias(cli, write_manifest):
    _check(cli, str(write_manifest(text="experiment: x\ndescription: &a [*a]\n")), match="itself")


def test_deep_nesting(cli, write_manifest):
    text = "experiment: x\ndescription: " + "[" * 3000 + "]" * 3000 + "\n"
    _check(cli, str(write_manifest(text=text)), match="nested deeper")


def test_dev_zero_is_bounded(cli):
    _check(cli, "/dev/zero", match="KiB")


def test_a_huge_file_is_refused(cli, write_manifest):
    text = "experiment: x\ndescription: '" + "y" * (2 << 20) + "'\n"
    _check(cli, str(write_manifest(text=text)), match="KiB")


def test_plausible_values_still_validate(cli, write_manifest):
    text = _text_with(("bench", "cylinder", "bore"), "2.5 in")
    res = cli("validate", str(write_manifest(text=text)))
    assert res.exit_code == 0, res.output


def test_unknown_stage_key_lists_that_stages_keys(cli, write_manifest):
    data = load_builtin("quick")
    data["output"] = "out"
    data["stages"]["tune"]["polish"] = 1
    res = cli("validate", str(write_manifest(data)))
    assert res.exit_code == 2 and "scenarios" in res.stderr and "requirements" not in res.stderr


def test_control_characters_in_a_key_stay_on_one_line(cli, write_manifest):
    text = 'experiment: x\n"bad\\nkey\\u001b[31m": 1\n'
    res = cli("validate", str(write_manifest(text=text)))
    assert res.exit_code == 2 and len(res.stderr.strip().splitlines()) == 1
    assert "\x1b" not in res.stderr
