"""The HTML report: the same table as the Markdown one, then each case with its plot embedded (plain
HTML and a little CSS; the PNGs sit beside it, so the folder can be archived or served as it is)."""

from __future__ import annotations

from html import escape
from pathlib import Path

from fume_hil import atomic
from tools.accept.markdown import cell, criteria_columns, outcome, verdict_of
from tools.accept.runner import CaseResult
from tools.accept.suite import Suite

STYLE = """
body { font-family: sans-serif; margin: 2em; }
table { border-collapse: collapse; }
th, td { border: 1px solid #ccc; padding: 0.3em 0.6em; text-align: right; }
th:first-child, td:first-child { text-align: left; }
.pass { color: #060; } .FAIL, .error { color: #b00; font-weight: bold; }
img { max-width: 100%; }
"""


def write_html(path: Path, suite: Suite, results: list[CaseResult], mode: str, cases_folder: str) -> None:
    columns = criteria_columns(results)
    passed = sum(r.passed for r in results)
    head = "".join(f"<th>{escape(c)}</th>" for c in ["case", "result", *columns])
    rows = []
    for result in results:
        status = outcome(result)
        cells = "".join(f"<td>{escape(cell(verdict_of(result, c)))}</td>" for c in columns)
        rows.append(
            f'<tr><td><a href="#{escape(result.case.id)}">{escape(result.case.label)}</a></td>'
            f'<td class="{status}">{status}</td>{cells}</tr>'
        )
    sections = []
    for result in results:
        status = outcome(result)
        verdicts = "".join(f"<li>{escape(v.status)}: {escape(v.describe())}</li>" for v in result.verdicts)
        error = f"<p class='error'>{escape(result.error)}</p>" if result.error else ""
        links = " · ".join(
            f'<a href="{escape(cases_folder)}/{escape(name)}">{escape(what)}</a>'
            for what, name in result.files.items()
        )
        plot = result.files.get("plot")
        image = (
            f'<img src="{escape(cases_folder)}/{escape(plot)}" alt="estimate against truth">' if plot else ""
        )
        sections.append(
            f'<h2 id="{escape(result.case.id)}">{escape(result.case.label)}: '
            f'<span class="{status}">{status}</span></h2>{error}<ul>{verdicts}</ul><p>{links}</p>{image}'
        )
    description = f"<p>{escape(suite.description)}</p>" if suite.description else ""
    atomic.write_text(
        path,
        "<!DOCTYPE html>\n"
        f'<html lang="en"><head><meta charset="utf-8"><title>Acceptance: {escape(suite.name)}</title>'
        f"<style>{STYLE}</style></head><body>"
        f"<h1>Acceptance: {escape(suite.name)}</h1>{description}"
        f"<p>{passed} of {len(results)} cases passed ({escape(mode)}; "
        f"suite <code>{escape(suite.source)}</code>).</p>"
        f"<table><tr>{head}</tr>{''.join(rows)}</table>{''.join(sections)}</body></html>\n",
    )
