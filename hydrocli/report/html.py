"""The report as one self-contained HTML page.

Figures are embedded as base64 ``data:`` URIs (PNG; SVG for the time-series figures of
:data:`hydrocli.stages.plotting.ZOOMABLE`) and the style sheet is inline, so the file opens
anywhere without a network.  A few lines of inline script give the SVG figures a wheel
magnifier (a lens over the figure shows it enlarged about the cursor; the figure, its axes and
their labels stay in place, so the values under the lens are read off the axes) and mark,
after loading, whether every image decoded (``data-report-check`` on ``<html>``); the browser
test reads it.  A print style sheet lays the page out as A4: no
navigation, no zoom controls, tables wrapped to the page width, figures kept whole.
"""

from __future__ import annotations

import base64
from html import escape

from hydrocli.report import overview
from hydrocli.report.claims import SELF, misprint_rows, verdict_counts
from hydrocli.report.collect import NOT_IN_MANIFEST, Report, StageSection
from hydrocli.report.paper_rows import PaperComparison
from hydrocli.rows import Table

__all__ = ["render"]

_CSS = """
:root{--fg:#1d2430;--muted:#5d6877;--line:#d9dee5;--bg:#fff;--soft:#f4f6f9;--ok:#1f7a3d;
--warn:#9a6300;--bad:#b3261e;--accent:#1f5fa8}
*{box-sizing:border-box}
body{margin:0;font:15px/1.5 system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;color:var(--fg);
background:var(--bg)}
main{max-width:1100px;margin:0 auto;padding:24px 28px 64px}
h1{font-size:26px;margin:0 0 4px}h2{font-size:21px;margin:40px 0 8px;padding-top:12px;
border-top:2px solid var(--line)}h3{font-size:16px;margin:22px 0 6px}
p.lead{color:var(--muted);margin:0 0 16px}
a{color:var(--accent)}
nav{display:flex;flex-wrap:wrap;gap:6px;margin:12px 0 8px}
nav a{padding:3px 10px;border:1px solid var(--line);border-radius:14px;text-decoration:none;
font-size:13px;background:var(--soft)}
table{border-collapse:collapse;margin:8px 0 12px;font-size:13.5px;width:auto;max-width:100%}
th,td{border:1px solid var(--line);padding:4px 8px;text-align:left;vertical-align:top}
th{background:var(--soft);font-weight:600}
td.num{text-align:right;font-variant-numeric:tabular-nums;white-space:nowrap}
.scroll{overflow-x:auto}
.badge{display:inline-block;padding:1px 8px;border-radius:10px;font-size:12px;font-weight:600;
white-space:nowrap;border:1px solid currentColor}
.agrees,.up-to-date{color:var(--ok)}.differs,.stale,.invalid{color:var(--warn)}
.not-run,.missing,.not-in-manifest,.not-reported,.not-comparable{color:var(--muted)}
.reproduced{color:var(--ok)}.self-contradicted{color:var(--bad)}
.not-testable-here{color:var(--muted)}
.fail{color:var(--bad);font-weight:600}
figure{margin:12px 0 18px}figure img{max-width:100%;height:auto;border:1px solid var(--line)}
figcaption{font-size:13px;color:var(--muted)}
.note{font-size:13px;color:var(--muted)}
details{margin:8px 0}summary{cursor:pointer;color:var(--accent)}
pre{background:var(--soft);padding:10px;overflow-x:auto}pre code{word-break:normal}
code{font:12.5px ui-monospace,SFMono-Regular,Menlo,monospace;background:var(--soft);
padding:0 3px;border-radius:3px;word-break:break-all}
table.cmp{width:100%}table.cmp td:last-child{min-width:20em}
.notrun{padding:10px 14px;background:var(--soft);border-left:4px solid var(--line)}
.zoom-box{overflow:hidden;position:relative;border:1px solid var(--line);cursor:grab;
touch-action:none}
.zoom-box.active{outline:2px solid var(--accent);outline-offset:1px}
.zoom-box img{display:block;width:100%;height:auto;border:0;
user-select:none;-webkit-user-drag:none}
.zoom-lens{position:absolute;display:none;width:46%;height:56%;pointer-events:none;
background-color:#fff;background-repeat:no-repeat;border:2px solid var(--accent);
border-radius:4px;box-shadow:0 2px 10px rgba(0,0,0,.25)}
.zoom-lens:after{content:"";position:absolute;left:50%;top:50%;width:9px;height:9px;
margin:-5px 0 0 -5px;border:1px solid var(--accent);border-radius:50%}
.zoom-bar{display:flex;gap:6px;align-items:center;margin:4px 0;font-size:12.5px;
color:var(--muted)}
.zoom-bar button{font:inherit;padding:0 8px;border:1px solid var(--line);border-radius:4px;
background:var(--soft);cursor:pointer}
details.full{margin:-6px 0 18px}
@page{size:A4;margin:14mm 12mm 14mm 12mm}
@media print{
body{font-size:9.5pt;line-height:1.35}
main{max-width:none;padding:0}
nav,.zoom-bar,.zoom-lens,details,script{display:none!important}
h1{font-size:17pt}h2{font-size:13pt;margin:14pt 0 4pt;break-after:avoid}
h3{font-size:10.5pt;margin:8pt 0 3pt;break-after:avoid}
.scroll{overflow:visible}
table,table.cmp{width:100%;font-size:7.5pt;break-inside:auto}
tr{break-inside:avoid}
th,td{padding:1.5pt 3pt;white-space:normal;overflow-wrap:break-word;hyphens:auto}
td.num{white-space:normal}
table.cmp td:last-child{min-width:0}
code{font-size:7pt;word-break:break-all}
figure{break-inside:avoid;margin:6pt 0}
figure img,.zoom-box img{max-width:100%;max-height:125mm;width:auto;transform:none!important}
.zoom-box{border:0;overflow:visible}
a{color:inherit;text-decoration:none}
.badge{border:0;padding:0}
}
"""

# Marks load problems for the browser test (and anyone curious), and gives the time-series
# figures a wheel magnifier (click a figure first, so that the wheel still scrolls the page):
# scaling the whole picture pushed the axes and their labels out of view; the lens leaves them
# where they are.  The report reads fine without script.
_SCRIPT = """
(function(){var errs=0;
window.addEventListener('error',function(){errs++;},true);
function zoomable(box){var img=box.querySelector('img'),s=1,cx=-1,cy=-1,
lens=document.createElement('div');lens.className='zoom-lens';box.appendChild(lens);
lens.style.backgroundImage='url("'+img.src+'")';
function show(){var w=box.clientWidth,h=box.clientHeight;
box.setAttribute('data-zoom','scale('+s+')');
if(s<=1||cx<0){lens.style.display='none';return;}
lens.style.display='block';var lw=lens.offsetWidth,lh=lens.offsetHeight;
lens.style.left=Math.min(w-lw,Math.max(0,cx-lw/2))+'px';
lens.style.top=Math.min(h-lh,Math.max(0,cy-lh/2))+'px';
lens.style.backgroundSize=(w*s)+'px '+(h*s)+'px';
lens.style.backgroundPosition=(lw/2-cx*s)+'px '+(lh/2-cy*s)+'px';}
function at(f,x,y){s=Math.min(40,Math.max(1,s*f));cx=x;cy=y;show();}
function mid(f){at(f,cx<0?box.clientWidth/2:cx,cy<0?box.clientHeight/2:cy);}
function reset(){s=1;show();}
box.addEventListener('wheel',function(e){if(!box.classList.contains('active')){return;}
e.preventDefault();var r=box.getBoundingClientRect();
at(e.deltaY<0?1.25:0.8,e.clientX-r.left,e.clientY-r.top);},{passive:false});
box.addEventListener('mousedown',function(e){box.classList.add('active');box.focus();
e.preventDefault();});
box.addEventListener('mousemove',function(e){var r=box.getBoundingClientRect();
cx=e.clientX-r.left;cy=e.clientY-r.top;show();});
box.addEventListener('mouseleave',function(){lens.style.display='none';});
box.addEventListener('dblclick',reset);
box.addEventListener('blur',function(){box.classList.remove('active');});
box.addEventListener('keydown',function(e){if(e.key==='+'||e.key==='='){mid(1.25);}
else if(e.key==='-'){mid(0.8);}else if(e.key==='0'){reset();}});
var bar=box.nextElementSibling;if(bar){bar.addEventListener('click',function(e){
var a=e.target.getAttribute('data-zoom');if(a==='in'){mid(1.25);}
else if(a==='out'){mid(0.8);}else if(a==='reset'){reset();}});}show();}
window.addEventListener('load',function(){var imgs=document.images,bad=0;
for(var i=0;i<imgs.length;i++){if(!imgs[i].complete||imgs[i].naturalWidth===0){bad++;}}
var boxes=document.querySelectorAll('.zoom-box');
for(var j=0;j<boxes.length;j++){zoomable(boxes[j]);}
document.documentElement.setAttribute('data-report-check',
'images='+imgs.length+';broken='+bad+';errors='+errs+';zoomable='+boxes.length);
if(location.hash==='#zoom-selftest'&&boxes.length){var b=boxes[0],r=b.getBoundingClientRect();
b.dispatchEvent(new MouseEvent('mousedown',{bubbles:true,clientX:r.left+5,clientY:r.top+5}));
window.dispatchEvent(new MouseEvent('mouseup'));
b.dispatchEvent(new WheelEvent('wheel',{bubbles:true,cancelable:true,deltaY:-100,
clientX:r.left+r.width/2,clientY:r.top+r.height/2}));
var t1=b.getAttribute('data-zoom');b.dispatchEvent(new MouseEvent('dblclick'));
document.documentElement.setAttribute('data-zoom-check',t1+'|'+b.getAttribute('data-zoom'));
}});})();
"""


def render(report: Report) -> str:
    """The whole page as a string (deterministic: no timestamps)."""
    parts = [
        "<!DOCTYPE html>",
        '<html lang="en">',
        "<head>",
        '<meta charset="utf-8">',
        '<meta name="viewport" content="width=device-width, initial-scale=1">',
        f"<title>hydrocli report: {escape(report.experiment)}</title>",
        f"<style>{_CSS}</style>",
        f"<script>{_SCRIPT}</script>",
        "</head>",
        "<body><main>",
        f"<h1>hydrocli report: {escape(report.experiment)}</h1>",
        f'<p class="lead">{escape(report.description)}</p>' if report.description else "",
        _nav(report),
        _overview(report),
        _comparison(report) if report.reference == "paper" else "",
        _errata(report) if report.reference == "paper" else "",
        _provenance(report),
    ]
    parts += [_section(s) for s in report.sections]
    parts += ["</main></body>", "</html>", ""]
    return "\n".join(p for p in parts if p)


def _nav(report: Report) -> str:
    links = ['<a href="#overview">overview</a>']
    if report.reference == "paper":
        links.append('<a href="#paper">paper comparison</a>')
        links.append('<a href="#errata">errata and claims</a>')
    links.append('<a href="#provenance">provenance</a>')
    links += [f'<a href="#stage-{s.name}">{escape(s.cli)}</a>' for s in report.sections]
    return "<nav>" + "".join(links) + "</nav>"


def _badge(text: str) -> str:
    cls = text.replace(" ", "-")
    return f'<span class="badge {escape(cls)}">{escape(text)}</span>'


def _state(s: StageSection) -> str:
    if s.ran:
        return s.state
    return NOT_IN_MANIFEST if s.state == NOT_IN_MANIFEST else "not run"


def _overview(report: Report) -> str:
    with_paper = report.reference == "paper"
    rows = []
    for s in report.sections:
        failed = (s.results or {}).get("checks_failed") or []
        extra = f' <span class="fail">{len(failed)} check(s) failed</span>' if failed else ""
        why = overview.why(s)
        row = [
            f'<a href="#stage-{s.name}">{escape(s.cli)}</a>',
            escape(s.title),
            _badge(_state(s)) + extra,
            escape(why),
        ]
        rows.append(row + ([escape(s.paper_section)] if with_paper else []))
    header = ["stage", "what", "state", "why"] + (["paper"] if with_paper else [])
    return (
        '<h2 id="overview">Overview</h2>'
        + _verdict(report)
        + _table(header, rows, raw=True)
        + _warnings(report)
        + _chain(report)
        + _stage_warnings(report)
    )


def _verdict(report: Report) -> str:

    v = overview.verdict(report.sections)
    cls = {overview.PASSED: "up-to-date", overview.FAILED: "fail"}.get(v.state, "stale")
    return (
        f'<p class="verdict" data-verdict="{escape(v.state)}">'
        f'<span class="badge {cls}">{escape(v.state)}</span> {escape(v.text)}</p>'
    )


def _warnings(report: Report) -> str:

    found = overview.warnings(report.sections)
    out = ""
    if found:
        out = '<h3 id="warnings">Warnings: failed checks, by cause</h3>'
        for cause, meaning, group in overview.by_cause(found):
            out += f"<h4>{escape(cause)} ({len(group)}): {escape(meaning)}</h4>" + _table(
                ["stage", "check", "value", "threshold", "what it means"],
                [w.row() for w in group],
                numeric=(2, 3),
            )
    rows = overview.settings(report.sections)
    if rows:
        out += '<h3 id="study-settings">Settings the numbers depend on</h3>' + _table(
            ["stage", "what", "value"], rows
        )
    return out


def _chain(report: Report) -> str:

    rows = overview.chain(report.sections)
    if not rows:
        return ""
    return (
        '<h3 id="operating-point">Operating pressure through the study</h3>'
        '<p class="note">The pressure sweep chooses the supply pressure; each later stage '
        "records the one it ran at and where it came from (manifest key "
        "<code>operating_pressure</code>).</p>"
        + _table(
            ["stage", "supply pressure", "relief setting", "from", "how"], rows, numeric=(1, 2)
        )
    )


def _stage_warnings(report: Report) -> str:
    """The stages' recorded warnings (their HydroWarnings), one row each."""
    rows = overview.stage_warnings(report.sections)
    if not rows:
        return ""
    return '<h3 id="stage-warnings">Warnings the stages recorded</h3>' + _table(
        ["stage", "warning"], rows
    )


def _comparison(report: Report) -> str:
    rows = [_comparison_row(c, show_stage=True) for c in report.comparisons]
    counts: dict[str, int] = {}
    for c in report.comparisons:
        counts[c.verdict] = counts.get(c.verdict, 0) + 1
    summary = ", ".join(f"{n} {v}" for v, n in counts.items())
    return (
        '<h2 id="paper">Paper comparison</h2>'
        '<p class="note">Every number the paper reports, beside what this run measured. '
        "The paper's values are references only; nothing here is fitted to them. "
        f"({escape(summary)})</p>"
        + _table(
            ["stage", "quantity", "paper", "this run", "Δ", "", "why they differ"],
            rows,
            raw=True,
            numeric=(2, 3, 4),
            cls="cmp",
        )
    )


def _errata(report: Report) -> str:
    """The paper's misprints together, then every claim with this run's verdict."""

    mis = _table(
        ["where", "kind", "printed", "corrected", "why"],
        [[escape(c) for c in row] for row in misprint_rows()],
        raw=True,
        cls="cmp",
    )
    rows = [
        [
            escape(r.claim),
            escape(r.where),
            escape(r.measured),
            _verdict_badge(r.verdict),
            escape(r.reason),
        ]
        for r in report.claims
    ]
    counts = ", ".join(f"{n} {v}" for v, n in verdict_counts(report.claims).items())
    return (
        '<h2 id="errata">Errata and claims</h2>'
        "<h3>Misprints and inconsistencies</h3>"
        '<p class="note">Numbers the paper prints that its own other numbers contradict, '
        "computed from those numbers.</p>" + mis + "<h3>Claims, one by one</h3>"
        '<p class="note">Every numbered equation, table and figure of the paper and each '
        "claim of its abstract and conclusion, checked against this run or against the "
        f"paper's own numbers ({escape(counts)}). Also as <code>claims.csv</code> and "
        "<code>claims.json</code> beside this report.</p>"
        + _table(["claim", "place", "this run", "verdict", "reason"], rows, raw=True, cls="cmp")
    )


def _verdict_badge(verdict: str) -> str:
    """A claim's verdict badge (the self-contradiction verdict gets a short class name)."""

    if verdict == SELF:
        return f'<span class="badge self-contradicted">{escape(verdict)}</span>'
    return _badge(verdict)


def _comparison_row(c: PaperComparison, show_stage: bool) -> list[str]:
    row = [
        escape(c.label),
        escape(c.paper),
        escape(c.ours),
        escape(c.delta),
        _badge(c.verdict),
        escape(c.note),
    ]
    return ([escape(c.stage.replace("_", "-"))] if show_stage else []) + row


def _provenance(report: Report) -> str:
    head = [
        [
            "manifest",
            f"<code>{escape(report.manifest)}</code>" + (" (built-in)" if report.builtin else ""),
        ],
        ["manifest sha256", f"<code>{escape(report.manifest_digest)}</code>"],
        ["seed", escape(str(report.seed))],
        ["hydrocli version", escape(report.version)],
        ["environment", escape(", ".join(f"{k} {v}" for k, v in report.environment.items()))],
        ["output folder", f"<code>{escape(str(report.output_dir))}</code>"],
    ]
    rows = []
    for s in report.sections:
        if not s.ran:
            continue
        p = s.provenance
        inputs = (
            "<br>".join(
                f"{escape(k)}: <code>{escape(str(v)[:16])}</code>"
                for k, v in sorted((p.get("inputs") or {}).items())
            )
            or "—"
        )
        rows.append(
            [
                escape(s.cli),
                f"<code>{escape(s.artefact)}</code>",
                f"<code>{escape(s.digest[:16])}</code>",
                f"<code>{escape(str(p.get('params_hash', '')))}</code>",
                escape(str(p.get("seed", ""))),
                escape(str(p.get("hydrocli_version", ""))),
                inputs,
            ]
        )
    return (
        '<h2 id="provenance">Provenance</h2>'
        + _table(["", ""], head, raw=True, show_header=False)
        + _table(
            [
                "stage",
                "artefact",
                "sha256",
                "params hash",
                "seed",
                "hydrocli",
                "input digests (sha256)",
            ],
            rows,
            raw=True,
        )
        + '<p class="note">Digests are the first 16 hex digits of SHA-256; artefacts are '
        "byte-for-byte reproducible from the same manifest and seed.</p>"
        + (
            f"<details><summary>The manifest as run</summary><pre><code>"
            f"{escape(report.manifest_text)}</code></pre></details>"
            if report.manifest_text
            else ""
        )
    )


def _section(s: StageSection) -> str:
    out = [
        f'<h2 id="stage-{s.name}">{escape(s.title)} <code>{escape(s.cli)}</code> '
        f"{_badge(_state(s))}</h2>"
    ]
    if s.paper_section:
        out.append(f'<p class="note">Paper: {escape(s.paper_section)}</p>')
    if s.summary:
        out.append(f"<p>{_rst(s.summary)}</p>")
    if not s.ran:
        hint = (
            f"Run <code>hydrocli {escape(s.cli)} MANIFEST</code> to produce it."
            if s.state != NOT_IN_MANIFEST
            else "Add the stage to the manifest to run it."
        )
        out.append(f'<p class="notrun">Not run: {escape(s.reason)}. {hint}</p>')
    else:
        if s.state != "up-to-date":
            out.append(f'<p class="notrun">Stale: {escape(s.reason)}; shown as last run.</p>')
        if s.rows:
            out.append(
                "<h3>Key results</h3>"
                + _table(["quantity", "value"], [list(r) for r in s.rows], numeric=(1,))
            )
        out += [_named_table(t) for t in s.tables]
    if s.comparisons:
        out.append(
            "<h3>Beside the paper</h3>"
            + _table(
                ["quantity", "paper", "this run", "Δ", "", "why they differ"],
                [_comparison_row(c, show_stage=False) for c in s.comparisons],
                raw=True,
                numeric=(1, 2, 3),
                cls="cmp",
            )
        )
    if s.figures:
        out.append("<h3>Figures</h3>")
        for n, png in s.figures.items():
            if n.endswith("_full") and n.removesuffix("_full") in s.figures:
                continue  # shown on demand under the trimmed figure
            out.append(_figure(s, n, png))
            full = f"{n}_full"
            if full in s.figures:
                out.append(
                    '<details class="full"><summary>whole record</summary>'
                    + _figure(s, full, s.figures[full])
                    + "</details>"
                )
    if s.problems:
        out.append('<p class="fail">' + "<br>".join(map(escape, s.problems)) + "</p>")
    if s.all_results:
        out.append(
            "<details><summary>All results of this stage</summary>"
            + _table(["key", "value"], [list(r) for r in s.all_results])
            + "</details>"
        )
    return "\n".join(out)


def _rst(text: str) -> str:
    """Escape, and show RST ``literals`` (from docstrings) as code."""
    parts = escape(text).split("``")
    return "".join(f"<code>{p}</code>" if i % 2 else p for i, p in enumerate(parts))


def _figure(s: StageSection, name: str, png: bytes) -> str:
    caption = escape(name.replace("_", " "))  # a figure's name is its file's name
    src = s.figure_files.get(name)
    if src:
        caption += f" — <code>{escape(src)}</code>"
    alt = f"{escape(s.cli)}: {escape(name)}"
    svg = s.zoomable.get(name)
    if svg is None:
        data = base64.b64encode(png).decode("ascii")
        return (
            f'<figure><img alt="{alt}" src="data:image/png;base64,{data}">'
            f"<figcaption>{caption}</figcaption></figure>"
        )
    data = base64.b64encode(svg).decode("ascii")
    return (
        f'<figure><div class="zoom-box" tabindex="0"><img alt="{alt}" '
        f'src="data:image/svg+xml;base64,{data}"></div>'
        '<div class="zoom-bar"><button type="button" data-zoom="in">+</button>'
        '<button type="button" data-zoom="out">&minus;</button>'
        '<button type="button" data-zoom="reset">reset</button>'
        "<span>click the figure, then wheel to magnify under the cursor (the figure and its "
        "axes stay in place; the ring marks the cursor's point); double-click resets"
        "</span></div>"
        f"<figcaption>{caption}</figcaption></figure>"
    )


def _named_table(t: Table) -> str:
    note = f'<p class="note">{escape(t.note)}</p>' if t.note else ""
    return f"<h3>{escape(t.title)}</h3>" + _table(t.header, t.rows, numeric="auto") + note


def _table(
    header: list[str],
    rows: list[list[str]],
    *,
    raw: bool = False,
    show_header: bool = True,
    numeric: tuple[int, ...] | str = (),
    cls: str = "",
) -> str:
    """An HTML table; cells are escaped unless ``raw``; ``numeric`` columns right-aligned."""

    def cell(i: int, text: str) -> str:
        num = (
            numeric == "auto" and i > 0 or isinstance(numeric, tuple) and i in numeric
        ) and _looks_numeric(text)
        body = text if raw else escape(text)
        return f'<td class="num">{body}</td>' if num else f"<td>{body}</td>"

    head = (
        "<tr>" + "".join(f"<th>{escape(h)}</th>" for h in header) + "</tr>" if show_header else ""
    )
    body = "".join("<tr>" + "".join(cell(i, c) for i, c in enumerate(r)) + "</tr>" for r in rows)
    attr = f' class="{cls}"' if cls else ""
    return f'<div class="scroll"><table{attr}>{head}{body}</table></div>'


def _looks_numeric(text: str) -> bool:
    t = text.split(" ")[0].replace(",", "").lstrip("+-")
    try:
        float(t)
    except ValueError:
        return False
    return True
