"""JUnit XML: one testsuite, one testcase per case; a failure element per failed criterion, naming it and
its figures, an error element for a case whose processes failed."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

from fume_hil.atomic import commit, partial_path
from tools.accept.runner import CaseResult
from tools.accept.suite import Suite


def write_junit(path: Path, suite: Suite, results: list[CaseResult], cases_folder: str) -> None:
    root = ET.Element("testsuites", name=f"fume accept {suite.name}")
    testsuite = ET.SubElement(
        root,
        "testsuite",
        name=suite.name,
        tests=str(len(results)),
        failures=str(sum(1 for r in results if r.error is None and r.failures)),
        errors=str(sum(1 for r in results if r.error is not None)),
        skipped="0",
        time=f"{sum(r.elapsed_s for r in results):.1f}",
    )
    for result in results:
        case = result.case
        testcase = ET.SubElement(
            testsuite,
            "testcase",
            classname=f"{suite.name}.{case.vehicle}",
            name=case.id,
            time=f"{result.elapsed_s:.1f}",
        )
        if result.error is not None:
            ET.SubElement(testcase, "error", message=result.error, type="CaseError").text = result.error
        for verdict in result.failures:
            failure = ET.SubElement(testcase, "failure", message=verdict.describe(), type=verdict.criterion)
            failure.text = verdict.describe()
        lines = [f"{case.label}: {result.describe()}"]
        lines += [f"  {v.status}: {v.describe()}" for v in result.verdicts]
        lines += [f"  {what}: {cases_folder}/{name}" for what, name in result.files.items()]
        ET.SubElement(testcase, "system-out").text = "\n".join(lines)
    ET.indent(root)
    ET.ElementTree(root).write(partial_path(path), encoding="utf-8", xml_declaration=True)
    commit(partial_path(path), path)
