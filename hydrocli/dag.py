"""The stage graph of a manifest: stages as nodes, the artefacts they pass on the edges.

``hydrocli dag`` renders it as plain text, Graphviz DOT or Mermaid (which GitHub, GitLab and
most Markdown viewers draw).  The graph comes from the manifest alone (``reads:`` / ``writes:``
and the ``artefacts`` table), so it shows what *this* manifest runs, not every known stage.
An edge is *required* when the reading stage lists the producer in its ``REQUIRES``; other
reads are optional inputs (drawn dashed).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field

from hydrocli.errors import InputError
from hydrocli.manifest import Manifest
from hydrocli.stages import cli_name
from hydrocli.stages import params as registry

__all__ = ["Edge", "Graph", "build", "render", "to_text", "to_dot", "to_mermaid"]

FORMATS = ("text", "dot", "mermaid", "json")


@dataclass(frozen=True)
class Edge:
    """``producer`` writes ``artefact``, which ``consumer`` reads."""

    producer: str
    artefact: str
    consumer: str
    required: bool  # the consumer needs it (else it reads it when present)


@dataclass
class Graph:
    """Stages in execution order, the artefacts table and the edges between stages."""

    experiment: str
    stages: list[str]  # in execution order
    writes: dict[str, str]  # stage -> artefact name
    paths: dict[str, str]  # artefact name -> path relative to the output folder
    edges: list[Edge] = field(default_factory=list)

    def consumers(self, artefact: str) -> list[str]:
        """Stages that read ``artefact``."""
        return [e.consumer for e in self.edges if e.artefact == artefact]

    def as_dict(self) -> dict:
        """JSON-able form: per stage what it writes and reads, and the edges."""
        return {
            "experiment": self.experiment,
            "stages": [
                {
                    "stage": s,
                    "writes": self.writes[s],
                    "path": self.paths[self.writes[s]],
                    "reads": [e.artefact for e in self.edges if e.consumer == s],
                }
                for s in self.stages
            ],
            "edges": [e.__dict__ for e in self.edges],
        }


def build(manifest: Manifest) -> Graph:
    """Build the stage graph of a loaded manifest."""
    order = list(manifest.stages)
    writes = {s: manifest.writes(s) for s in order}
    graph = Graph(manifest.experiment, order, writes, dict(manifest.model.artefacts))
    for consumer in order:
        required = set(_requires(consumer))
        for artefact in manifest.stages[consumer].reads:
            producer = manifest.producer(artefact)
            graph.edges.append(Edge(producer, artefact, consumer, producer in required))
    return graph


def _requires(stage: str) -> tuple[str, ...]:
    try:
        return registry.required_inputs(stage)
    except ImportError:  # a manifest naming a stage this install lacks is caught at load
        return ()


def render(graph: Graph, fmt: str = "text") -> str:
    """Render the graph as ``text``, ``dot``, ``mermaid`` or ``json``."""
    renderers = {
        "text": to_text,
        "dot": to_dot,
        "mermaid": to_mermaid,
        "json": lambda g: json.dumps(g.as_dict(), indent=2, sort_keys=True),
    }
    if fmt not in renderers:
        raise InputError(f"--format {fmt!r}: expected one of {', '.join(FORMATS)}")
    return renderers[fmt](graph)


def to_text(graph: Graph) -> str:
    """One line per stage (what it reads and writes), then one line per edge."""
    width = max([len(cli_name(s)) for s in graph.stages] + [5])
    lines = [f"experiment {graph.experiment}: {len(graph.stages)} stage(s)", ""]
    for i, s in enumerate(graph.stages, 1):
        reads = [e.artefact + ("" if e.required else "?") for e in graph.edges if e.consumer == s]
        art = graph.writes[s]
        lines.append(
            f"{i:2}. {cli_name(s):{width}}  reads: {', '.join(reads) or '-'}"
            f"  writes: {art} ({graph.paths[art]})"
        )
    if graph.edges:
        lines += ["", "edges (? = optional input):"]
        for e in graph.edges:
            lines.append(
                f"  {cli_name(e.producer)} --[{e.artefact}"
                f"{'' if e.required else '?'}]--> {cli_name(e.consumer)}"
            )
    return "\n".join(lines)


def _leaves(graph: Graph) -> list[str]:
    """Stages whose artefact no stage reads: their output is drawn as a file node."""
    return [s for s in graph.stages if not graph.consumers(graph.writes[s])]


def to_dot(graph: Graph) -> str:
    """Graphviz DOT: stages are boxes, edges carry the artefact; final outputs are notes."""
    lines = [
        f"digraph {_quote(graph.experiment)} {{",
        "  rankdir=LR;",
        '  node [shape=box, style=rounded, fontname="Helvetica"];',
        '  edge [fontname="Helvetica", fontsize=10];',
    ]
    for s in graph.stages:
        lines.append(f"  {_quote(s)} [label={_quote(cli_name(s))}];")
    for e in graph.edges:
        style = "" if e.required else ", style=dashed"
        lines.append(
            f"  {_quote(e.producer)} -> {_quote(e.consumer)} "
            f"[label={_quote(graph.paths[e.artefact])}{style}];"
        )
    for s in _leaves(graph):
        node = _quote("artefact:" + graph.writes[s])
        lines.append(f"  {node} [shape=note, label={_quote(graph.paths[graph.writes[s]])}];")
        lines.append(f"  {_quote(s)} -> {node};")
    lines.append("}")
    return "\n".join(lines)


def _quote(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


def to_mermaid(graph: Graph) -> str:
    """Mermaid flowchart (left to right); optional inputs use dotted arrows."""
    lines = ["flowchart LR"]
    for s in graph.stages:
        lines.append(f'  {_mid(s)}["{_mlabel(cli_name(s))}"]')
    for e in graph.edges:
        arrow = "-->" if e.required else "-.->"
        lines.append(
            f'  {_mid(e.producer)} {arrow}|"{_mlabel(graph.paths[e.artefact])}"| {_mid(e.consumer)}'
        )
    for s in _leaves(graph):
        node = _mid(graph.writes[s], "a_")
        lines.append(f'  {node}[/"{_mlabel(graph.paths[graph.writes[s]])}"/]')
        lines.append(f"  {_mid(s)} --> {node}")
    return "\n".join(lines)


def _mid(name: str, prefix: str = "s_") -> str:
    """A Mermaid node id: word characters only, never a bare keyword such as ``end``.

    Stages get ``s_`` and artefact files ``a_``, so the two can never collide.
    """
    return prefix + re.sub(r"\W", "_", name)


def _mlabel(text: str) -> str:
    return text.replace('"', "#quot;")
