"""The Markdown report: a table of every case against every criterion, then each failure spelled out."""

from __future__ import annotations

from pathlib import Path

from fume_hil import atomic
from tools.accept.criteria import FAIL, NOT_MEASURED, Verdict, format_value
from tools.accept.runner import CaseResult
from tools.accept.suite import Suite

MARK = {FAIL: " ✗", NOT_MEASURED: ""}


def cell(verdict: Verdict | None) -> str:
    """``+0.44 %``, ``0.095 % ✗`` for a failure, ``not measured``, or ``–`` where the case has no such
    criterion."""
    if verdict is None:
        return "–"
    if verdict.value is None:
        return verdict.status
    return f"{format_value(verdict.criterion, verdict.value)} {verdict.unit}{MARK.get(verdict.status, '')}"


def criteria_columns(results: list[CaseResult]) -> list[str]:
    columns: list[str] = []
    for result in results:
        for criterion in result.case.criteria:
            if criterion.name not in columns:
                columns.append(criterion.name)
    return columns


def verdict_of(result: CaseResult, criterion: str) -> Verdict | None:
    return next((v for v in result.verdicts if v.criterion == criterion), None)


def outcome(result: CaseResult) -> str:
    return "pass" if result.passed else ("error" if result.error is not None else "FAIL")


def write_markdown(path: Path, suite: Suite, results: list[CaseResult], mode: str, cases_folder: str) -> None:
    columns = criteria_columns(results)
    passed = sum(r.passed for r in results)
    lines = [f"# Acceptance: {suite.name}", ""]
    if suite.description:
        lines += [suite.description, ""]
    lines += [
        f"{passed} of {len(results)} cases passed ({mode}; suite `{suite.source}`).",
        "",
        "| case | result | " + " | ".join(columns) + " | plot | recording |",
        "|---|---|" + "---|" * len(columns) + "---|---|",
    ]
    for result in results:
        cells = [cell(verdict_of(result, c)) for c in columns]
        plot = result.files.get("plot")
        rerun = result.files.get("rerun")
        lines.append(
            f"| {result.case.label} | {outcome(result)} | "
            + " | ".join(cells)
            + f" | {f'[png]({cases_folder}/{plot})' if plot else '–'}"
            + f" | {f'[rrd]({cases_folder}/{rerun})' if rerun else '–'} |"
        )
    limits = {c.name: c for r in results for c in r.case.criteria}
    lines += ["", "Limits: " + ", ".join(f"{name} ≤ {limits[name].limit:g}" for name in columns) + "."]
    problems = [r for r in results if not r.passed]
    if problems:
        lines += ["", "## Failures", ""]
        for result in problems:
            lines.append(f"- **{result.case.label}**: {result.describe()}")
    unmeasured = [(r, v) for r in results for v in r.verdicts if v.status == NOT_MEASURED]
    if unmeasured:
        lines += ["", "## Not measured", ""]
        lines += [f"- {r.case.label}: {v.describe()}" for r, v in unmeasured]
    atomic.write_text(path, "\n".join(lines) + "\n")
