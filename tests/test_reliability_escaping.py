"""Nothing in a manifest, an artefact or a file name runs as script in the report: a payload
planted in every free-text field and in a figure's file name is shown as text in report.html
and in report.md (rendered with raw HTML allowed), checked in headless Chromium."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest
import yaml
from markdown_it import MarkdownIt

from hydrocli import manifest
from hydrocli.report import markdown
from tests.conftest import load_builtin
from tests.test_report import _browser, _chromium

MARK = "document.documentElement.setAttribute('data-pwned','{n}')"


def payload(n: int) -> str:
    """Markup that would run ``MARK`` if it reached a page unescaped (in text, an attribute,
    a link or a Markdown document)."""
    js = MARK.format(n=n)
    return (
        f'x"\'><img src=x onerror="{js}"><script>{js}</script>'
        f'<svg onload="{js}"></svg>[y](javascript:{js}) `<b>` ![z](javascript:{js}) | &lt;'
    )


#: A file name cannot hold "/": markup that needs none.
FILE_PAYLOAD = "fig<img src=x onerror=document.documentElement.setAttribute('data-pwned',9)>"


@pytest.fixture(scope="module")
def planted(quick_run, tmp_path_factory) -> Path:
    """The quick run's folder, its sizing rerun with payloads in every free-text manifest
    field (so they are in the artefact too), a figure named with a payload, then reported."""
    tmp = tmp_path_factory.mktemp("planted")
    out = tmp / "out"
    shutil.copytree(quick_run.out, out)
    data = load_builtin()
    data["description"] = payload(1)
    for i, part in enumerate(("valve", "amplifier", "pump", "relief"), 2):
        data["bench"][part]["model"] = payload(i)
    data["output"] = str(out)
    path = tmp / "m.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    figs = out / "figures" / "sizing"
    shutil.copy(next(figs.glob("*.png")), figs / f"{FILE_PAYLOAD}.png")
    res = subprocess.run(
        ["python", "-m", "hydrocli", "run-all", str(path), "--until", "sizing", "-q"],
        capture_output=True,
        text=True,
        env=_env(),
    )
    assert res.returncode == 0, res.stderr[-2000:]
    shutil.copy(next(figs.glob("*.png")), figs / f"{FILE_PAYLOAD}.png")  # after the rerun
    res = subprocess.run(
        ["python", "-m", "hydrocli", "report", str(path), "--force", "-q"],
        capture_output=True,
        text=True,
        env=_env(),
    )
    assert res.returncode == 0, res.stderr[-2000:]
    assert manifest.load(path).output_dir == out
    return out


def _env() -> dict:
    return {**os.environ, "PYTHONPATH": str(Path(markdown.__file__).resolve().parents[2])}


def _pwned(exe: str, profile: Path, page: Path) -> list[str]:
    dom = _browser(exe, profile, "--virtual-time-budget=5000", "--dump-dom", page.as_uri())
    assert dom.returncode == 0 and "</html>" in dom.stdout, dom.stderr[-2000:]
    return re.findall(r'data-pwned="([^"]*)"', dom.stdout)


def test_no_payload_runs_in_the_html_report(planted, tmp_path):
    html = (planted / "report.html").read_text(encoding="utf-8")
    assert "data-pwned" in html  # the payloads are there (as text)
    assert "<img src=x" not in html and "<script>document" not in html and "<svg onload" not in html
    assert _pwned(_chromium(), tmp_path / "p", planted / "report.html") == []


def test_no_payload_runs_in_the_markdown_report_rendered_with_raw_html(planted, tmp_path):
    md = (planted / "report.md").read_text(encoding="utf-8")
    assert md.count("data-pwned") >= 3  # description, a model name, the figure's name
    page = MarkdownIt("commonmark", {"html": True}).enable("table").render(md)
    assert "javascript:" not in re.sub(r">[^<]*<", "><", page)  # only in text, never a link
    rendered = tmp_path / "md.html"
    rendered.write_text(f"<!DOCTYPE html><html><body>{page}</body></html>", encoding="utf-8")
    assert _pwned(_chromium(), tmp_path / "p", rendered) == []


@pytest.mark.parametrize("text", [payload(0), FILE_PAYLOAD, "a`b``c", "` x `", "|", "\\<b>"])
def test_markdown_escapes_show_the_text_itself(text):
    md = MarkdownIt("commonmark", {"html": True})
    shown = md.render(markdown.md_text(text))
    assert "<img" not in shown and "<script" not in shown and "<a " not in shown
    code = md.render(markdown.md_code(text))
    assert code.count("<code>") == 1 and "<img" not in code
