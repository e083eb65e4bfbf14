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
