"""The README's Python example runs as printed."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parent.parent / "README.md"


def test_the_python_api_example_runs():
    text = README.read_text()
    section = text[text.index("### Python API"):]
    code = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    scope = {}
    exec(compile(code, "README.md", "exec"), scope)  # noqa: S102  (the README's own example)
    tr = scope["trace"]
    assert tr.n_runs == 2 and abs(tr.x - 1.117).max() < 0.2 and float(np.ptp(tr.signal("cA"))) > 1.0


def test_the_readme_results_are_the_tables():
    """Every generated block of the README says what docs/results/ (the study tables) give, through the verdict."""
    import importlib.util

    path = README.parent / "docs" / "readme_results.py"
    spec = importlib.util.spec_from_file_location("readme_results", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    text = README.read_text()
    blocks = re.findall(r"<!-- results:(\w+) -->\n(.*?)<!-- /results:\1 -->", text, re.S)
    assert {name for name, _ in blocks} == set(mod.BLOCKS)  # every block is in the README
    assert all(body.strip() for _, body in blocks), "a results block is empty: run python docs/readme_results.py"
    assert mod.render(text) == text, "README.md differs from docs/results/: run python docs/readme_results.py"
