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
    assert "<!-- results:verdict -->" in README.read_text()  # the README states the verdict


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
