"""A corpus of bad study specs (``tests/bad_specs/*.toml``): each must be refused before anything runs.

Every file is a small valid spec with exactly one thing wrong.  Its first lines are comments::

    # expect: <text the error line must contain, normally the field path>
    # expect: <more text>                         (optional; all must appear)
    # why: <one line>

A spec is first given to the validation alone (:func:`rzda_compare.study.expand_cases`).  When
validation accepts it the test fails at once, without calling ``rzda run``: an accepted spec
would start simulating (and the resource specs would exhaust memory or run for days).  Only
specs that validation refuses go through ``rzda run``, which must exit with status 2, write no
output folder, and print exactly one line ``rzda: error: <field.path>: <reason>``.  Everything
runs in a temporary working directory, so a spec that managed to run a command (``touch
SENTINEL``) would leave its file there.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from rzda_compare.cli import main
from rzda_compare.study import expand_cases

BAD = Path(__file__).parent / "bad_specs"
FILES = sorted(BAD.glob("*.toml"))
CATEGORIES = ("syntax", "unknown", "type", "nan", "inf", "range", "physics", "timing", "resource", "security",
              "sweep", "component")


def _header(path):
    """``(expects, why)`` from the file's leading comment lines (read as bytes: some files are not UTF-8)."""
    expects, why = [], None
    for line in path.read_bytes().decode("utf-8", "replace").splitlines():
        if not line.startswith("#"):
            break
        body = line[1:].strip()
        if body.startswith("expect:"):
            expects.append(body.removeprefix("expect:").strip())
        elif body.startswith("why:"):
            why = body.removeprefix("why:").strip()
    return expects, why


def _sentinels(root):
    return sorted(str(p.relative_to(root)) for p in root.rglob("SENTINEL"))


def test_corpus_is_complete():
    assert len(FILES) >= 80, f"only {len(FILES)} bad specs in {BAD}"
    for path in FILES:
        expects, _ = _header(path)
        assert expects, f"{path.name}: no '# expect:' line at the top"
        assert all(expects), f"{path.name}: an empty '# expect:' line"
        assert path.stem.split("-", 1)[0] in CATEGORIES, f"{path.name}: name is not <category>-<what>.toml"


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_bad_spec_is_refused(path, tmp_path, monkeypatch, capsys):
    expects, why = _header(path)
    monkeypatch.chdir(tmp_path)
    out = tmp_path / "out"

    try:
        expand_cases(path)
    except Exception:  # any refusal; its message is judged through ``rzda run`` below
        pass
    else:
        assert not _sentinels(tmp_path), f"validation of {path.name} ran a command: {_sentinels(tmp_path)}"
        pytest.fail(f"accepted by validation: {path.name} ({why}); expected an error naming {expects}")
    capsys.readouterr()

    rc = main(["run", str(path), "--out", str(out)])
    err = capsys.readouterr().err

    assert not _sentinels(tmp_path), f"{path.name} ran a command: {_sentinels(tmp_path)}"
    assert rc == 2, f"rzda run returned {rc!r}, not 2 (invalid input); stderr: {err!r}"
    assert not out.exists(), f"rzda run wrote {out} for an invalid spec"
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].strip(), f"stderr is not exactly one non-empty line: {err!r}"
    line = lines[0]
    assert line.startswith("rzda: error: "), f"not an 'rzda: error: ' line: {line!r}"
    missing = [e for e in expects if e not in line]
    assert not missing, f"the error line lacks {missing} ({why}): {line!r}"
