"""Planning the pages and writing the PDF (``build_report``, ``report_figures``), with the appendix."""

from __future__ import annotations

import sys
from dataclasses import replace
from pathlib import Path

from .. import style
from ..layout import fig_key_value_pages, key_value_rows
from ..plots import draw_table, new_page
from ..registry import allow_imports, imports_allowed, modules_beside
from ..reproduction import reproduction_of
from ..study.lock import writer_of
from ..study.workers import check_jobs
from .common import (
    _name,
    _Page,
    errata_rows,
)
from .folders import (
    ReportError,
    _incomplete,
    load_study_folder,
    spec_folders,
)
from .front import (
    _contents_page,
    _errata_pages,
    _renumber,
    _summary_pages,
)
from .pages import METADATA as _METADATA
from .pages import add_footer as _add_footer
from .pages import footer as _footer
from .pages import made as _made
from .pages import write_pages as _write_pages
from .study_pages import (
    _detector_pages,
    _scenario_pages,
)


def _provenance(studies, notes):
    first = studies[0]["manifest"]
    rows = [["studies", ", ".join(_name(s) for s in studies)], ["run on", str(first.get("created", "?"))],
            ["git revision", str(first.get("git_revision"))]]
    rows += [[k, str(v)] for k, v in (first.get("versions") or {}).items()]
    rows += [["INCOMPLETE", n] for n in notes]
    return rows


def build_report(folders, pdf=None, title=None, reproduction=None, jobs=1) -> Path:
    """Write one PDF for one or more study folders; returns its path.

    Parameters
    ----------
    folders : path or list of paths
        Study output folders.
    pdf : path, optional
        The PDF (default ``<first folder>/report.pdf``).
    title : str, optional
        The title on the summary page.
    reproduction : Reproduction, optional
        The paper the studies reproduce: its errata, reasons and figures are added (default: the
        registered reproduction one of the studies belongs to, if any;
        :func:`~rzda_compare.reproduction.reproduction_of`).
    jobs : int
        Processes that draw the pages (the study pages are shared out; this one draws the front and back
        matter too), their parts merged into one PDF with pypdf.  The pages are the same whatever ``jobs``.

    Returns
    -------
    Path
        The PDF written.

    Raises
    ------
    ReportError
        Nothing written: a folder has no results or a table lacks columns.
    """
    folders = [Path(folders)] if isinstance(folders, (str, Path)) else [Path(f) for f in folders]
    if not folders:
        raise ReportError("no study folder given")
    try:
        check_jobs(jobs)
    except ValueError as exc:
        raise ReportError(str(exc)) from None
    for f in folders:
        if not f.is_dir():
            raise ReportError(f"{f}: no such folder")
        holder = writer_of(f)
        if holder is not None:
            raise ReportError(f"{f}: a study is running in this folder ({holder}); its tables are not complete "
                              "yet: report it when the run has ended")
    pdf = Path(pdf) if pdf is not None else folders[0] / "report.pdf"
    if pdf.is_dir():
        raise ReportError(f"--pdf {pdf}: is a folder; give a file name, e.g. {pdf / 'report.pdf'}")
    if not pdf.parent.is_dir():
        raise ReportError(f"--pdf {pdf}: its folder {pdf.parent} does not exist")
    if pdf.suffix.lower() != ".pdf":
        raise ReportError(f"--pdf {pdf}: must end in .pdf (a report never overwrites another kind of file)")
    if pdf.exists() and pdf.read_bytes()[:5] != b"%PDF-":
        raise ReportError(f"--pdf {pdf}: exists and is not a PDF; choose another name")
    tmp = pdf.with_name(f".{pdf.name}.tmp")
    where = (imports_allowed(), spec_folders(folders))  # a user's classes: the opt-in, and beside their specs
    try:
        with _resolving(*where):
            if jobs > 1:
                _build_parallel(folders, tmp, title, reproduction, jobs, where)
            else:
                studies, notes = _load(folders)
                _write_pages(_pages(studies, title, notes, reproduction=reproduction), tmp)
    except BaseException:  # a page that cannot be made (a trace damaged inside, read when drawn): no part left
        tmp.unlink(missing_ok=True)
        raise
    tmp.replace(pdf)
    return pdf


def _load(folders):
    """The study folders, loaded and checked (:class:`ReportError` before anything is written), and the notes on
    what is incomplete (each printed as a warning)."""
    studies = [load_study_folder(f) for f in folders]
    notes = [n for st in studies for n in _incomplete(st)]
    for n in notes:
        print(f"rzda: warning: {n}", file=sys.stderr)
    return studies, notes


#: Process 0's weight in the turns of the study pages, against 2 for each worker: it also plans the pages and draws
#: the front and back matter, about as much work as a third of the study pages of a reproduction
_OWN_WEIGHT = 1


def _turns(jobs):
    """Who draws the ``j``-th study page: ``turns[j % len(turns)]`` (process 0 :data:`_OWN_WEIGHT` turns, every
    worker two)."""
    return [0] * _OWN_WEIGHT + [w for w in range(1, jobs) for _ in range(2)]


def _share(jobs, k, counts):
    """Process ``k``'s pages of ``jobs`` (page index ``i`` from 0): its turns of the study pages
    (:func:`_turns`); process 0 also draws the front and back matter."""
    first = counts["summary"] + 1 + counts["errata"]  # the first study page
    turns = _turns(jobs)

    def select(i, page):
        return k == 0 if _own(page) else turns[(i - first) % len(turns)] == k
    return select


def _own(page):
    """Whether process 0 draws ``page`` whatever its turn: the front and back matter, which it makes itself (a study
    page is made by its ``make``; its section is its study's name, which could be any)."""
    return page.make is None


def _render_part(folders, path, reproduction, jobs, k, counts_file, timeout=600.0, where=(False, ())):
    """:func:`_render_own_part` with the opt-in and the spec folders of the process that asked for it."""
    with _resolving(*where):
        return _render_own_part(folders, path, reproduction, jobs, k, counts_file, timeout)


def _render_own_part(folders, path, reproduction, jobs, k, counts_file, timeout):
    """Worker ``k`` of :func:`_build_parallel`: its turns of the study pages, into ``path``.

    The study pages need no page number to be made, only their footers do: the worker makes its figures while
    process 0 plans, then reads the page counts from ``counts_file`` (written by process 0 when it has planned;
    given up after ``timeout`` seconds) and writes them with their footers.  A cancel in that file (process 0
    failed) stops it between pages, with nothing written.
    """
    import matplotlib.pyplot as plt

    from ..study.process import quick_exit

    quick_exit()  # a worker's exit
    studies = [load_study_folder(f) for f in folders]
    rep = reproduction if reproduction is not None else reproduction_of(_name(st) for st in studies)
    turns = _turns(jobs)
    made = []
    try:
        with style.context():
            for j, page in enumerate(_body(studies, rep)):
                if turns[j % len(turns)] == k:
                    if _read_counts(counts_file).get("cancel"):
                        return None
                    made.append((j, page, _made(page)))
            counts = _wait_for(counts_file, timeout)
        if counts.get("cancel"):
            return None
        first, n = counts["first"], counts["pages"]
        _write_pages(((fig, _footer(page.section, first + j, n)) for j, page, fig in made), path)
        made = []
    finally:
        for *_, fig in made:
            plt.close(fig)
    return path


def _read_counts(counts_file):
    """What process 0 wrote to ``counts_file`` (``{}`` while nothing is there; it writes atomically)."""
    import json

    try:
        return json.loads(counts_file.read_text())
    except FileNotFoundError:
        return {}


def _wait_for(counts_file, timeout):
    """The page counts process 0 writes to ``counts_file`` (polled), or :class:`ReportError` after ``timeout`` s."""
    import time

    waited = time.monotonic()
    while not (counts := _read_counts(counts_file)):
        if time.monotonic() - waited > timeout:
            raise ReportError(f"no page counts from the main process after {timeout:g} s")
        time.sleep(0.01)
    return counts


def _write_counts(counts_file, counts):
    import json

    part = counts_file.with_name(counts_file.name + ".part")
    part.write_text(json.dumps(counts))
    part.replace(counts_file)


def _resolving(imports, beside):
    """The opt-in and the spec folders a report resolves a user's kinds with (in its workers too)."""
    import contextlib

    stack = contextlib.ExitStack()
    stack.enter_context(allow_imports(imports))
    for folder in beside:
        stack.enter_context(modules_beside(folder))
    return stack


def _build_parallel(folders, tmp, title, reproduction, jobs, where=(False, ())):
    """The pages drawn by ``jobs`` processes (this one and ``jobs - 1`` workers), merged in order.  The workers
    start first, and load the folders while this process loads and checks them; they write nothing before
    this process has planned the pages (:func:`_render_part`)."""
    import os
    import uuid

    from joblib import Parallel, delayed
    from pypdf import PdfReader, PdfWriter

    run = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"  # this build's own files, whatever else writes this PDF
    parts = [tmp.with_name(f"{tmp.name}.{run}.{k}.pdf") for k in range(jobs)]
    counts_file = tmp.with_name(f"{tmp.name}.{run}.counts.json")
    owners, mine, told = [], [], []
    # joblib's pool (in a reproduction, the studies' workers, already started): the workers start at once
    futures = Parallel(n_jobs=jobs, backend="loky", return_as="generator")(
        delayed(_render_part)(folders, parts[k], reproduction, jobs, k, counts_file, where=where)
        for k in range(1, jobs))

    def planned(counts, plan):  # the workers read the page counts as soon as they are known
        shares = [_share(jobs, k, counts) for k in range(jobs)]
        owners.extend(next(k for k in range(jobs) if shares[k](i, p)) for i, p in enumerate(plan))
        mine.append(shares[0])
        _write_counts(counts_file, {"first": counts["summary"] + 1 + counts["errata"], "pages": len(plan)})
        told.append(True)

    def select(i, page):
        return mine[0](i, page)

    try:
        try:
            studies, notes = _load(folders)
            _write_pages(_pages(studies, title, notes, reproduction=reproduction, select=select, planned=planned),
                         parts[0])
            list(futures)  # the workers' parts are written
            readers = {k: PdfReader(parts[k]) for k in set(owners)}  # a process without pages wrote none
            writer = PdfWriter()
            taken = [0] * jobs
            for k in owners:
                writer.add_page(readers[k].pages[taken[k]])
                taken[k] += 1
            writer.add_metadata({"/Creator": _METADATA["Creator"]})
            with open(tmp, "wb") as fh:
                writer.write(fh)
        finally:
            if not told:  # failed before the workers were told the counts: they must not wait for them
                _write_counts(counts_file, {"cancel": True})
            try:
                list(futures)  # no worker still writes its part
            except BaseException:  # noqa: BLE001 - the error that matters is the one already raised
                pass
    finally:
        for p in parts + [counts_file, counts_file.with_name(counts_file.name + ".part")]:
            p.unlink(missing_ok=True)


def report_figures(folders, title=None, keys=False, reproduction=None):
    """The report's pages as figures with their footers, in order (for tests and the README's figures).

    Parameters
    ----------
    folders : path or list of paths
        Study output folders.
    title : str, optional
        The title on the summary page.
    keys : bool
        Return ``[(page key, figure)]``; a key names a page independently of its number (``summary``,
        ``paper_a/zero``, ``where_linear_fails/verdict``, ...).
    reproduction : Reproduction, optional
        As for :func:`build_report`.

    Returns
    -------
    list
        The figures (or ``(key, figure)`` pairs).
    """

    studies = [load_study_folder(f) for f in ([folders] if isinstance(folders, (str, Path)) else folders)]
    with style.context():
        out = []
        for key, fig, footer in _pages(studies, title, [], keys=True, reproduction=reproduction):
            _add_footer(fig, footer)
            out.append((key, fig) if keys else fig)
        return out


def _spec_pages(name, spec):
    """A spec as key/value tables; a slightly smaller type when that saves a page (no orphan rows)."""

    rows = key_value_rows(spec)
    title = f"Appendix: spec of {name}"
    pages = fig_key_value_pages(title, rows)
    for size in (7.5, 7.0):
        if len(pages) == 1:
            break
        if fig_key_value_pages(title, rows, fontsize=size, count=True) < len(pages):  # counted, then drawn
            return fig_key_value_pages(title, rows, fontsize=size)
    return pages


def _pages(studies, title, notes, keys=False, reproduction=None, select=None, planned=None):
    """Plan every page, number them, then make each (front matter first: it cites later page numbers).

    ``select(i, page)`` (0-based page index) chooses the pages made (default all); ``planned(counts, plan)``
    receives the front and back matter's page counts and the plan as soon as they are known (the workers of
    :func:`_build_parallel` number their pages with them).
    """

    rep = reproduction if reproduction is not None else reproduction_of(_name(st) for st in studies)
    rows = errata_rows(rep)
    enums = _enums(rows)
    figures = list(rep.figures()) if rep is not None else []
    body = _body(studies, rep, enums)
    first = studies[0]["manifest"]
    header = (f"studies: {', '.join(_name(s) for s in studies)}; run on {first.get('created', '?')}, "
              f"revision {str(first.get('git_revision'))[:12]}" + ("; INCOMPLETE, see the appendix" if notes else ""))
    errata = _errata_pages(rows, enums) if rows else []
    spec_pages = {_name(st): _spec_pages(_name(st), st["spec"]) for st in studies}
    renumber = []  # the summary is made now, to count its pages; its headings get their page numbers below
    summary = _summary_pages(studies, {}, rep, enums, title, header, renumber=renumber)
    counts = {"summary": len(summary),
              "errata": len(errata), "spec": {name: len(figs) for name, figs in spec_pages.items()}}
    # page 1 the verdict, page 2 the contents, then the rest of the summary
    front = [_Page("summary" if i == 0 else f"summary/{i}", "summary: the verdict", None, section="summary")
             for i in range(counts["summary"])]
    front.insert(1, _Page("contents", "contents and the paper's figures", None, section="contents"))
    front += [_Page(f"errata/{i}", "errata of the paper", None, section="errata") for i in range(counts["errata"])]
    back = [_Page("appendix/provenance", "appendix: provenance and versions", None, section="appendix")]
    for name, k in counts["spec"].items():
        back += [_Page(f"appendix/spec/{name}/{i}", f"appendix: spec of {name}", None, section="appendix")
                 for i in range(k)]
    plan = front + body + back
    if planned is not None:
        planned(counts, plan)
    where = {}
    for i, p in enumerate(plan):
        where.setdefault(p.key, i + 1)
    n = len(plan)
    _renumber(renumber, where)
    made = iter(errata)
    summary = iter(summary)
    specs = iter(f for figs in spec_pages.values() for f in figs)
    for i, p in enumerate(plan):
        if select is not None and not select(i, p):
            continue
        if p.section == "summary":
            fig = next(summary)
        elif p.key == "contents":
            fig = _contents_page(plan, where, figures)
        elif p.key.startswith("errata/"):
            fig = next(made)
        elif p.key == "appendix/provenance":

            fig, axes = new_page(1, 1, title="Appendix: provenance and versions", top=0.88, bottom=0.08)
            draw_table(axes[0, 0], _provenance(studies, notes), [0.25, 0.75], header=["", "value"], fontsize=8)
        elif p.key.startswith("appendix/spec/"):
            fig = next(specs)
        else:
            fig = _made(p)
        footer = _footer(p.section, i, n)
        yield (p.key, fig, footer) if keys else (fig, footer)


def _enums(rows):
    """The errata's numbers by key (``E1``, ``E2``, ...), as the study pages cite them."""
    return {key: f"E{i + 1}" for i, (*_, key) in enumerate(rows) if key}


def _body(studies, rep, enums=None):
    """The planned study pages: the reproduction's own (built from the loaded folders), then each study's."""
    enums = _enums(errata_rows(rep)) if enums is None else enums
    body = []
    for st in studies:
        section = _name(st)
        sc = st["scenario"]
        if not sc.empty and "kind" in sc and 0 in st["traces"] and "attacked" in st["traces"][0]:
            body += [replace(p, section=section) for p in _scenario_pages(st, enums)]
        sm = st["summary"]
        if not sm.empty and "threshold" in sm:
            body += [replace(p, section=section) for p in _detector_pages(st)]
    if rep is not None:
        by_name = {_name(st): st for st in studies}
        body = [_Page(key, contents, make, caption=cap, section="reproduction")
                for key, contents, make, cap in rep.pages(by_name)] + body
    return body
