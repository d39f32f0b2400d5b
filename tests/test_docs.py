"""Generated docs: docs/manifest.md is in sync with the schema and names every key; the
``hydrocli docs`` command writes idempotently and ``--check`` fails on drift."""

from __future__ import annotations

from pathlib import Path

from hydrocli import docgen as docs
from hydrocli import manifest

ROOT = Path(__file__).resolve().parents[1]


def test_committed_manifest_reference_matches_the_schema():
    committed = (ROOT / "docs" / docs.MANIFEST_DOC).read_text(encoding="utf-8")
    assert committed == docs.manifest_reference(), (
        "docs/manifest.md is out of date: run `hydrocli docs`"
    )


def _leaf_names(node: dict, defs: dict, seen: set[str], out: set[str]) -> None:
    """Every property name anywhere in the schema (following $ref once per definition)."""
    if not isinstance(node, dict):
        return
    ref = node.get("$ref")
    if ref:
        name = ref.rsplit("/", 1)[-1]
        if name not in seen:
            seen.add(name)
            _leaf_names(defs.get(name, {}), defs, seen, out)
    defs = {**defs, **node.get("$defs", {})}
    for key, sub in (node.get("properties") or {}).items():
        out.add(key)
        _leaf_names(sub, defs, seen, out)
    for key in ("anyOf", "oneOf", "allOf"):
        for sub in node.get(key, []):
            _leaf_names(sub, defs, seen, out)
    for key in ("items", "additionalProperties"):
        _leaf_names(node.get(key), defs, seen, out)


def test_reference_names_every_key_with_its_unit_and_default():
    text = docs.manifest_reference()
    schema = manifest.json_schema()
    names: set[str] = set()
    _leaf_names(schema, schema.get("$defs", {}), set(), names)
    rows = [ln for ln in text.splitlines() if ln.startswith("| `")]
    keys = {ln.split("`")[1] for ln in rows}
    keys |= {ln.split(" ", 1)[1] for ln in text.splitlines() if ln.startswith("##")}
    parts = {p for k in keys for p in k.replace("[]", "").split(".")}
    missing = sorted(names - parts)
    assert not missing, f"keys without a row: {missing}"
    bore = next(ln for ln in rows if ln.startswith("| `bench.cylinder.bore`"))
    assert "| m |" in bore and "`0.063`" in bore
    assert any(
        ln.startswith("| `stages.sizing.requirements.max_load` ") and "| N |" in ln for ln in rows
    )
    assert any(ln.startswith("| `experiment` ") and "**required**" in ln for ln in rows)


def test_docs_command_writes_once_and_check_detects_drift(cli, tmp_path):
    folder = tmp_path / "docs"
    res = cli("docs", "--dir", str(folder), "--no-artefacts")
    assert res.exit_code == 0 and "written" in res.stdout
    target = folder / docs.MANIFEST_DOC
    first = target.stat().st_mtime_ns
    again = cli("docs", "--dir", str(folder), "--no-artefacts")
    assert "up to date" in again.stdout and target.stat().st_mtime_ns == first
    assert cli("docs", "--check", "--dir", str(folder), "--no-artefacts").exit_code == 0
    target.write_text(target.read_text() + "\nhand edit\n")
    drift = cli("docs", "--check", "--dir", str(folder), "--no-artefacts")
    assert drift.exit_code == 1 and "out of date" in drift.stdout
    assert target.read_text().endswith("hand edit\n")  # --check never writes
