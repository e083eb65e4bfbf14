"""Layout checks: texts stick out of nothing, and spec tables read back exactly, page after page."""

import tomllib
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure

from rzda_compare.layout import fig_key_value_pages, key_value_rows, text_outside

STUDIES = sorted((Path(__file__).resolve().parents[1] / "studies").glob("*.toml"))


def _squash(s):
    return "".join(s.split())  # wrapping only inserts line breaks


def _read_back(pages):
    """Rows (section, key, value) as typeset, sections filled in; checks where sections are printed."""
    rows = []
    for page in pages:
        (ax,) = page.axes
        (table,) = ax.tables
        cells = table.get_celld()
        assert [cells[0, c].get_text().get_text() for c in range(3)] == ["section", "field", "value"]
        n = max(r for r, _ in cells)
        for r in range(1, n + 1):
            sec, key, val = (cells[r, c].get_text().get_text() for c in range(3))
            if r > 1 and sec == "":
                sec = rows[-1][0]
            elif r > 1:
                assert sec != rows[-1][0], "section printed again within a page"
            rows.append((sec, key, val))
    return rows


def _assert_pages_match(pages, rows, title):
    assert [_squash(x) for r in _read_back(pages) for x in r] == [_squash(x) for r in rows for x in r]
    assert pages[0].texts[0].get_text().replace("\n", " ") == title
    for page in pages[1:]:
        assert page.texts[0].get_text().replace("\n", " ") == f"{title} (continued)"
    for page in pages:
        assert text_outside(page) == []
        for cell in page.axes[0].tables[0].get_celld().values():  # the bottom 8 % stays free
            assert cell.get_window_extent(page.canvas.get_renderer()).y0 >= 0.08 * page.bbox.height - 1e-6


def _clean_figure():
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot()
    ax.plot([0, 1, 2], [1, 0, 2], label="residual")
    ax.set(title="Residual", xlabel="time [s]", ylabel="r [cm]")
    ax.legend(loc="upper left")
    ax.table(cellText=[["a", "1"], ["b", "2"]], colWidths=[0.15, 0.15], loc="upper right")
    ax.annotate("peak", xy=(2, 2), xytext=(1.5, 1.5), arrowprops={"arrowstyle": "->"})
    return fig


def test_clean_figure_has_no_problems():
    assert text_outside(_clean_figure()) == []


def test_figure_text_partly_outside_is_flagged():
    fig = _clean_figure()
    fig.text(0.95, 0.5, "a long sentence that cannot possibly fit in the last five percent")
    fig.text(-0.05, 0.2, "left\nside")
    problems = text_outside(fig)
    assert len(problems) == 2
    assert problems[0].startswith("'a long sentence that cannot possibly fit in the la' sticks out of the figure by ")
    assert problems[0].endswith(" px on the right")
    assert float(problems[0].split(" by ")[1].split()[0]) > 50
    assert problems[1].startswith("'left / side' sticks out of the figure by ") and problems[1].endswith("on the left")


def test_table_cell_text_wider_than_its_cell_is_flagged():
    fig = Figure(figsize=(6, 4))
    ax = fig.add_subplot()
    table = ax.table(cellText=[["threshold [scaled residual], calibrated", "x"]], colWidths=[0.2, 0.2],
                     cellLoc="left", loc="center")
    table.auto_set_font_size(False)  # else matplotlib shrinks the font until the text fits
    table.set_fontsize(10)
    (problem,) = text_outside(fig)
    assert problem.startswith("'threshold [scaled residual], calibrated' sticks out of its table cell by ")
    assert problem.endswith(" px on the right")


def test_undrawn_texts_are_ignored():
    fig = _clean_figure()
    fig.text(1.5, 0.5, "hidden").set_visible(False)
    ax = fig.axes[0]
    legend = ax.legend(["outside"], bbox_to_anchor=(2.0, 1.0))
    legend.set_visible(False)  # its texts are visible, their ancestor is not
    ax.set_xticks([-5, 0, 5, 10, 20])  # a fixed tick far outside the view limits: its label is not drawn
    ax.set_xlim(0, 10)
    assert ax.xaxis.get_majorticklabels()[-1].get_text() == "20"
    assert text_outside(fig) == []


def test_key_value_rows():
    spec = {"name": "paper_a", "plant": {"kind": "four_tank", "true": "P+"},
            "mitigators": [{"kind": "nn_recovery", "params": {"variant": "literal", "lam": 1.0}},
                           {"kind": "nn_recovery", "label": "b"}],
            "sim": {"Ts": 0.25}, "reference": {"kind": "steps", "levels": [5.0, 3.7]}}
    assert key_value_rows(spec) == [
        ("", "name", "paper_a"),
        ("plant", "kind", "four_tank"), ("plant", "true", "P+"),
        ("mitigators 1", "kind", "nn_recovery"), ("mitigators 1", "params.variant", "literal"),
        ("mitigators 1", "params.lam", "1.0"),
        ("mitigators 2", "kind", "nn_recovery"), ("mitigators 2", "label", "b"),
        ("sim", "Ts", "0.25"),
        ("reference", "kind", "steps"), ("reference", "levels", "5.0, 3.7"),
    ]


def test_key_value_rows_values():
    spec = {"a": {"flag": True, "off": False, "tiny": 0.00027, "big": 1200.0, "n": 10, "steps": [10, 5, 2],
                  "grid": [[1, 2], [3]], "empty": [], "none": {}, "runs": [{"seed": 1}, {"seed": 2}]},
            "description": "top-level scalars come first"}
    assert key_value_rows(spec) == [
        ("", "description", "top-level scalars come first"),
        ("a", "flag", "true"), ("a", "off", "false"), ("a", "tiny", "0.00027"), ("a", "big", "1200.0"),
        ("a", "n", "10"), ("a", "steps", "10, 5, 2"), ("a", "grid", "[1, 2], [3]"), ("a", "empty", "[]"),
        ("a", "none", "{}"), ("a", "runs[1].seed", "1"), ("a", "runs[2].seed", "2"),
    ]


@pytest.fixture(scope="module")
def long_spec():
    rng = np.random.default_rng(0)
    words = ["residual", "threshold", "calibrated", "nominal", "observer", "drift", "x", "0.05", "(eq. 2)"]

    def value(j):
        if j % 4 == 0:  # about 400 characters of words
            text = ""
            while len(text) < 400:
                text += rng.choice(words) + " "
            return text.strip()
        return "/very/long/path/without/any/spaces/" * 4 if j % 9 == 1 else float(rng.uniform(0, 2000))

    return {"name": "long", "description": "a spec with 150 rows",
            **{f"section_{i}": {f"key_{j}": value(10 * i + j) for j in range(10)} for i in range(15)}}


def test_pages_of_a_long_spec(long_spec):
    rows = key_value_rows(long_spec)
    assert len(rows) == 152 and max(len(v) for _, _, v in rows) >= 400
    before = plt.get_fignums()
    pages = fig_key_value_pages("Study spec: long", rows)
    assert plt.get_fignums() == before  # not made with pyplot
    assert len(pages) >= 3
    _assert_pages_match(pages, rows, "Study spec: long")


def test_rows_per_page_and_determinism(long_spec):
    rows = key_value_rows(long_spec)[:40]
    pages = fig_key_value_pages("short pages", rows, rows_per_page=7, fontsize=9)
    assert [len(p.axes[0].tables[0].get_celld()) // 3 - 1 for p in pages] == [7, 7, 7, 7, 7, 5]
    _assert_pages_match(pages, rows, "short pages")
    again = fig_key_value_pages("short pages", rows, rows_per_page=7, fontsize=9)
    from rzda_compare import style

    with style.context():  # both drawn as the report draws them (text_outside above drew the first so)
        for a, b in zip(pages, again, strict=True):
            a.canvas.draw()
            b.canvas.draw()
            assert np.array_equal(np.asarray(a.canvas.buffer_rgba()), np.asarray(b.canvas.buffer_rgba()))


def test_a_title_too_long_for_one_line_is_wrapped():
    title = "A very long title " * 12
    pages = fig_key_value_pages(title.strip(), [("s", "k", "v")], page=(8.27, 11.69))
    assert "\n" in pages[0].texts[0].get_text()
    _assert_pages_match(pages, [("s", "k", "v")], title.strip())


@pytest.mark.parametrize("path", STUDIES, ids=lambda p: p.stem)
def test_pages_of_the_study_specs(path):
    with path.open("rb") as f:
        rows = key_value_rows(tomllib.load(f))
    pages = fig_key_value_pages(f"Study spec: {path.name}", rows)
    _assert_pages_match(pages, rows, f"Study spec: {path.name}")
