"""Hostile or absurd manifests: every one is exit 2 with one line, quickly, at validation."""

from __future__ import annotations

import pytest
import yaml

from tests.conftest import load_builtin


def _check(cli, *args: str, match: str | None = None) -> None:
    res = cli("validate", *args)
    assert res.exit_code == 2, (res.exit_code, res.output)
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.output, res.stderr
    assert match is None or match in lines[0], lines[0]


def _text_with(key_path: tuple[str, ...], value, *more: tuple[tuple[str, ...], object]) -> str:
    data = load_builtin("quick")
    data["output"] = "out"
    for path, v in ((key_path, value), *more):
        node = data
        for k in path[:-1]:
            node = node.setdefault(k, {})
        node[path[-1]] = v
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
    (("stages", "datagen", "sample_time"), "1 ps", "samples"),
    (("stages", "datagen", "excitation", "n_steps"), 10**9, "excitation.n_steps"),
    (("stages", "pressure_sweep", "fit_points"), 10**9, "pressure_sweep.fit_points"),
    (("stages", "tune", "optimiser", "popsize"), 10**9, "256 MiB"),
    (("stages", "tune", "robustness"), {"draws": 10**9}, "robustness.draws"),
    (("stages", "orthogonal", "permutations"), 10**12, "orthogonal.permutations"),
    (("stages", "bench", "flush_every"), 10**9, "bench.flush_every"),
    (("seed",), 2**64, "seed"),
    (("artefacts", "pressure_sweep"), "./sizing.h5", "same file as artefact 'sizing'"),
    (("artefacts", "pressure_sweep"), "sub/../sizing.h5", "same file"),
    (("artefacts", "tune"), "bench.recording.h5", "reserved for bench recordings"),
]


@pytest.mark.parametrize(("key", "value", "match"), BAD_VALUES, ids=lambda x: str(x)[:30])
def test_absurd_values_are_rejected_at_validation(cli, write_manifest, key, value, match):
    _check(cli, str(write_manifest(text=_text_with(key, value))), match=match)


#: Counts each within the budget whose product is an array beyond it: (edits, key, what).
BAD_PRODUCTS = [
    (
        [(("stages", "tune", "duration"), "900 s"), (("stages", "tune", "scenarios"), None)],
        "tune.scenarios",
        "scenarios x samples",
    ),
    (
        [(("stages", "tune", "duration"), "100 s"), (("stages", "tune", "robustness"), {})],
        "tune.robustness.draws",
        "draws x samples",
    ),
    (
        [(("stages", "pressure_sweep", "duration"), "5000 s")],
        "pressure_sweep.forces",
        "pressures x forces x samples",
    ),
]


@pytest.mark.parametrize(("edits", "key", "what"), BAD_PRODUCTS, ids=lambda x: str(x)[:40])
def test_products_of_counts_beyond_the_array_budget_are_rejected(
    cli, write_manifest, edits, key, what
):
    """The memory rule: the largest array a stage allocates fits in 256 MiB of float64."""
    edits = [(k, [{"name": f"s{i}"} for i in range(40)] if v is None else v) for k, v in edits]
    text = _text_with(*edits[0], *edits[1:])
    _check(cli, str(write_manifest(text=text)), match=key)
    assert what in cli("validate", str(write_manifest(text=text))).stderr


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
