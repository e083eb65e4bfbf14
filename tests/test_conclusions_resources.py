"""Conclusions of the worst-case search by resource class (rzda_compare.conclusions.resources)."""

import numpy as np
import pandas as pd

from rzda_compare.conclusions import minute_lines
from rzda_compare.conclusions.resources import cell, minute_sentence, resource_sentences, resource_table


def _rows():
    rows = []
    for case, change in ((0, 10.0), (1, 11.0)):
        for det, sens, act, bound in (("controller_replica", 20.0 + case, 0.0, np.inf),
                                      ("zero_dynamics_growth", 10.0, 14.0 + case, 3.5e5)):
            for res, dmg, rate in (("sensors", sens, 1.0), ("actuators", act, 0.4 if det == "controller_replica"
                                                                               else 1.0)):
                rows.append({"case": case, "reference.level": change, "detector": det, "resources": res,
                             "knows": "detector", "status": "ok", "damage_median": dmg, "stealthy_rate": rate,
                             "failed_unseen": 1.0 if dmg > 15 else 0.0, "start": "steering +u1" if dmg else "",
                             "bound": bound if res == "sensors" else 1.0, "blind": "sensors" if np.isinf(bound)
                             and res == "sensors" else "", "evaluations": 300, "budget": 300, "seconds": 30.0})
    return pd.DataFrame(rows)


def test_the_worst_condition_counts_only_attacks_stealthy_in_most_runs():
    t = resource_table(_rows())
    r = t.set_index(["detector", "resources"])
    assert r.loc[("controller_replica", "sensors"), "damage"] == 21.0  # the worse of the two conditions
    assert r.loc[("controller_replica", "actuators"), "damage"] == 0.0  # seen in 60 % of the runs: not counted
    assert r.loc[("zero_dynamics_growth", "actuators"), "damage"] == 15.0
    assert np.isinf(r.loc[("controller_replica", "sensors"), "bound"])


def test_a_cell_reads_damage_failure_and_bound():
    t = resource_table(_rows()).set_index(["detector", "resources"])
    assert cell(t.loc[("controller_replica", "sensors")], " cm") == "21 cm (plant fails); blind: sensors"
    assert cell(t.loc[("zero_dynamics_growth", "actuators")], " cm") == "15 cm; ≤ 1"


def test_the_sentences_and_the_minute_say_what_each_channel_buys():
    t = resource_table(_rows())
    s = resource_sentences(t, " cm")
    assert s[0] == ("Writing the sensors, a detector-aware attacker moves the zero dynamics by 10–21 cm unseen under "
                    "every detector (least: zero-dynamics growth).")
    assert "no stealthy attack found against controller replica" in s[1]
    line = minute_sentence(t, "four-tank", " cm")
    assert line == ("Searched by the attacker's channels (four-tank, knowing the detector): sensors alone, with the "
                    "PI's gains, move the zero dynamics ≥ 10 cm unseen under every detector; actuators alone, none "
                    "stealthy against controller replica.")


def test_the_minute_says_not_searched_without_a_search_and_what_the_search_found_with_one():
    import json
    from pathlib import Path

    folder = Path(__file__).resolve().parents[1] / "docs" / "results" / "where_linear_fails"
    fair = [("four-tank", pd.read_csv(folder / "summary.csv"), json.loads((folder / "spec.json").read_text()))]
    assert minute_lines(fair)[-1].startswith("Not searched, so not shown resisted")
    searched = minute_lines(fair, searched=[("four-tank", resource_table(_rows()), " cm")])[-1]
    assert searched.startswith("Searched by the attacker's channels (four-tank") and "Not searched" not in searched


def test_the_report_page_draws_one_row_per_detector():
    import matplotlib

    matplotlib.use("Agg")
    from rzda_compare.plots import fig_attack_search

    fig = fig_attack_search(resource_table(_rows()), "search", " cm")
    cells = [c.get_text().get_text() for c in fig.axes[0].tables[0].get_celld().values()]
    assert "21 cm (plant fails); blind: sensors" in cells and "zero-dynamics growth" in cells
