"""Build hook: record the source revision in the built package.

``rzda_compare.study.store`` writes the revision into every study's manifest and the report's title
page.  From a git checkout it asks git; an installed copy (``pip install .``, a wheel) has no ``.git``,
so the build writes ``rzda_compare/_revision.txt`` from the checkout it was built from.  Everything else
is in ``pyproject.toml``.
"""

import subprocess
from pathlib import Path

from setuptools import setup
from setuptools.command.build_py import build_py

HERE = Path(__file__).resolve().parent


def _revision():
    try:
        rev = subprocess.run(["git", "-C", str(HERE), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=10)
        if rev.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(HERE), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return rev.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        return None


def write_revision(build_lib):
    """Write ``<build_lib>/rzda_compare/_revision.txt``; returns the revision (``None``: none known)."""
    rev = _revision()
    src = HERE / "rzda_compare" / "_revision.txt"  # an sdist carries the file its checkout wrote
    if rev is None and src.exists():
        rev = src.read_text().strip()
    if rev:
        target = Path(build_lib) / "rzda_compare" / "_revision.txt"
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(rev + "\n")
    return rev


class BuildWithRevision(build_py):
    def run(self):
        super().run()
        write_revision(self.build_lib)


if __name__ == "__main__":
    setup(cmdclass={"build_py": BuildWithRevision})
