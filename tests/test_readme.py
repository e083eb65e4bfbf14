"""The README's Python example runs as printed."""

import re
from pathlib import Path

import numpy as np
import pytest

README = Path(__file__).resolve().parent.parent / "README.md"


def test_the_python_api_example_runs():
    text = README.read_text()
    section = text[text.index("### Python API"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)  # noqa: S102  (the README's own example)
    tr = scope["trace"]
    assert tr.n_runs == 2 and abs(tr.x - 1.117).max() < 0.2 and float(np.ptp(tr.signal("cA"))) > 1.0


@pytest.mark.slow
def test_the_readme_results_are_the_tables():
    """Every generated block of the README says what docs/results/ (the study tables) give, through the verdict."""
    import importlib.util

    path = README.parent / "docs" / "readme_results.py"
    spec = importlib.util.spec_from_file_location("readme_results", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    names = set()
    for page in mod.PAGES:
        text = page.read_text()
        blocks = re.findall(r"<!-- results:(\w+) -->\n(.*?)<!-- /results:\1 -->", text, re.S)
        names |= {name for name, _ in blocks}
        assert all(body.strip() for _, body in blocks), f"a results block of {page.name} is empty: run python " \
            "docs/readme_results.py"
        assert mod.render(text) == text, f"{page.name} differs from docs/results/: run python docs/readme_results.py"
    assert names == set(mod.BLOCKS)  # every block is on a page
    assert "<!-- results:summary -->" in README.read_text()  # the README states the verdict


def test_the_readmes_verdict_is_read_in_a_minute():
    """The README's results section: at most five numbered lines before the tables, under 600 words (a word:
    a run of characters holding a letter or a digit, so a table's bars are not words)."""
    text = README.read_text()
    section = text[text.index("## What it found"):]
    section = section[:section.index("\n## ", 3)]
    assert len(re.findall(r"[A-Za-z0-9][^ |]*", section)) < 600
    block = section[section.index("<!-- results:summary -->"):]
    before_tables = block[:block.index("\n|")]
    assert len(re.findall(r"^\d+\. ", before_tables, re.M)) <= 5


def test_a_number_reads_the_same_in_the_terminal_and_the_readme():
    """35.25 s (a median of two quarter-second samples) is 35.3 in both: halves round away from zero as printed."""
    import importlib.util
    import io

    import pandas as pd

    from rzda_compare.cli.tables import _print_detection

    path = README.parent / "docs" / "readme_results.py"
    spec = importlib.util.spec_from_file_location("readme_results", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    row = {"case": 0, "detector": "d", "status": "ok", "threshold": 1.0, "target_far": 0.01, "far": 0.0,
           "missed_rate": 0.0, "delay_median": 35.25, "delay_median_lo": 34.25, "delay_median_hi": 36.75,
           "auc": 1.0, "auc_early": 1.0, "information": "u_p, y"}
    out = io.StringIO()
    _print_detection("s", pd.DataFrame([row]), out=out)
    assert " 35.3 " in out.getvalue() and "[34.3,36.8]" in out.getvalue()
    assert mod._ci(row, "delay_median", unit=" s") == "35.3 s [34.3, 36.8]"


def test_the_hand_written_numbers_of_the_results_page_are_the_tables():
    """The naive-baseline table of docs/results.md is written by hand: its early AUC at 0.5 cm is the stored
    noise study's."""
    import pandas as pd

    text = (README.parent / "docs" / "results.md").read_text()
    s = pd.read_csv(README.parent / "docs" / "results" / "noise" / "summary.csv")
    row = s[(s["noise.noise_std"] == 0.5) & (s["detector"] == "nominal_residual")].iloc[0]
    assert f"early AUC {row['auc_early']:.3f} against" in text
    assert "not built yet" not in text
