"""Manifest loading and validation, through the real CLI where it matters."""

from __future__ import annotations

import copy

import pytest

from hydrocli import manifest, manifest_yaml
from hydrocli.errors import ManifestError
from tests.conftest import load_builtin


def test_paper_manifest_loads_with_si_values():
    m = manifest.load("paper")
    assert m.builtin
    assert m.experiment == "paper"
    assert m.bench.cylinder.bore == pytest.approx(0.063)
    assert m.bench.valve.rated_flow == pytest.approx(20 / 60000)
    assert m.bench.pump.motor_speed == pytest.approx(1440 * 2 * 3.141592653589793 / 60)
    assert m.bench.pump.displacement * 2 * 3.141592653589793 == pytest.approx(18e-6)
    assert "sizing" in m.stages


def test_builtin_output_is_under_cwd(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert manifest.load(None).output_dir == tmp_path / "results" / "paper"


def test_output_is_relative_to_the_manifest(write_manifest):
    p = write_manifest()
    assert manifest.load(p).output_dir == p.parent / "out"


def _set(data: dict, path: str, value):
    keys = path.split(".")
    d = data
    for k in keys[:-1]:
        d = d.setdefault(k, {})
    d[keys[-1]] = value
    return data


def _del(data: dict, path: str):
    keys = path.split(".")
    d = data
    for k in keys[:-1]:
        d = d[k]
    del d[keys[-1]]
    return data


BAD = {
    "unknown top-level key": (lambda d: _set(d, "colour", "red"), "colour"),
    "unknown bench key": (
        lambda d: _set(d, "bench.cylinder.bores", "63 mm"),
        "bench.cylinder.bores",
    ),
    "unknown stage key": (
        lambda d: _set(d, "stages.sizing.requirements.max_lod", "10 kN"),
        "stages.sizing.requirements.max_lod",
    ),
    "wrong unit": (lambda d: _set(d, "bench.cylinder.bore", "63 MPa"), "bench.cylinder.bore"),
    "unparseable quantity": (
        lambda d: _set(d, "bench.fluid.bulk_modulus", "lots"),
        "bench.fluid.bulk_modulus",
    ),
    "negative bore": (lambda d: _set(d, "bench.cylinder.bore", "-63 mm"), "bench.cylinder.bore"),
    "zero mass": (lambda d: _set(d, "bench.load.mass", 0), "bench.load.mass"),
    "rod >= bore": (lambda d: _set(d, "bench.cylinder.rod", "70 mm"), "bench.cylinder"),
    "negative max load": (
        lambda d: _set(d, "stages.sizing.requirements.max_load", "-10 kN"),
        "stages.sizing.requirements.max_load",
    ),
    "wrong type": (lambda d: _set(d, "seed", "abc"), "seed"),
    "negative seed": (lambda d: _set(d, "seed", -1), "seed"),
    "bad experiment name": (lambda d: _set(d, "experiment", "../x"), "experiment"),
    "unknown stage": (lambda d: _set(d, "stages.polish", {}), "stages.polish"),
    "missing artefact": (lambda d: _del(d, "artefacts.sizing"), "stages.sizing.writes"),
    "read of unknown artefact": (
        lambda d: _set(d, "stages.sizing.reads", ["nope"]),
        "stages.sizing.reads.0",
    ),
    "read of own output": (
        lambda d: _set(d, "stages.sizing.reads", ["sizing"]),
        "stages.sizing.reads.0",
    ),
    "absolute artefact path": (
        lambda d: _set(d, "artefacts.sizing", "/tmp/x.h5"),
        "artefacts.sizing",
    ),
    "escaping artefact path": (
        lambda d: _set(d, "artefacts.sizing", "../x.h5"),
        "artefacts.sizing",
    ),
    "not .h5": (lambda d: _set(d, "artefacts.sizing", "x.csv"), "artefacts.sizing"),
    "missing experiment": (lambda d: _del(d, "experiment"), "experiment"),
    "efficiency > 1": (
        lambda d: _set(d, "stages.sizing.requirements.volumetric_efficiency", 1.5),
        "stages.sizing.requirements.volumetric_efficiency",
    ),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_manifest_exit_2_one_line_naming_key(case, cli, write_manifest):
    mutate, key = BAD[case]
    path = write_manifest(mutate(copy.deepcopy(load_builtin())))
    result = cli("validate", str(path))
    assert result.exit_code == 2, result.output
    err = result.stderr.strip()
    assert len(err.splitlines()) == 1, err
    assert str(path) in err and key in err, err
    assert "Traceback" not in result.output


@pytest.mark.parametrize(
    "text, needle",
    [
        ("experiment: x\nstages: [\n", "YAML syntax error"),
        ("- just\n- a list\n", "mapping at the top level"),
        ("experiment: x\nseed: 1\nseed: 2\n", "duplicate key"),
        ("experiment: x\nbench: !!python/object/apply:os.system ['echo hi']\n", "YAML"),
    ],
)
def test_bad_yaml_is_a_one_line_error(text, needle, cli, write_manifest):
    path = write_manifest(text=text)
    result = cli("validate", str(path))
    assert result.exit_code == 2
    assert needle in result.stderr and len(result.stderr.strip().splitlines()) == 1


def test_unknown_key_names_its_line(write_manifest):
    data = load_builtin()
    data["bench"]["load"]["masss"] = 3
    path = write_manifest(data)
    with pytest.raises(ManifestError, match=r"bench\.load\.masss \(line \d+\): unknown key"):
        manifest.load(path)


def test_missing_file_is_exit_2(cli, tmp_path):
    result = cli("validate", str(tmp_path / "nope.yaml"))
    assert result.exit_code == 2 and "no such manifest file" in result.stderr


def test_schema_command_prints_json_schema(cli):
    import json

    result = cli("schema")
    schema = json.loads(result.stdout)
    assert "bench" in schema["properties"]
    assert "sizing" in schema["properties"]["stages"]["properties"]


def test_units_convert_to_si():
    from hydrocli.units import to_si

    assert to_si("20 L/min", "m^3/s") == pytest.approx(20 / 60000)
    assert to_si("6 MPa", "Pa") == 6e6
    assert to_si(3, "Pa") == 3.0
    with pytest.raises(ValueError, match="wrong unit"):
        to_si("6 mm", "Pa")


#: YAML that exercises the parser: anchors, flow and block styles, scalars of every kind, and
#: documents libyaml or PyYAML refuse (each says why in PyYAML's words, whichever parsed).
YAML_CASES = [
    "experiment: x\nbench: &b {load: {mass: 3 kg}}\nother: *b\n",
    "experiment: 'q''uoted'\ndescription: |\n  block\n   kept\nseed: 0x1F\n",
    "experiment: x\ndescription: >-\n  folded\n  text\nlist: [1, 2.5, .inf, ~, yes, 1e3]\n",
    "experiment: x  # comment\n? complex\n: key\nstamp: 2024-02-01\n",
    "experiment: x\nstages:\n  - a\n  -\n    - b\n",
    "%YAML 1.1\n---\nexperiment: x\n...\n",
    "%YAML 1.2\n---\nexperiment: x\n",
    "experiment: x\n---\nexperiment: y\n",
    "experiment: x\n  bad: : :\n",
    "experiment: [x\n",
    "experiment: x\n\tseed: 1\n",
    "experiment: x\nseed: 1\nseed: 2\n",
    "a: &a [*a]\n",
    "experiment: *nothing\n",
    "experiment: " + "[" * 100_000,
    "experiment: x\x07\n",
    "experiment: x\x85seed: 1\n",
    "experiment: caf\u00e9\nseed: 1\n",
    "",
    "# only a comment\n",
]


def _outcome(fn):
    try:
        return "ok", fn()
    except ManifestError as exc:
        return "error", str(exc)


@pytest.mark.parametrize("text", YAML_CASES + [manifest.builtin_path(n).read_text() for n in
                                               sorted(manifest.BUILTIN)])  # fmt: skip
def test_a_manifest_reads_as_pyyaml_reads_it(text, tmp_path):
    """libyaml parses plain ASCII (~8x faster): the data, every key's line and every error
    message are PyYAML's own, and a deep nesting is an error, not a crash."""
    path = tmp_path / "m.yaml"
    pyyaml = _outcome(lambda: manifest_yaml.parse(path, text, __import__("yaml").SafeLoader))
    assert _outcome(lambda: manifest_yaml.load_yaml(path, text)) == pyyaml


def test_the_shipped_manifests_are_parsed_by_libyaml(tmp_path):
    fast = manifest_yaml.FAST_LOADER
    if fast is None:
        pytest.skip("PyYAML built without libyaml")
    for name in sorted(manifest.BUILTIN):
        text = manifest.builtin_path(name).read_text()
        assert manifest_yaml.PLAIN_TEXT.fullmatch(text), name
        assert manifest_yaml.parse(tmp_path, text, fast)[1]  # no error: nothing read twice


def test_an_unprintable_character_is_a_one_line_error_naming_its_line(cli, write_manifest):
    path = write_manifest(text="experiment: x\nseed: 1\x07\n")
    result = cli("validate", str(path))
    assert result.exit_code == 2, result.output
    assert result.stderr.strip() == (
        f"hydrocli: error: {path}: line 2: YAML syntax error: unacceptable character #x0007: "
        "special characters are not allowed"
    )


def _presets():
    """Every default of a section's key that ``manifest.defaults`` made (a section or a tuple
    of them), and the tune stage's default scenarios at a few durations."""
    from pydantic import BaseModel

    from hydrocli.stages import NAMES, params
    from hydrocli.stages.tune.params import default_scenarios

    for s in NAMES:
        params.params_class(s)

    def walk(cls):
        for sub in cls.__subclasses__():
            yield sub
            yield from walk(sub)

    for cls in walk(manifest.Strict):
        for name, f in cls.model_fields.items():
            items = f.default if isinstance(f.default, tuple | list) else [f.default]
            for x in items:
                if isinstance(x, BaseModel):
                    yield f"{cls.__name__}.{name}", x
    for duration in (1e-3, 0.7, 1.0, 3.3, 1e5):
        for x in default_scenarios(duration):
            yield f"default_scenarios({duration})", x


def test_each_default_section_is_what_validating_its_keys_gives():
    """``manifest.defaults`` makes the defaults without validating them: each equals the
    section validated from its keys, with the same keys set."""
    presets = list(_presets())
    assert len(presets) > 40
    for where, x in presets:
        again = type(x).model_validate({k: getattr(x, k) for k in x.model_fields_set})
        assert again == x and again.model_fields_set == x.model_fields_set, where
        assert repr(again) == repr(x), where
