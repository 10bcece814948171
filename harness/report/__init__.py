"""The report: statistics (:mod:`~harness.report.stats`), their texts and the run table
(:mod:`~harness.report.text`), figures (:mod:`~harness.report.figures`), the closed-loop
section (:mod:`~harness.report.drives`), and ``report.md`` / ``report.html`` built from
sections (:mod:`~harness.report.document`)."""

from harness.report.document import SECTIONS, ReportContext, build_report

__all__ = ["SECTIONS", "ReportContext", "build_report"]


def __getattr__(name: str):
    # harness.report was one module until hillbench 0.2: its other names are the document's
    from harness.report import document

    return getattr(document, name)
