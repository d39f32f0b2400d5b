"""The orthogonal test's section of the report: the array, the ranking of the factors and
the range analysis it rests on."""

from __future__ import annotations

from typing import Any

from hydrocli.rows import DASH, MISSING, Row, StageReport, Table, TableMaker, fmt

__all__ = ["REPORT", "range_table", "response"]


def response(r: dict) -> dict:
    """The range analysis of the response the factors are ranked by."""
    return (r.get("responses") or {}).get(r.get("rank_by", "overshoot")) or {}


def range_table(letters: dict[str, str]) -> TableMaker:
    """The run's range analysis (K, k, R, rank, best level); factor columns headed with
    ``letters`` (factor -> letter) where given."""

    def make(r: dict) -> Table | None:
        e = response(r)
        if not isinstance(e.get("R"), dict):
            return None
        names = list(e["R"])
        nlev = max((len(v) for v in (e.get("K") or {}).values()), default=0)
        head = [""] + [f"{letters.get(n, '')} {n}".strip() for n in names]
        rows = []
        for key in ("K", "k"):
            for i in range(nlev):
                rows.append([f"{key}{i + 1}"] + [fmt(_at(e.get(key, {}).get(n), i)) for n in names])
        rows.append(["R"] + [fmt(e["R"].get(n)) for n in names])
        rank = e.get("ranking") or []
        rows.append(["rank"] + [str(rank.index(n) + 1) if n in rank else DASH for n in names])
        rows.append(["best level"] + [fmt((e.get("best_level") or {}).get(n)) for n in names])
        unit = e.get("unit", "")
        return Table(
            f"Range analysis of {r.get('rank_by', 'overshoot')}"
            + (f" [{unit}]" if unit else "")
            + f" (this run, {r.get('array', '')})",
            head,
            rows,
            f"selected for identification: {fmt(r.get('selected'))}",
        )

    return make


def _at(v: Any, i: int) -> Any:
    return v[i] if isinstance(v, list) and i < len(v) else MISSING


def _run_numbers(flag: str) -> Any:
    """``flags.unstable`` ([16]) as "run #16" (a run number, never read as a count)."""

    def get(r: dict) -> str:
        runs = r["flags"][flag]
        return ", ".join(f"#{n}" for n in runs) if runs else "none"

    return get


REPORT = StageReport(
    "Orthogonal test",
    rows=(
        Row("array", "orthogonal array"),
        Row("runs", "runs"),
        Row("mode", "mode"),
        Row("rank_by", "ranked by"),
        Row("ranking", "ranking (largest R first)"),
        Row("selected", "selected for identification"),
        Row(lambda r: r.get("not_selected_confounded", []), "skipped (confounded gain parameters)"),
        Row(_run_numbers("unstable"), "unstable runs (run numbers)"),
        Row(_run_numbers("not_settled"), "runs not settled (run numbers)"),
    ),
    tables=(range_table({}),),
)
