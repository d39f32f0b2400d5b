"""hydrocli dag: the stage graph as text, DOT, Mermaid and JSON."""

from __future__ import annotations

import graphlib
import json
import re

import pytest
from conftest import load_builtin

from hydrocli import dag, manifest
from hydrocli.errors import InputError


@pytest.fixture
def graph(write_manifest, monkeypatch):
    """sizing, pressure-sweep and orthogonal; orthogonal reads both (sizing marked required)."""
    data = load_builtin("quick")
    keep = ("sizing", "pressure_sweep", "orthogonal")
    # every stage's parameters have defaults; only the graph matters here (nothing runs)
    data["stages"] = {k: {} for k in keep}
    data["artefacts"] = {k: f"{k}.h5" for k in keep}
    data["artefacts"]["pressure_sweep"] = "sweep/pressure sweep.h5"
    data["stages"]["orthogonal"]["reads"] = ["sizing", "pressure_sweep"]
    m = manifest.load(write_manifest(data))
    monkeypatch.setattr(dag, "_requires", lambda s: ("sizing",) if s == "orthogonal" else ())
    return dag.build(m)


def test_graph_edges_follow_reads_and_writes(graph):
    assert graph.stages == ["sizing", "pressure_sweep", "orthogonal"]
    assert [(e.producer, e.artefact, e.consumer, e.required) for e in graph.edges] == [
        ("sizing", "sizing", "orthogonal", True),
        ("pressure_sweep", "pressure_sweep", "orthogonal", False),
    ]
    assert dag._leaves(graph) == ["orthogonal"]


def test_text(graph):
    text = dag.render(graph, "text").splitlines()
    assert text[0] == "experiment quick: 3 stage(s)"
    assert text[2].split()[:2] == ["1.", "sizing"]
    assert "reads: sizing, pressure_sweep?" in text[4]
    assert "  sizing --[sizing]--> orthogonal" in text
    assert "  pressure-sweep --[pressure_sweep?]--> orthogonal" in text


def _dot_edges(dot: str) -> list[tuple[str, str, str]]:
    return re.findall(r'^\s*"([^"]+)" -> "([^"]+)"(?: \[(.*)\])?;$', dot, flags=re.M)


def test_dot_is_a_well_formed_digraph(graph):
    dot = dag.render(graph, "dot")
    assert dot.startswith('digraph "quick" {') and dot.endswith("}")
    assert dot.count("{") == dot.count("}")
    edges = _dot_edges(dot)
    graph_in: dict[str, set[str]] = {}
    for a, b, _ in edges:
        graph_in.setdefault(b, set()).add(a)
    list(graphlib.TopologicalSorter(graph_in).static_order())  # raises CycleError on a cycle
    assert ("sizing", "orthogonal", 'label="sizing.h5"') in edges
    dashed = 'label="sweep/pressure sweep.h5", style=dashed'
    assert ("pressure_sweep", "orthogonal", dashed) in edges
    assert ("orthogonal", "artefact:orthogonal", "") in edges
    assert '"artefact:orthogonal" [shape=note, label="orthogonal.h5"];' in dot
    # stages are drawn under their CLI names
    assert '"pressure_sweep" [label="pressure-sweep"];' in dot


def test_mermaid_flowchart(graph):
    lines = dag.render(graph, "mermaid").splitlines()
    assert lines[0] == "flowchart LR"
    assert '  s_sizing -->|"sizing.h5"| s_orthogonal' in lines
    assert '  s_pressure_sweep -.->|"sweep/pressure sweep.h5"| s_orthogonal' in lines
    assert '  a_orthogonal[/"orthogonal.h5"/]' in lines
    ids = set()
    for line in lines[1:]:
        ids.update(re.findall(r"\b([sa]_\w+)\b", line))
    assert ids == {"s_sizing", "s_pressure_sweep", "s_orthogonal", "a_orthogonal"}


def test_json(graph):
    data = json.loads(dag.render(graph, "json"))
    assert [s["stage"] for s in data["stages"]] == graph.stages
    assert data["stages"][2]["reads"] == ["sizing", "pressure_sweep"]
    assert len(data["edges"]) == 2


def test_unknown_format(graph):
    with pytest.raises(InputError):
        dag.render(graph, "svg")


def test_cli(cli):
    res = cli("dag", "quick", "--format", "dot")
    assert res.exit_code == 0 and res.output.startswith('digraph "quick"')
    assert cli("dag", "quick").output.startswith("experiment quick:")
    assert cli("dag", "quick", "-f", "mermaid").output.startswith("flowchart LR")
    assert cli("dag", "quick", "--format", "png").exit_code == 2
