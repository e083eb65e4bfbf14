"""The top-level tables rebuilt from verified case files (rzda_compare.study.combine): their bytes, their
checksums in the manifest, and each case's rows against its plan."""

import json
import shutil
from pathlib import Path

import pandas as pd
import pytest

from rzda_compare.cli import main
from rzda_compare.study.combine import TABLES, combine

SMOKE = Path(__file__).resolve().parent.parent / "studies" / "smoke.toml"


def _case_tables(tmp_path, frames):
    """Case folders ``cases/<id>/results.csv`` of ``frames``, finished; the cases as combine() takes them."""
    from types import SimpleNamespace

    cases = []
    for i, frame in enumerate(frames):
        folder = tmp_path / "cases" / f"c{i}"
        folder.mkdir(parents=True)
        frame.to_csv(folder / "results.csv", index=False)
        (folder / "done").write_bytes(b"")
        cases.append(SimpleNamespace(case_id=f"c{i}"))
    return cases


def test_combine_writes_the_bytes_pandas_writes_for_the_stacked_case_tables(tmp_path):
    """The case tables stacked as text when they have the same columns of the same types, else through pandas:
    the same bytes either way (an int column in one case and a float one in another is written as floats)."""
    import numpy as np
    import pandas as pd


    rng = np.random.default_rng(0)

    def frame(n, runs):
        return pd.DataFrame({"case": n, "detector": ["a, b", 'q"uote'] * 3, "run": runs,
                             "x": rng.normal(size=6) * 10.0 ** rng.integers(-20, 20, 6), "ok": [True, False] * 3,
                             "note": ["", "·–≤", None, "x", "", "y"]})

    for label, frames in (("alike", [frame(0, np.arange(6)), frame(1, np.arange(6))]),
                          ("int and float", [frame(0, np.arange(6)), frame(1, np.arange(6) + 0.5)])):
        out = tmp_path / label
        tables = combine(out, _case_tables(out, frames))
        want = pd.concat([pd.read_csv(out / "cases" / f"c{i}" / "results.csv") for i in range(2)], ignore_index=True)
        assert (out / "results.csv").read_bytes() == want.to_csv(index=False).encode(), label
        pd.testing.assert_frame_equal(tables["results"], want)


@pytest.fixture(scope="module")
def finished(tmp_path_factory):
    out = tmp_path_factory.mktemp("combine") / "o"
    assert main(["run", str(SMOKE), "--out", str(out), "--quiet"]) == 0
    return out


def test_the_manifest_records_every_table_and_case_record_with_its_rows(finished):
    from rzda_compare.study.integrity import sha256_file

    sums = json.loads((finished / "manifest.json").read_text())["checksums"]
    done = sorted(p.relative_to(finished).as_posix() for p in finished.glob("cases/*/done"))
    assert sorted(sums) == sorted([f"{t}.csv" for t in TABLES] + done)
    for rel, entry in sums.items():
        assert entry["sha256"] == sha256_file(finished / rel) and entry["bytes"] == (finished / rel).stat().st_size
    for t in TABLES:
        text = (finished / f"{t}.csv").read_text()
        assert sums[f"{t}.csv"]["rows"] == (len(pd.read_csv(finished / f"{t}.csv")) if text.strip() else 0)


def test_a_case_record_rewritten_with_its_table_is_caught_by_the_manifest(finished, tmp_path, capsys):
    """A case table edited and its record made to match: the manifest's checksum of the record still differs;
    the report refuses, a run computes the case again to the same bytes."""
    from rzda_compare.study.integrity import sha256_file

    out = tmp_path / "o"
    shutil.copytree(finished, out)
    case = sorted((out / "cases").iterdir())[0]
    table = case / "summary.csv"
    before = table.read_bytes()
    lines = table.read_text().splitlines(keepends=True)
    lines[1] = lines[1].replace(",ok,", ",ok ,", 1)
    table.write_text("".join(lines))
    assert table.read_bytes() != before
    record = json.loads((case / "done").read_text())
    record["files"][table.relative_to(out).as_posix()] = {"sha256": sha256_file(table), "bytes": table.stat().st_size}
    (case / "done").write_text(json.dumps(record, indent=1, sort_keys=True))
    capsys.readouterr()
    assert main(["report", str(out), "--pdf", str(tmp_path / "r.pdf")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith(f"rzda: error: {case / 'done'}: differs from what the run wrote")
    assert len(err.splitlines()) == 1
    assert main(["run", str(SMOKE), "--out", str(out), "--quiet"]) == 0
    assert table.read_bytes() == before
    assert (out / "summary.csv").read_bytes() == (finished / "summary.csv").read_bytes()


def test_a_case_with_other_rows_than_its_plan_is_refused_naming_the_file(finished, tmp_path, unrecorded):
    """Records and checksums consistent with a case table that lost rows (a folder from before the checksums):
    the rows its plan gives (detectors x (2 x evaluation + calibration runs)) are checked when the tables are
    rebuilt."""
    from rzda_compare.study.cases import expand_cases
    from rzda_compare.study.store import StudyError

    out = unrecorded(shutil.copytree(finished, tmp_path / "o"))
    case = sorted((out / "cases").iterdir())[1]
    lines = (case / "results.csv").read_text().splitlines(keepends=True)
    (case / "results.csv").write_text("".join(lines[:-3]))
    with pytest.raises(StudyError, match=r"results.csv: has 81 row\(s\) where case 1's plan gives 84"):
        combine(out, expand_cases(SMOKE)[1])
