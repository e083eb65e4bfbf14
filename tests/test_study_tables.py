"""A case's tables from its runs (rzda_compare.study.tables)."""

from types import SimpleNamespace

import numpy as np

from rzda_compare.study.tables import _runs_alike, _windows_until_failure


def _spec(onset=10.0, end=20.0, early=4.0):
    return SimpleNamespace(attack=SimpleNamespace(onset=onset, end=end), evaluation=SimpleNamespace(early=early))


def test_the_attack_windows_end_where_the_attacked_run_fails_for_it_and_its_twin():
    """Run 0 fails at 15 s, where its statistic jumps (the emptied tank, not the attack): the windows' maxima
    stop before it, for the attack-free twin too; run 1 does not fail and keeps its whole windows."""
    t = np.arange(10.0, 20.0, 1.0)
    attacked = np.array([[0, 1, 2, 3, 4, 5, 9, 9, 9, 9], [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]], float)
    twin = np.array([[0, 0, 0, 0, 1, 0, 0, 0, 0, 8], [0, 0, 0, 0, 1, 0, 0, 0, 0, 8]], float)
    w = _windows_until_failure(None, None, attacked, twin, t, np.array([15.0, np.nan]), _spec())
    assert w["attacked"][0].tolist() == [4.0, 9.0] and w["normal"][0].tolist() == [1.0, 8.0]
    assert w["attacked"][1].tolist() == [3.0, 3.0]  # the early window [10, 14) ends before either failure
    assert w["window"] == (w["normal"][0], w["attacked"][0]) and w["early"] == (w["normal"][1], w["attacked"][1])
    # a run failing at the onset keeps the onset's sample
    w = _windows_until_failure(None, None, attacked[:1], twin[:1], t, np.array([10.0]), _spec())
    assert w["attacked"][0].tolist() == [0.0]


def test_runs_are_alike_only_when_every_run_is_a_copy_of_one():
    rec = SimpleNamespace(calibration=np.full(5, 2.0), normal=np.full(3, 2.0), outcome=np.array(["detected"] * 3),
                          delay=np.full(3, 4.0))
    assert _runs_alike(rec)
    assert not _runs_alike(SimpleNamespace(**{**vars(rec), "normal": np.array([2.0, 2.0, 2.1])}))
    assert not _runs_alike(SimpleNamespace(**{**vars(rec), "outcome": np.array(["detected", "late", "late"])}))
    assert not _runs_alike(SimpleNamespace(**{**vars(rec), "delay": np.array([4.0, np.nan, 4.0])}))
