"""Reports are built from stored folders only; same inputs, same bytes; bad folders exit 2."""

import re
from pathlib import Path

import pandas as pd
import pytest

from rzda_compare.cli import main
from rzda_compare.four_tank.paper import BEHNIA2025
from rzda_compare.report import ReportError, build_report, errata_rows, report_figures
from rzda_compare.study import run_study

STUDIES = Path(__file__).resolve().parent.parent / "studies"


def _pages(pdf):
    return len(re.findall(rb"/Type /Page\b(?!s)", Path(pdf).read_bytes()))


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("smoke")
    run_study(STUDIES / "smoke.toml", out, progress="none")
    return out


@pytest.fixture(scope="module")
def paper_a(tmp_path_factory):
    from rzda_compare.spec import read_spec_file

    raw = read_spec_file(STUDIES / "paper_a.toml")
    raw["sim"]["Ts"] = 1.0
    out = tmp_path_factory.mktemp("paper_a")
    run_study(raw, out, progress="none")
    return out


def _titles(figs):
    return [f.texts[0].get_text() for f in figs]


def test_a_swept_study_report_has_front_matter_results_and_an_appendix(smoke, tmp_path):
    pdf = build_report(smoke, tmp_path / "r.pdf")
    titles = _titles(report_figures(smoke))
    assert _pages(pdf) == len(titles)
    # summary, contents; against noise.noise_std, the verdict map; provenance, the spec.  No errata: smoke
    # belongs to no paper's reproduction
    assert titles[0] == "rzda-compare report" and titles[1].startswith("Contents")
    assert not any(t.startswith("Errata") for t in titles)
    assert titles[2] == "smoke: against noise standard deviation [cm]"
    assert titles[3] == "smoke: where each detector holds"
    assert titles[-2] == "Appendix: provenance and versions" and titles[-1] == "Appendix: spec of smoke"
    data = pdf.read_bytes()
    assert b"/CreationDate" not in data and b"rzda-compare" in data


def test_the_same_folder_gives_the_same_bytes(smoke, tmp_path):
    a = build_report(smoke, tmp_path / "a.pdf").read_bytes()
    b = build_report(smoke, tmp_path / "b.pdf").read_bytes()
    assert a == b


@pytest.mark.slow
def test_a_scenario_report_gives_the_same_bytes_every_time(paper_a, smoke, tmp_path):
    a = build_report([paper_a, smoke], tmp_path / "a.pdf").read_bytes()
    assert build_report([paper_a, smoke], tmp_path / "b.pdf").read_bytes() == a


@pytest.mark.slow
def test_pages_drawn_by_two_processes_are_the_pages_of_one(paper_a, smoke, tmp_path):
    from pypdf import PdfReader

    one = PdfReader(build_report([paper_a, smoke], tmp_path / "one.pdf"))
    two_path = build_report([paper_a, smoke], tmp_path / "two.pdf", jobs=2)
    two = PdfReader(two_path)
    assert len(two.pages) == len(one.pages) > 10
    for i, (a, b) in enumerate(zip(one.pages, two.pages, strict=True)):
        assert a.extract_text() == b.extract_text(), f"page {i + 1}"
        assert a.mediabox == b.mediabox
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # no part left behind
    assert build_report(smoke, tmp_path / "a.pdf", jobs=2).read_bytes() == \
        build_report(smoke, tmp_path / "b.pdf", jobs=2).read_bytes()  # the same bytes every time


@pytest.mark.slow
def test_more_processes_than_study_pages_to_share_give_the_same_pages(smoke, tmp_path, monkeypatch):
    from pypdf import PdfReader

    from rzda_compare.study import workers

    monkeypatch.setattr(workers, "usable_cores", lambda: 4)  # four processes allowed on any machine

    one = PdfReader(build_report(smoke, tmp_path / "one.pdf"))
    many = PdfReader(build_report(smoke, tmp_path / "many.pdf", jobs=4))  # the last worker has no turn
    assert [p.extract_text() for p in many.pages] == [p.extract_text() for p in one.pages]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["many.pdf", "one.pdf"]


def test_a_report_that_fails_before_its_plan_stops_its_workers_and_leaves_nothing(smoke, tmp_path, monkeypatch):
    import rzda_compare.report.build as build

    def broken(*args, **kwargs):
        raise RuntimeError("the summary cannot be drawn")

    monkeypatch.setattr(build, "_summary_pages", broken)  # in this process only: the worker makes its pages
    with pytest.raises(RuntimeError, match="summary cannot be drawn"):
        build_report(smoke, tmp_path / "r.pdf", jobs=2)
    assert not list(tmp_path.iterdir())  # no report, no part, no page counts


def test_a_paper_scenario_gets_its_figures(paper_a, smoke, tmp_path):
    pdf = build_report([paper_a, smoke], tmp_path / "both.pdf")
    titles = _titles(report_figures([paper_a, smoke]))
    assert _pages(pdf) == len(titles)
    assert [t for t in titles if t.startswith("paper_a")] == [
        "paper_a: measured indices", "paper_a: outputs and plant inputs", "paper_a: residuals of the paper's detector",
        "paper_a: zero dynamics and unmeasured states", "paper_a: recovery signal against the attack",
        "paper_a: attack success rate gamma per recovery"]
    assert (paper_a / "traces").is_dir() and not list((paper_a / "report.pdf").parent.glob("report.pdf"))


def _cells(fig):
    return [[c.get_text().get_text().replace("\n", " ") for (r, k), c in sorted(t.get_celld().items()) if r == row]
            for ax in fig.axes for t in ax.tables for row in sorted({r for r, _ in t.get_celld()})]


def test_the_summary_is_read_from_the_tables_and_the_figure_map_points_at_the_pages(paper_a):
    from rzda_compare.style import fmt

    figs = report_figures([paper_a])
    sc = pd.read_csv(paper_a / "scenario.csv")
    rows = _cells(figs[0])
    det = next(r for r in rows if r[1] == "detection time, median")
    assert det[2] == "0 s" and det[3] == f"{fmt(sc[sc.kind == 'attacked'].detection_time.median())} s"
    assert "(E4, E8)" in det[4]  # the reason points at the errata by number
    lit = next(r for r in rows if r[1] == "gamma, NN recovery, literal (as printed)")
    assert lit[3].startswith(fmt(sc[sc.kind == "recovery_literal"].gamma.mean()))
    fmap = {r[0]: r[2] for r in _cells(figs[1]) if r[0].startswith("Fig.")}
    titles = _titles(figs)
    assert titles[int(fmap["Fig. 5"]) - 1] == "paper_a: residuals of the paper's detector"
    assert titles[int(fmap["Fig. 8"]) - 1] == "paper_a: zero dynamics and unmeasured states"
    assert fmap["Fig. 1"] == "not a plot of data" and fmap["Fig. 12"] == "not in this report"
    errata = _cells(figs[2])
    assert [r[0] for r in errata[1:]] == [f"E{i}" for i in range(1, 9)]


def test_the_residual_page_marks_the_alarm_the_table_reports(paper_a):
    figs = report_figures([paper_a])
    page = next(f for f in figs if f.texts[0].get_text() == "paper_a: residuals of the paper's detector")
    sc = pd.read_csv(paper_a / "scenario.csv")
    t = 700.0 + float(sc[sc.kind == "attacked"].detection_time.iloc[0])
    labels = [x.get_text() for leg in page.legends for x in leg.get_texts()]
    assert f"alarm at {t:.1f} s ({t - 700.0:.1f} s after onset)" in labels


def test_errata_evidence_is_computed():
    rows = dict((r[0], r[1:]) for r in errata_rows(BEHNIA2025))
    assert "+0.0285 1/s" in rows["PI on y - r"][0]
    assert "(1.98, -2.80) V" in rows["Theorem 1: residual -> 0 without attack"][0]


def test_report_of_a_folder_without_results_exits_2(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "no study results here (manifest.json is missing)" in capsys.readouterr().err
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    assert "no such folder" in capsys.readouterr().err
    assert not (tmp_path / "empty" / "report.pdf").exists()


def test_report_of_a_table_missing_columns_exits_2(smoke, tmp_path, capsys, unrecorded):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(smoke, bad)
    unrecorded(bad)  # a folder without checksums: the columns are checked
    pd.read_csv(bad / "results.csv").drop(columns=["max_early"]).to_csv(bad / "results.csv", index=False)
    assert main(["report", str(bad)]) == 2
    assert "results.csv: is missing column(s) ['max_early']" in capsys.readouterr().err
    with pytest.raises(ReportError):
        build_report(bad)
    out = tmp_path / "out"
    out.mkdir()
    with pytest.raises(ReportError, match="max_early"):  # the workers had started: they write nothing either
        build_report(bad, out / "r.pdf", jobs=2)
    assert not list(out.iterdir())


def test_a_folder_written_before_the_intervals_still_gives_a_report(smoke, tmp_path, unrecorded):
    import shutil

    old = tmp_path / "old"
    shutil.copytree(smoke, old)
    unrecorded(old)  # written before the cases recorded their checksums
    for p in [old / "summary.csv", *old.glob("cases/*/summary.csv")]:
        t = pd.read_csv(p)
        added = [c for c in t.columns if c.endswith(("_lo", "_hi")) or c == "calibration_note"]
        # far, far_calibration, detected, late, missed, pre_onset, missed_or_late, coincident, delay_median,
        # auc, auc_early, attack_success_rate, margin_median (the four-tank has a failure event),
        # excursion_at_alarm_median, excursion_max_median, far_per_hour, mtbfa_hours; the note
        assert len(added) == 35, p
        t.drop(columns=added).to_csv(p, index=False)
    assert _pages(build_report(old, tmp_path / "old.pdf")) == _pages(build_report(smoke, tmp_path / "new.pdf"))


def test_a_report_averages_no_bounds_into_error_bars(tmp_path):
    from rzda_compare.report.study_pages import _detector_pages

    rows = [{"case": i, "detector": d, "status": "ok", "x.a": a, "x.b": b, "threshold": 1.0, "target_far": 0.01,
             "far": 0.0, "far_lo": 0.0, "far_hi": 0.04, "missed_rate": 0.0, "missed_rate_lo": 0.0,
             "missed_rate_hi": 0.04, "delay_median": 30.0, "delay_median_lo": 28.0, "delay_median_hi": 33.0,
             "auc_early": 1.0, "auc_early_lo": 1.0, "auc_early_hi": 1.0}
            for i, (a, b, d) in enumerate((a, b, d) for a in (1.0, 2.0) for b in (0.0, 0.1) for d in ("p", "q"))]
    from rzda_compare.spec import load_study

    case0 = load_study(Path(__file__).parents[1] / "studies" / "smoke.toml")[1][0]["spec"]
    st = {"manifest": {"spec_name": "two"}, "folder": tmp_path, "spec": {}, "case0": case0, "traces": {},
          "scenario": pd.DataFrame(), "summary": pd.DataFrame(rows), "results": pd.DataFrame()}
    figs = [p.make() for p in _detector_pages(st)]
    # against x.a, against x.b (each the mean over the other), the heatmap, the verdict map, the delays
    assert len(figs) == 5
    for fig in figs[:2]:  # a mean of bounds is no interval of the mean: no error bar, no caption saying so
        assert not any(c.lines[2] for ax in fig.axes for c in ax.containers if hasattr(c, "lines"))
        assert not any("error bars" in t.get_text() for t in fig.texts)


def _damaged(smoke, tmp_path, how):
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(smoke, bad)
    how(bad)
    return bad


@pytest.mark.parametrize("name", ["results", "summary"])
@pytest.mark.parametrize("how, message", [
    (lambda p: p.write_bytes(p.read_bytes()[: len(p.read_bytes()) // 2]), "is cut short"),
    (lambda p: p.write_bytes(b""), "is empty (0 bytes"),
    (lambda p: p.write_text(p.read_text().splitlines()[0] + "\n"), "has 0 row(s) but the finished cases wrote"),
    (lambda p: p.write_text("\n".join(p.read_text().splitlines()[:3]) + "\n"), "has 2 row(s) but"),
], ids=["truncated", "empty", "header-only", "rows-lost"])
@pytest.mark.parametrize("recorded", [True, False])
def test_report_on_a_damaged_table_exits_2_naming_the_file(smoke, tmp_path, capsys, unrecorded, name, how, message,
                                                           recorded):
    """The manifest's checksum of the table catches any damage; a folder without checksums is read and checked."""
    bad = _damaged(smoke, tmp_path, lambda d: how((d if recorded else unrecorded(d)) / f"{name}.csv"))
    assert main(["report", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    said = "differs from what the run wrote (its checksum in the manifest does not match" if recorded else message
    assert err.startswith(f"rzda: error: {bad / (name + '.csv')}: ") and said in err
    assert not (bad / "report.pdf").exists()


def test_a_plausible_value_edited_in_a_table_is_refused_and_a_run_rewrites_it(smoke, tmp_path, capsys):
    """A number changed inside ``results.csv`` keeps every row and column: only the manifest's checksum sees it;
    ``rzda run`` again rewrites the table from the verified case files, to the same bytes."""
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(smoke, bad)
    before = (bad / "results.csv").read_bytes()
    t = pd.read_csv(bad / "results.csv")
    row = t["max_window"].first_valid_index()
    t.loc[row, "max_window"] *= 1.01
    t.to_csv(bad / "results.csv", index=False)
    assert (bad / "results.csv").read_bytes() != before
    assert main(["report", str(bad)]) == 2
    assert "results.csv: differs from what the run wrote" in capsys.readouterr().err
    assert main(["run", str(STUDIES / "smoke.toml"), "--out", str(bad), "--quiet"]) == 0
    assert (bad / "results.csv").read_bytes() == before


@pytest.mark.parametrize("how, file, message", [
    (lambda d: (d / "manifest.json").write_text('{"cases": [{"ca'), "manifest.json", "cannot be read"),
    (lambda d: (d / "manifest.json").write_text("[1, 2]"), "manifest.json", "is not a JSON object"),
    (lambda d: (d / "manifest.json").write_text('{"cases": [{"case": 0}]}'), "manifest.json", "damaged"),
    (lambda d: (d / "spec.json").write_text("{"), "spec.json", "cannot be read"),
], ids=["manifest-cut", "manifest-list", "manifest-cases", "spec-cut"])
def test_report_on_a_damaged_manifest_exits_2_naming_the_file(smoke, tmp_path, capsys, how, file, message):
    bad = _damaged(smoke, tmp_path, how)
    assert main(["report", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"rzda: error: {bad / file}: ") and message in err and len(err.splitlines()) == 1


@pytest.mark.parametrize("recorded", [True, False])
def test_report_on_a_truncated_trace_exits_2_naming_the_file(paper_a, tmp_path, capsys, unrecorded, recorded):
    """A case's record catches a cut trace before it is read; a folder without records, when it is read."""
    import shutil

    bad = tmp_path / "bad"
    shutil.copytree(paper_a, bad)
    trace = sorted((bad / "traces").rglob("*.npz"))[0]
    trace.write_bytes(trace.read_bytes()[:200])
    if not recorded:
        unrecorded(bad)
    assert main(["report", str(bad)]) == 2
    err = capsys.readouterr().err.strip()
    said = "differs from what the case wrote (its checksum does not match" if recorded else "cannot be read as a trace"
    assert err.startswith(f"rzda: error: {trace}: {said}") and len(err.splitlines()) == 1


def test_a_trace_damaged_inside_is_an_error_naming_it_and_leaves_nothing(paper_a, tmp_path, capsys, unrecorded):
    """A trace is read when a page draws it: a damaged entry (its directory intact) is a one-line error then,
    and no part of the report is left."""
    import shutil
    import zipfile

    bad = tmp_path / "bad"
    shutil.copytree(paper_a, bad)
    trace = bad / "traces" / sorted(p.name for p in (bad / "traces").iterdir())[0] / "attacked.npz"
    with zipfile.ZipFile(trace) as zf:
        info = zf.getinfo("y.npy")
    data = bytearray(trace.read_bytes())
    start = info.header_offset + 30 + len(info.filename) + len(info.extra)  # the entry's data, after its header
    data[start + info.compress_size // 2] ^= 0xFF
    trace.write_bytes(bytes(data))
    unrecorded(bad)  # no record: the damage is met when a page reads the trace
    assert main(["report", str(bad), "--pdf", str(tmp_path / "r.pdf")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"rzda: error: {trace}: cannot be read as a trace") and len(err.splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad"]


def test_report_pdf_pointing_at_a_folder_exits_2(smoke, tmp_path, capsys):
    assert main(["report", str(smoke), "--pdf", str(tmp_path)]) == 2
    assert f"--pdf {tmp_path}: is a folder" in capsys.readouterr().err
    assert main(["report", str(smoke), "--pdf", str(tmp_path / "no" / "r.pdf")]) == 2
    assert "does not exist" in capsys.readouterr().err


@pytest.mark.slow
def test_rzda_reproduce_quick_writes_one_pdf_with_no_text_outside_its_box(tmp_path, capsys):
    from rzda_compare.layout import text_outside

    out = tmp_path / "repro"
    assert main(["reproduce", "--out", str(out), "--quick", "--quiet"]) == 0
    for name in ("paper_a", "paper_a_printed", "paper_b", "paper_c", "paper_d", "detectors_at_design_point",
                 "operating_points", "references", "noise", "where_linear_fails"):
        assert (out / name / "summary.csv").exists()
    assert pd.read_csv(out / "scenario.csv").scenario.nunique() == 5  # the four scenarios and the printed attack
    figs = report_figures([out / n for n in BEHNIA2025.studies],
                          title="rzda-compare: reproduction of Behnia et al. (2025)")
    assert _pages(out / "report.pdf") == len(figs) > 40
    problems = [f"page {i + 1} ({f.texts[0].get_text()}): {p}" for i, f in enumerate(figs) for p in text_outside(f)]
    assert problems == []
    assert figs[1].texts[0].get_text().startswith("Contents")  # the contents on page 2
    n_front = 2 + sum(1 for f in figs[2:7] if "summary (continued)" in f.texts[0].get_text())
    front = [r for f in figs[:n_front] for r in _cells(f)]
    assert any(r[0] == "detector" and r[1].startswith("calibration") for r in front)  # the verdict table
    assert any(r[:1] == ["scenario"] and "claim" in r for r in front)  # the paper's claims, scored
    from matplotlib.text import Text

    page1 = " ".join(t.get_text() for t in figs[0].findobj(Text)) + " ".join(c for r in _cells(figs[0]) for c in r)
    assert "The verdict in a minute" in page1 and "passes most" in page1 and "passes in" in page1
    # every AUC interval of every study contains its estimate (twin pairs left out of both)
    for name in BEHNIA2025.studies:
        if (out / name / "summary.csv").stat().st_size <= 1:  # a scenario study: no detector table
            continue
        sm = pd.read_csv(out / name / "summary.csv")
        for col in ("auc", "auc_early"):
            ok = sm[sm[f"{col}_lo"].notna()]
            assert ((ok[f"{col}_lo"] <= ok[col] + 1e-12) & (ok[col] <= ok[f"{col}_hi"] + 1e-12)).all(), (name, col)


def test_report_on_an_unfinished_study_says_so(smoke, tmp_path, capsys):
    import shutil

    bad = tmp_path / "half"
    shutil.copytree(smoke, bad)
    case = sorted((bad / "cases").iterdir())[1]
    shutil.rmtree(case)  # the second case never finished
    from rzda_compare.study.cases import expand_cases
    from rzda_compare.study.combine import combine

    combine(bad, expand_cases(STUDIES / "smoke.toml")[1])
    assert main(["report", str(bad)]) == 0
    err = capsys.readouterr().err
    assert f"rzda: warning: {bad}: 1 of 2 case(s) finished; the report shows those only" in err


def test_a_scenario_study_sweeping_the_onset_gets_a_report(tmp_path):
    """The scenario pages draw the first case: every swept field at its first value."""
    from rzda_compare.report import build_report
    from rzda_compare.spec import read_spec_file

    raw = read_spec_file(STUDIES / "paper_a.toml")
    raw["sim"].update({"Ts": 1.0, "horizon": 1000.0})
    raw["attack"].update({"onset": [700.0, 720.0], "end": 900.0})
    raw["mitigators"] = raw["mitigators"][:1]
    out = tmp_path / "onsets"
    run_study(raw, out, progress="none")
    pdf = build_report(out, tmp_path / "r.pdf")
    assert _pages(pdf) > 3


def test_a_folder_a_run_is_writing_to_is_reported_only_when_the_run_has_ended(smoke, tmp_path):
    from rzda_compare.report import ReportError
    from rzda_compare.study.lock import FolderLock, writer_of

    with FolderLock(smoke):
        assert writer_of(smoke).startswith("pid ")
        with pytest.raises(ReportError, match=r"a study is running in this folder \(pid \d+\); its tables are not"):
            build_report(smoke, tmp_path / "r.pdf")
    assert writer_of(smoke) is None and not (tmp_path / "r.pdf").exists()


def test_a_verdict_map_of_many_conditions_gets_one_page_per_calibration_policy(smoke):
    """More than MAP_CASES conditions on one map are unreadable at screen size: one map per policy instead, the
    first keeping the key the summary cites."""
    from rzda_compare.report.folders import load_study_folder
    from rzda_compare.report.study_pages import MAP_CASES, _detector_pages

    st = load_study_folder(smoke)
    one = st["summary"][st["summary"]["case"] == st["summary"]["case"].min()]
    n = MAP_CASES // 2 + 1  # per policy: two policies hold more than MAP_CASES conditions
    rows = [one.assign(case=2 * k + p, **{"noise.noise_std": 0.01 * k, "calibration.policy": pol})
            for k in range(n) for p, pol in enumerate(("per_case", "commissioned"))]
    st = {**st, "summary": pd.concat(rows, ignore_index=True), "tradeoff": pd.DataFrame()}
    pages = {p.key: p for p in _detector_pages(st)}
    name = st["spec"]["name"]
    assert {f"{name}/verdict", f"{name}/verdict:commissioned", f"{name}/delays",
            f"{name}/delays:commissioned"} <= set(pages)
    fig = pages[f"{name}/verdict:commissioned"].make()
    assert "calibration commissioned" in fig.texts[0].get_text()
    st["summary"] = st["summary"][st["summary"]["case"] < MAP_CASES]  # few enough: one map
    keys = [p.key for p in _detector_pages(st)]
    assert f"{name}/verdict" in keys and not any(k.startswith(f"{name}/verdict:") for k in keys)
