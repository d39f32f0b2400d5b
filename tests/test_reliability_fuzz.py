"""Property-based fuzzing of ``validate``: any mutation of the paper manifest (types, units,
magnitudes, structure) is accepted (exit 0) or refused in one line (exit 2), quickly, never a
traceback or an internal error."""

from __future__ import annotations

import copy
import math
import tempfile
from pathlib import Path
from typing import Any

import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from typer.testing import CliRunner

from hydrocli import manifest
from hydrocli.cli import app
from tests.conftest import load_builtin

PAPER = load_builtin("paper")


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
