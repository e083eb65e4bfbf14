"""Reproductions are plugins: the registered ones, how ``rzda reproduce`` and reports find them."""

import pytest

from rzda_compare.cli import main
from rzda_compare.four_tank.paper import BEHNIA2025
from rzda_compare.reproduction import Reproduction, available_reproductions, get_reproduction, reproduction_of


def test_the_paper_is_a_registered_reproduction_of_shipped_studies():
    from rzda_compare.cli.reproduce import _studies_dir
    from rzda_compare.hydro_turbine.park import PARK2019

    assert available_reproductions() == {"behnia2025": BEHNIA2025, "park2019": PARK2019}
    # several are registered: the default one (the package's own paper) runs without --paper
    assert get_reproduction() is BEHNIA2025 and get_reproduction("behnia2025") is BEHNIA2025
    assert BEHNIA2025.default and not PARK2019.default
    for name in BEHNIA2025.studies + PARK2019.studies:
        assert (_studies_dir() / f"{name}.toml").exists(), name
    assert set(BEHNIA2025.as_shipped) <= set(BEHNIA2025.studies) and set(BEHNIA2025.quick_sweeps) <= set(
        BEHNIA2025.studies)
    assert BEHNIA2025.label("paper_a") == "A" and BEHNIA2025.label("noise") == "noise"
    keys = [row[3] for row in BEHNIA2025.notes()]
    assert all(keys) and len(set(keys)) == len(keys)  # every erratum has its own key, which reasons cite
    cited = {k for _, ks in BEHNIA2025.reasons().values() for k in ks}
    assert cited <= set(keys)


def test_a_report_finds_the_reproduction_its_studies_belong_to():
    assert reproduction_of(["smoke", "paper_b"]) is BEHNIA2025
    assert reproduction_of(["smoke", "my_study"]) is None


def test_a_plain_reproduction_adds_nothing_to_a_report():
    rep = Reproduction(name="x", title="x", studies=("smoke",))
    assert (rep.notes(), rep.reasons(), rep.figures(), rep.label("smoke")) == ([], {}, (), "smoke")


def test_an_unknown_paper_exits_2_and_writes_nothing(tmp_path, capsys):
    out = tmp_path / "r"
    assert main(["reproduce", "--paper", "nope", "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["rzda: error: --paper: unknown reproduction 'nope' (registered: behnia2025, park2019)"]
    assert not out.exists()
    with pytest.raises(ValueError, match="unknown reproduction"):
        get_reproduction("nope")
