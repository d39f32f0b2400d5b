"""The package's import graph has no upward arrows.

Layers, lowest first.  A module may import any module of a lower layer, and a sibling of its
own layer only if that sibling is listed before it; it never imports upwards.

1. ``hydrocli`` (the package root: ``__version__`` only), ``errors`` (the error and warning
   classes and every exit code), ``interrupts`` (signal handling), ``units``, ``paper``,
   ``sourcecode`` (digest of the package's own source, read without importing it): no
   dependencies inside hydrocli beyond each other.
   ``paper`` holds the paper's numbers and is read by ``report/`` only.
2. ``manifest_yaml`` (a bounded, safe YAML read keeping each key's line; errors in one line),
   ``manifest_checks`` (the cross-checks: artefacts table, reads/writes, sizes), ``manifest``
   (the YAML schemas and :func:`~hydrocli.manifest.load`), then ``outputs`` (what stages receive and
   return: ``Dataset``, ``StageOutput``, ``StageContext``, the progress ``Task``, and the small
   protocols of injected things: ``Executor``, ``Target``, ``RecordingSink``), ``rows`` (what a
   stage shows in the report: its key-result rows and tables, and how values read).
3. ``plant`` (physics on plain dataclasses: never a pydantic model), ``signals``.
4. ``control`` (controllers, closed loops, controller settings <-> datasets).
5. ``ident``, ``doe``, ``daq`` (identification, designed experiments, the bench link).
6. ``stages``: pure functions ``run(params, ctx) -> StageOutput``; no file or port I/O.
7. ``artefacts`` (all file I/O), ``executors`` (where batches run), ``sources`` (builds what
   the runner injects into a stage: the bench target, the recording sink, imported
   recordings).
8. ``dag``, ``staleness`` (whether each stage is up to date; imports no stage), ``runner``,
   ``compare``, ``export``, ``runs`` (key results across folders), ``firmware`` (the reference
   DAQ firmware's export).
9. ``report`` (reads artefacts and the paper module).
10. ``docgen`` (generated docs: runs the pipeline), ``console`` (what a run prints on stderr),
    ``cli``, ``__main__``.

Every import counts: module level or inside a function, absolute or relative, and
``importlib.import_module`` / ``find_spec`` of a literal ``hydrocli...`` name.  A module whose
top-level name is not listed here fails the test too: place a new module deliberately.
docs/architecture.md draws the same picture.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

import hydrocli

PACKAGE = Path(hydrocli.__file__).parent

LAYERS: tuple[tuple[str, ...], ...] = (
    ("hydrocli", "errors", "interrupts", "units", "paper", "sourcecode"),
    ("manifest_yaml", "manifest_checks", "manifest", "outputs", "rows"),
    ("plant", "signals"),
    ("control",),
    ("ident", "doe", "daq"),
    ("stages",),
    ("artefacts", "executors", "sources"),
    ("dag", "staleness", "runner", "compare", "export", "runs", "firmware"),
    ("report",),
    ("docgen", "console", "cli", "__main__"),
)
#: top-level unit -> (layer number, position in the listed order)
RANK = {name: (i + 1, j) for i, layer in enumerate(LAYERS) for j, name in enumerate(layer)}
#: units only these may import (the paper's numbers are the report's business)
ONLY_FROM = {"paper": {"report", "paper"}}
#: imports a unit never makes, though they point downwards: physics takes plain dataclasses
NEVER = {"plant": {"manifest", "pydantic"}}
DYNAMIC = {"import_module", "find_spec", "__import__"}


def module_name(path: Path, package: Path = PACKAGE) -> str:
    rel = path.relative_to(package.parent).with_suffix("")
    parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
    return ".".join(parts)


def unit(module: str) -> str:
    """``hydrocli.plant.nonlinear`` -> ``plant``; ``hydrocli`` -> ``hydrocli``."""
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else parts[0]


def is_package(path: Path) -> bool:
    return path.name == "__init__.py"


def resolve(path: Path, node: ast.ImportFrom, package: Path) -> str:
    """The absolute module a (possibly relative) ``from ... import`` names."""
    if not node.level:
        return node.module or ""
    base = module_name(path, package).split(".")
    if not is_package(path):
        base = base[:-1]
    base = base[: len(base) - (node.level - 1)]
    return ".".join([*base, *([node.module] if node.module else [])])


def _exists(module: str, package: Path) -> bool:
    rel = Path(*module.split(".")[1:])
    return (package / rel).with_suffix(".py").is_file() or (package / rel / "__init__.py").is_file()


def _literal_prefix(arg: ast.expr) -> str | None:
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value
    if isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant):
        text = str(arg.values[0].value)
        return text.rsplit(".", 1)[0] if "." in text else text
    return None


def imports(
    path: Path, package: Path = PACKAGE, third_party: bool = False
) -> list[tuple[int, str]]:
    """``(line, absolute module)`` of every hydrocli import in ``path`` (or every other one)."""
    found: list[tuple[int, str]] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = resolve(path, node, package)
            for a in node.names:
                sub = f"{base}.{a.name}"
                found.append((node.lineno, sub if _exists(sub, package) else base))
        elif isinstance(node, ast.Call) and node.args:
            f = node.func
            name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
            target = _literal_prefix(node.args[0]) if name in DYNAMIC else None
            if target:
                found.append((node.lineno, target))
    ours = [(line, m) for line, m in found if m == "hydrocli" or m.startswith("hydrocli.")]
    return [x for x in found if x not in ours] if third_party else ours


def violations(package: Path = PACKAGE) -> list[str]:
    """One line per import against the layer order: ``file:line: what imports what``."""
    out: list[str] = []
    for path in sorted(package.rglob("*.py")):
        here = unit(module_name(path, package))
        where = path.relative_to(package.parent)
        if here not in RANK:
            out.append(f"{where}: top-level unit {here!r} is in no layer (add it to LAYERS)")
            continue
        for line, target in imports(path, package):
            there = unit(target)
            if there == here:
                continue
            if there not in RANK:
                out.append(f"{where}:{line}: imports {target}, whose unit {there!r} is in no layer")
            elif RANK[there] > RANK[here]:
                out.append(
                    f"{where}:{line}: {here} (layer {RANK[here][0]}) imports {target} "
                    f"({there}, layer {RANK[there][0]}{_sibling(here, there)})"
                )
            elif there in ONLY_FROM and here not in ONLY_FROM[there]:
                out.append(f"{where}:{line}: {here} imports {target}; only report/ may")
            elif there in NEVER.get(here, ()):
                out.append(f"{where}:{line}: {here} imports {target}; {here} never may")
        for line, target in imports(path, package, third_party=True):
            if target.split(".")[0] in NEVER.get(here, ()):
                out.append(f"{where}:{line}: {here} imports {target}; {here} never may")
    return out


def _sibling(here: str, there: str) -> str:
    return ", listed after it in the same layer" if RANK[here][0] == RANK[there][0] else ""


def test_no_import_goes_up_a_layer():
    found = violations()
    assert not found, "imports against the layer order:\n" + "\n".join(found)


def test_every_unit_in_the_package_has_a_layer():
    units = {unit(module_name(p)) for p in PACKAGE.rglob("*.py")}
    assert units <= set(RANK), sorted(units - set(RANK))


def test_the_checker_sees_function_level_relative_and_dynamic_imports(tmp_path):
    pkg = tmp_path / "hydrocli"
    (pkg / "plant").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "stages.py").write_text("")
    for name in ("manifest", "signals", "paper"):
        (pkg / f"{name}.py").write_text("")
    (pkg / "plant" / "__init__.py").write_text("")
    (pkg / "plant" / "x.py").write_text(
        "import importlib\n"
        "def f():\n"
        "    from .. import stages\n"
        "    import hydrocli.cli\n"
        "    importlib.import_module(f'hydrocli.runner.{f}')\n"
        "    from ..manifest import Bench\n"
        "from hydrocli import signals, paper\n"
        "import pydantic\n"
    )
    got = violations(pkg)
    assert "hydrocli/plant/x.py:3: plant (layer 3) imports hydrocli.stages (stages, layer 6)" in got
    assert "hydrocli/plant/x.py:4: plant (layer 3) imports hydrocli.cli (cli, layer 10)" in got
    assert any(v.startswith("hydrocli/plant/x.py:5:") and "hydrocli.runner" in v for v in got)
    sibling = "x.py:7: plant (layer 3) imports hydrocli.signals (signals, layer 3, listed after"
    assert any(sibling in v for v in got), got
    assert "hydrocli/plant/x.py:7: plant imports hydrocli.paper; only report/ may" in got
    assert "hydrocli/plant/x.py:6: plant imports hydrocli.manifest; plant never may" in got
    assert "hydrocli/plant/x.py:8: plant imports pydantic; plant never may" in got
    assert len(got) == 7, got


def test_manifest_validates_stage_sections_against_the_registry_it_is_handed(tmp_path):
    """manifest.py knows no stage: the registry (hydrocli.stages by default) is handed in."""
    from hydrocli import manifest
    from hydrocli.errors import ManifestError
    from hydrocli.manifest import StageConfig

    class Polish(StageConfig):
        grit: int = 120

    class Registry:
        NAMES = ("polish",)

        @staticmethod
        def params_class(name: str) -> type[StageConfig]:
            return Polish

        @staticmethod
        def required_inputs(name: str) -> tuple[str, ...]:
            return ()

    path = tmp_path / "m.yaml"
    path.write_text("experiment: x\nartefacts: {polish: p.h5}\nstages:\n  polish: {grit: 400}\n")
    m = manifest.load(path, stages=Registry())
    assert m.stages["polish"] == Polish(grit=400)
    with pytest.raises(ManifestError, match=r"stages.polish \(line 4\): unknown stage"):
        manifest.load(path)  # the default registry: hydrocli.stages has no 'polish'
    path.write_text("experiment: x\nartefacts: {polish: p.h5}\nstages:\n  polish: {mesh: 1}\n")
    with pytest.raises(ManifestError, match=r"polish.mesh \(line 4\): unknown key \(allowed: "):
        manifest.load(path, stages=Registry())
