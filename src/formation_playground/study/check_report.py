"""Running scenario files against their ``expect`` sections: one report per file.

:func:`check_text` runs one file's text and never raises for the file's own faults: bad input,
a diverging run and failed expectations all end in a :class:`FileReport` (plain, picklable
data, so the same task runs in a local process or on a Dask worker). The ``check`` command
prints the reports as a table and writes them as JSON (schema :data:`REPORT_SCHEMA`) or JUnit
XML.

Outcomes and their exit codes (the command exits with the first that applies over all files):
``bad input`` 2, ``diverged`` 3 (a divergence no expectation asked for), ``failed`` 4 (an
expectation not met), ``passed`` 0.
"""

from __future__ import annotations

import json
import time
import xml.etree.ElementTree as ET
from dataclasses import asdict, dataclass, field

from ..errors import EXIT_BAD_INPUT, EXIT_DIVERGED, EXIT_OK, printable, printable_lines

#: An expectation that a run did not meet.
EXIT_FAILED = 4
#: The ``schema`` value of ``check --json`` (a new number whenever a field changes meaning).
REPORT_SCHEMA = "formation-playground/check/1"

OUTCOME_CODES = {"passed": EXIT_OK, "failed": EXIT_FAILED, "diverged": EXIT_DIVERGED,
                 "bad input": EXIT_BAD_INPUT}  # fmt: skip
#: Which outcome decides the exit code of several files: the first in this order.
SEVERITY = ("bad input", "diverged", "failed", "passed")


@dataclass
class FileReport:
    file: str
    outcome: str  # one of OUTCOME_CODES
    scenario: str | None = None  # the scenario's name, once it loaded
    n: int | None = None
    duration: float | None = None
    error: str | None = None  # why it is bad input or diverged
    checks: list[dict[str, object]] = field(default_factory=list)  # expect.Check.to_dict()
    metrics: dict[str, object] | None = None
    wall_time: float = 0.0  # s, loading and running

    @property
    def code(self) -> int:
        return OUTCOME_CODES[self.outcome]

    def to_dict(self) -> dict[str, object]:
        return {**asdict(self), "exit_code": self.code}


def exit_code(reports: list[FileReport]) -> int:
    outcomes = {r.outcome for r in reports}
    return next((OUTCOME_CODES[o] for o in SEVERITY if o in outcomes), EXIT_OK)


def check_text(task: tuple[str, str]) -> FileReport:
    """Run the scenario ``text`` read from ``file`` and check it (a top-level function, so that
    it can run in another process)."""
    from ..errors import DivergenceError, bad_input_types
    from ..scenario.budget import check_limits
    from ..scenario.expect import Expectations, evaluate, evaluate_divergence
    from ..scenario.scenario import Scenario
    from ..simulation import simulate

    file, text = task
    start = time.perf_counter()
    report = FileReport(file=file, outcome="bad input")
    try:
        scenario = Scenario.from_json(text, source=file)
        report.scenario, report.n, report.duration = scenario.name, scenario.n, scenario.duration
        check_limits(scenario)
        expect = scenario.expect or Expectations()
        try:
            result = simulate(scenario)
        except DivergenceError as exc:
            checks = evaluate_divergence(expect, str(exc))
            report.outcome = "passed" if expect.diverges else "diverged"
            report.error = None if expect.diverges else str(exc)
        else:
            checks = evaluate(expect, result.metrics)
            report.metrics = result.metrics.to_dict()
            report.outcome = "passed" if all(c.passed for c in checks) else "failed"
        report.checks = [c.to_dict() for c in checks]
    except bad_input_types() as exc:
        report.outcome, report.error = "bad input", str(exc)
    report.wall_time = time.perf_counter() - start
    return report


# ---- output ------------------------------------------------------------------------------------
def table(report: FileReport) -> str:
    """The report of one file for the terminal (the file's name, its scenario's name and the
    reasons quote text from outside: escaped by printable_lines)."""
    return printable_lines(_table(report))


def _table(report: FileReport) -> str:
    what = f"{report.scenario}, {report.n} UAVs, {report.duration:g} s" if report.scenario else ""
    head = f"{report.file}" + (f"  ({what})" if what else "") + f"  {report.outcome.upper()}"
    lines = [head]
    if report.error:
        lines.append(f"  error: {report.error}")
    if report.checks:
        width = max(len(str(c["name"])) for c in report.checks)
        exp_width = max(len(str(c["expected"])) for c in report.checks)
        for c in report.checks:
            verdict = "pass" if c["passed"] else "FAIL"
            lines.append(
                f"  {c['name']!s:<{width}}  expected {c['expected']!s:<{exp_width}}  "
                f"measured {c['measured']}  {verdict}"
            )
    return "\n".join(lines)


def summary(reports: list[FileReport]) -> str:
    counts = {o: sum(r.outcome == o for r in reports) for o in SEVERITY}
    parts = [f"{counts[o]} {o}" for o in ("passed", "failed", "diverged", "bad input")]
    return f"{len(reports)} file(s): " + ", ".join(parts)


def to_json(reports: list[FileReport]) -> str:
    document = {
        "schema": REPORT_SCHEMA,
        "exit_code": exit_code(reports),
        "passed": all(r.outcome == "passed" for r in reports),
        "files": [r.to_dict() for r in reports],
    }
    return json.dumps(document, indent=2)


def _cases(r: FileReport) -> list[dict[str, object]]:
    """The test cases of one file: its checks; a file with none (bad input, or a run with no
    ``expect``) is one case, "load and run", passed if the run went to the end."""
    if r.checks:
        return r.checks
    measured = r.error or ("ran to the end" if r.outcome == "passed" else r.outcome)
    return [{"name": "load and run", "expected": "runs to the end", "measured": measured,
             "passed": r.outcome == "passed"}]  # fmt: skip


def _xml(text: object, lines: bool = False) -> str:
    """Text for an XML attribute: XML 1.0 has no form at all for most control characters
    (not even as a reference), nor for a lone surrogate (a byte of a file name that is not
    UTF-8): printable writes them as escapes (a message keeps its line breaks: ``lines``)."""
    return printable_lines(text) if lines else printable(text)


def to_junit(reports: list[FileReport]) -> bytes:
    """JUnit XML: a test suite per file, a test case per expectation (CI systems show these)."""
    suites = ET.Element("testsuites", name="formation-playground check")
    for r in reports:
        cases = _cases(r)
        errors = int(r.outcome == "bad input")  # the file itself; else each failed check
        failures = 0 if errors else sum(not c["passed"] for c in cases)
        name = _xml(r.file)
        suite = ET.SubElement(
            suites, "testsuite", name=name, tests=str(len(cases)), failures=str(failures),
            errors=str(errors), time=f"{r.wall_time:.3f}",
        )  # fmt: skip
        for c in cases:
            case = ET.SubElement(suite, "testcase", classname=name, name=_xml(c["name"]))
            if r.outcome == "bad input":
                ET.SubElement(case, "error", message=_xml(r.error or "bad input", lines=True))
            elif not c["passed"]:
                message = f"expected {c['expected']}, measured {c['measured']}"
                ET.SubElement(case, "failure", message=_xml(message, lines=True))
    return ET.tostring(suites, encoding="utf-8", xml_declaration=True)
