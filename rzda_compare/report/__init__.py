"""Multi-page PDF reports built from stored study folders only (never re-simulating).

``build_report(folders, pdf)`` reads each folder's ``manifest.json``,
``spec.json``, ``summary.csv``, ``results.csv``, ``scenario.csv`` and
``traces/<case>/<kind>.npz`` and writes one PDF.  The PDF carries no
timestamp of its own, so the same inputs give the same bytes; the date it
shows is the study's, from its manifest.

Order: a one-page summary (the paper's indices beside the measured ones with
intervals, why they differ, where each detector holds), the contents with a
map from each of the paper's figures to its page, the errata, one section per
study, and an appendix (provenance, every spec as key/value tables).  Pages
are planned first and made afterwards, so the front matter can cite them.
"""

from __future__ import annotations

from .build import (
    build_report,
    report_figures,
)
from .common import errata_rows
from .folders import (
    ReportError,
    load_study_folder,
)
from .study_pages import display_names

__all__ = ["ReportError", "build_report", "report_figures", "errata_rows", "load_study_folder", "display_names"]
