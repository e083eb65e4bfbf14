"""Every figure is a pure function of a small table or trace set, with labelled axes."""

import numpy as np
import pandas as pd
import pytest

import rzda_compare as rc
from rzda_compare import four_tank as ft
from rzda_compare import plots

ALARM = rc.AlarmRule(window=(400.0, 700.0), floor=0.05)  # the four-tank's in-loop alarm

DETS = ["nominal_residual", "ukf", "my_detector"]


@pytest.fixture(scope="module")
def traces():
    nominal = ft.four_tank(ft.NOMINAL)
    ctrl = ft.paper_pi(nominal)
    common = dict(horizon=900.0, Ts=1.0, detector_model=nominal)
    from rzda_compare.detectors.nominal_residual import NominalResidual

    det = NominalResidual
    att = rc.RobustZDA(onset=700.0, end=800.0)
    plant, ref = ft.four_tank(ft.TRUE), rc.Constant(10.0)
    out = {"normal": rc.simulate(plant, ctrl, ref, detector=det(), **common),
           "attacked": rc.simulate(plant, ctrl, ref, attack=att, detector=det(), **common)}
    out["recovery_bias_aware"] = rc.simulate(plant, ctrl, ref, attack=att, detector=det(), alarm=ALARM,
                                             mitigator=rc.NNRecovery(), **common)
    return out


def _summary(axes):
    rows = []
    rng = np.random.default_rng(0)
    grid = [(a, b) for a in (2.0, 10.0) for b in (0.0, 0.1)]
    for a, b in grid:
        for d in DETS:
            rows.append({"case": len(rows), "detector": d, "status": "ok", "reference.level": a,
                         "noise.noise_std": b, "threshold": 1.4, "far": 0.01, "missed_rate": rng.uniform(),
                         "delay_median": rng.uniform(0, 100), "delay_max": 120.0, "auc": 1.0,
                         "auc_early": rng.uniform(), "information": "u_p, y", "target_far": 0.01})
    s = pd.DataFrame(rows)
    return s if len(axes) == 2 else s[s["noise.noise_std"] == 0.0].drop(columns=["noise.noise_std"])


def _results():
    rng = np.random.default_rng(1)
    rows = []
    for d in DETS:
        for kind, shift in (("normal", 0.0), ("attacked", 1.0)):
            for run in range(10):
                rows.append({"case": 0, "detector": d, "status": "ok", "kind": kind, "run": run,
                             "max_window": rng.normal() + shift, "max_early": rng.normal() + shift / 2})
    return pd.DataFrame(rows)


def _labels(fig):
    return [(ax.get_xlabel(), ax.get_ylabel()) for ax in fig.axes if ax.get_visible() and ax.has_data()]


def test_scenario_figures_label_axes_with_units_and_nothing_sticks_out(traces):
    from rzda_compare.layout import text_outside

    for f in (plots.fig_scenario_outputs, plots.fig_residuals, plots.fig_zero_and_unmeasured,
              plots.fig_recovery_signal):
        fig = f(traces, "A", 700.0, 800.0)
        labels = _labels(fig)
        assert labels and all("[" in y for _, y in labels), (f.__name__, labels)
        bottom = [ax for ax in fig.axes if ax.get_visible() and ax.has_data() and ax.get_subplotspec().is_last_row()]
        assert bottom and all(ax.get_xlabel() == "time [s]" for ax in bottom), f.__name__
        assert text_outside(fig) == [], f.__name__


def _legend_texts(fig):
    return [t.get_text() for leg in fig.legends for t in leg.get_texts()]


def test_outputs_show_the_detectors_model_output_and_the_input_limits(traces):
    fig = plots.fig_scenario_outputs(traces, "A", 700.0, 800.0, u_limits=([0.0, 0.0], [10.0, 10.0]))
    names = _legend_texts(fig)
    assert "nominal model in the detector, attacked run" in names and "reference" in names
    assert "saturation limit" in names and "attack window" in names
    assert {"attack-free", "attacked, no recovery", "NN recovery, bias-aware"} <= set(names)


def test_a_clipped_run_never_sets_the_axes_and_is_marked(traces):
    fig = plots.fig_zero_and_unmeasured(traces, "A", 700.0, 800.0, clip=("attacked",))
    ax = fig.axes[0]  # z1: the attacked run leaves the attack-free and recovered runs' range
    others = np.concatenate([traces[k].z[0, :, 0] for k in ("normal", "recovery_bias_aware")])
    lo, hi = ax.get_ylim()
    assert lo < others.min() and hi > others.max() and hi - lo < 1.3 * (others.max() - others.min()) + 1.0
    assert (traces["attacked"].z[0, :, 0] < lo).any()  # the attack drives z1 below the others' range
    assert "triangle: a run leaves the axes (off scale)" in _legend_texts(fig)


def test_residual_page_draws_the_threshold_band_and_the_alarm(traces):
    fig = plots.fig_residuals(traces, "A", 700.0, 800.0, band=(400.0, np.array([2.0, -2.8]), np.array([0.05, 0.05])),
                              alarm=712.0)
    names = _legend_texts(fig)
    assert "alarm threshold" in names and "alarm at 712.0 s (12.0 s after onset)" in names
    assert any(line.get_xdata()[0] == 712.0 for line in fig.axes[0].get_lines())


def test_roc_legend_names_detectors_and_auc():
    fig = plots.fig_roc(_results(), "design")
    names = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert [n.split(" (AUC")[0] for n in names] == ["nominal residual", "UKF", "my detector"]
    assert fig.axes[0].get_xlabel() == "false-alarm probability in the window [-]"
    two = pd.concat([_results(), _results().assign(case=1)])
    fig = plots.fig_roc(two, "sweep", cases=[1], labels={1: "noise 0.5"})
    assert [ax.get_title() for ax in fig.axes] == ["noise 0.5"]


def test_axis_and_heatmap_figures():
    fig = plots.fig_axis(_summary(["reference.level"]), "reference.level", "op", name="reference level [cm]")
    assert fig.axes[0].get_xlabel() == "reference level [cm]"
    assert set(_legend_texts(fig)) == {"nominal residual", "UKF", "my detector"}
    assert plots.fig_axis(_summary(["reference.level"]), "reference.level", "op").axes[0].get_xlabel() == (
        "reference level")  # the unit is the plant's: only a report knows it
    cat = _summary(["reference.level"]).assign(reference=lambda d: d["reference.level"].map({2.0: "a", 10.0: "b"}))
    assert plots.fig_axis(cat, "reference", "refs").axes[0].get_xlabel() == "reference"
    hm = plots.fig_heatmap(_summary(["reference.level", "noise.noise_std"]), "reference.level", "noise.noise_std",
                           "2d")
    assert [ax.get_title() for ax in hm.axes if ax.get_title()] == ["nominal residual", "UKF", "my detector"]


def _with_intervals(summary):
    s = summary.copy()
    s["far_lo"], s["far_hi"] = 0.0, 0.05
    s["missed_rate_lo"], s["missed_rate_hi"] = s.missed_rate / 2, (s.missed_rate + 1) / 2
    s["delay_median_lo"], s["delay_median_hi"] = s.delay_median - 5.0, s.delay_median + 7.5
    s["auc_early_lo"], s["auc_early_hi"] = s.auc_early / 2, np.nan  # undefined: no bar
    s["calibration_note"] = ["", "", "calibration.n_runs = 20 attack-free runs cannot resolve target_far = 0.05"] * (
        len(s) // 3)
    return s


def _bars(ax):
    """Error-bar segments ``(x, lo, hi)`` of every container on an axes (lines and bars alike)."""
    from matplotlib.container import ErrorbarContainer

    out = []
    for c in ax.containers:  # ax.bar(yerr=...) adds an ErrorbarContainer of its own
        if isinstance(c, ErrorbarContainer) and c.lines[2]:
            out.extend((seg[0, 0], seg[0, 1], seg[1, 1]) for seg in c.lines[2][0].get_segments() if len(seg) == 2)
    return out


def test_metric_against_axis_carries_the_intervals_as_error_bars():
    s = _with_intervals(_summary(["reference.level"]))
    fig = plots.fig_axis(s, "reference.level", "op")
    delay = fig.axes[0]
    bars = _bars(delay)
    assert len(bars) == len(s)  # one bar per point
    drawn = sorted((round(lo, 9), round(hi, 9)) for _, lo, hi in bars)
    assert drawn == sorted((round(lo, 9), round(hi, 9)) for lo, hi in zip(s.delay_median_lo, s.delay_median_hi,
                                                                           strict=True))
    assert len({round(b[0], 9) for b in bars}) == len(s)  # the detectors are shifted apart
    assert not _bars(fig.axes[3])  # auc_early: its upper bounds are undefined, so no bar is drawn
    assert any("error bars: 95 % intervals" in t.get_text() for t in fig.texts)
    old = plots.fig_axis(_summary(["reference.level"]), "reference.level", "op")  # a folder without the columns
    assert not _bars(old.axes[0]) and not any("error bars" in t.get_text() for t in old.texts)
    xs = sorted({x for x, _ in (p for line in old.axes[0].get_lines() for p in line.get_xydata())})
    assert xs == [2.0, 10.0]  # nothing to keep apart: the points sit on the axis values
    cat = s.assign(reference=lambda d: d["reference.level"].map({2.0: "a", 10.0: "b"}))
    assert len(_bars(plots.fig_axis(cat, "reference", "refs").axes[0])) == len(s)


def test_detection_table_shows_intervals_and_notes_without_cutting_text():
    s = _with_intervals(_summary(["reference.level"])).iloc[:3]
    s.loc[s.index[0], "detector"] = "linear_zda_filter/projection"  # the longest built-in name
    fig = plots.fig_detection_table(s, "t")
    tab = fig.axes[0].tables[0]
    texts = {k: c.get_text().get_text() for k, c in tab.get_celld().items()}
    assert texts[(1, 3)] == "1 %\n[0 %, 5 %]" and texts[(1, 8)].count("\n") == 0  # no upper bound: value only
    assert texts[(1, 0)] == "linear ZDA filter,\nprojection" or texts[(1, 0)] == "linear ZDA filter, projection"
    foot = " ".join(t.get_text() for t in fig.texts)
    assert "In brackets: 95 % intervals" in foot and "note: calibration.n_runs = 20" in foot.replace("\n", " ")
    from rzda_compare.layout import text_outside

    assert text_outside(fig) == []


def test_a_detector_that_misses_everything_is_marked_not_drawn_as_zero():
    s = _summary(["reference.level"]).iloc[:3].copy()
    s.loc[s.index[1], ["missed_rate", "delay_median", "delay_max"]] = [1.0, np.nan, np.nan]
    tab = plots.fig_detection_table(s, "t").axes[0].tables[0]
    texts = {k: c.get_text().get_text() for k, c in tab.get_celld().items()}
    assert texts[(2, 4)] == "100 % (all missed)" and texts[(2, 5)] == "not detected"
    fig = plots.fig_detector_metrics(s, "t")
    words = [t.get_text() for ax in fig.axes for t in ax.texts]
    assert "not detected" in words and "missed 100 %" in words
    delay = fig.axes[0]
    assert all(len(line.get_xdata()) == 0 or np.isfinite(line.get_xdata()).all() for line in delay.get_lines())
    from rzda_compare.layout import text_outside

    s.loc[s.index[2], "detector"] = "augmented_observer h3, h4 (u_p), a long label"
    assert text_outside(plots.fig_detector_metrics(s, "t")) == []  # the margin makes room for the longest name


def test_tables_text_and_mitigation_figures():
    fig = plots.fig_detection_table(_summary(["reference.level"]).iloc[:3], "t")
    assert any("false-alarm probability of 0.01" in t.get_text() for t in fig.texts)
    sc = pd.DataFrame({"kind": ["recovery_literal", "recovery_bias_aware"], "gamma": [3.0, 0.07],
                       "gamma_attack_window": [2.0, 0.003]})
    fig = plots.fig_mitigation(sc, "A", {"gamma": 0.0, "detection_time": 0.0})
    zoom, ax = fig.axes[:2]  # the small values get a zoom beside the full range
    assert fig._supxlabel.get_text().startswith("attack success rate gamma")
    for a in (zoom, ax):
        assert a.get_xscale() == "linear" and a.get_xlim()[0] < 0.0 < a.get_xlim()[1]  # the paper's 0 is visible
    assert zoom.get_xlim()[1] < 0.1 < ax.get_xlim()[1] and "0.07" in [t.get_text() for t in zoom.texts]
    assert "3 (off scale)" in [t.get_text() for t in ax.texts]  # the literal recovery's 3.0 sets no axis
    assert ax.get_xlim()[1] < 3.0
    d = pd.concat([sc, pd.DataFrame({"kind": ["recovery_adaptive"], "gamma": [1.0], "gamma_attack_window": [1.0]})])
    labels = [t.get_text() for t in plots.fig_mitigation(d, "D").axes[0].get_yticklabels()]
    assert labels == ["NN recovery, literal (as printed)", "NN recovery, bias-aware", "adaptive compensator"]
    assert plots.fig_text("title", "body").texts


def test_detector_colours_are_fixed_per_name():
    a = plots.detector_colors(["ukf", "nominal_residual"])
    b = plots.detector_colors(["nominal_residual", "mine", "ukf"])
    assert a["ukf"] == b["ukf"] and a["nominal_residual"] == b["nominal_residual"]
    assert b["mine"] not in (a["ukf"], a["nominal_residual"])
    c = plots.detector_colors(["mine", "augmented_observer h3", "luenberger"])  # another page, other company
    assert c["mine"] == b["mine"] and len(set(c.values())) == 3


def test_the_verdict_map_colours_each_case_and_detector_by_its_verdict():
    from rzda_compare.report import display_names

    rows = []
    for case, (pol, size) in enumerate([(p, s) for p in ("per_case", "commissioned") for s in (0.0, 1.0)]):
        for d, far_lo, miss in (("nominal_residual", 0.0, 0.0), ("input_drift", 0.3 * size, 0.0), ("ukf", 0.0, 1.0)):
            rows.append({"case": case, "detector": d, "status": "ok", "calibration.policy": pol,
                         "disturbances[0].params.size": size, "far": far_lo, "far_lo": far_lo, "far_hi": far_lo + 0.04,
                         "missed_or_late": miss, "missed_or_late_lo": miss * 0.9,
                         "missed_or_late_hi": miss + 0.04 + 0.04 * case, "target_far": 0.05,
                         "far_budget": 0.05, "miss_budget": 0.05, "pre_onset_rate": 0.1 * (d == "input_drift"),
                         "n_runs": 40})
    sm = pd.DataFrame(rows)
    names = display_names({"disturbances": [{"kind": "process", "label": "inflow"}]}, ["calibration.policy",
                                                                                     "disturbances[0].params.size"])
    assert names == {"calibration.policy": "calibration", "disturbances[0].params.size": "inflow size"}
    fig = plots.fig_verdict(sm, "t", facets=["calibration.policy"], names=names)
    panels = [a for a in fig.axes if a.patches]
    assert len(panels) == 2
    from matplotlib.patches import Rectangle

    colours = [p.get_facecolor()[:3] for p in panels[0].patches if isinstance(p, Rectangle)]
    from matplotlib.colors import to_rgb

    # case 0 (inflow 0): passes, passes, misses; case 1 (inflow 1): undecided (the upper end of the miss
    # interval is above the budget, its lower end within), false alarms, misses
    want = ["passes", "passes", "misses", "undecided", "false alarms", "misses"]
    from matplotlib.patches import Polygon

    assert sum(isinstance(p, Polygon) for p in panels[0].patches) == 2  # input drift's runs alarmed before the onset
    assert [tuple(round(c, 3) for c in x) for x in colours] == [
        tuple(round(c, 3) for c in to_rgb(plots.VERDICT_COLORS[v])) for v in want]
    # one swept field besides the facet: every column names its value
    assert [t.get_text() for t in panels[0].get_xticklabels()] == ["inflow size 0", "inflow size 1"]
    assert [t.get_text() for t in panels[0].get_yticklabels()] == ["nominal residual", "input drift", "UKF"]


def test_plotting_changes_no_global_style(traces):
    import matplotlib as mpl

    before = dict(mpl.rcParams)
    plots.fig_scenario_outputs(traces, "A", 700.0, 800.0)
    plots.fig_axis(_summary(["reference.level"]), "reference.level", "op")
    with rc.style.context():
        plots.fig_roc(_results(), "design")
    assert dict(mpl.rcParams) == before


def test_one_colour_per_run_kind_everywhere(traces):
    from rzda_compare.style import run_kind_style

    for f in (plots.fig_scenario_outputs, plots.fig_zero_and_unmeasured):
        fig = f(traces, "A", 700.0, 800.0)
        for ax in fig.axes:
            for line in ax.get_lines():
                for kind in ("normal", "attacked", "recovery_bias_aware"):
                    if line.get_label() == run_kind_style(kind)["name"]:
                        assert line.get_color() == run_kind_style(kind)["color"]


def test_a_sensor_attack_shows_what_the_controller_sees_beside_the_true_output():
    from rzda_compare import four_tank as ft

    plant, nominal = ft.four_tank(ft.TRUE), ft.four_tank(ft.NOMINAL)
    kw = dict(horizon=800.0, detector_model=nominal)
    from rzda_compare.injection_attacks import CovertAttack

    att = CovertAttack(onset=700.0, end=800.0, size=0.1)
    traces = {"normal": rc.simulate(plant, ft.paper_pi(nominal), rc.Constant(10.0), **kw),
              "attacked": rc.simulate(plant, ft.paper_pi(nominal), rc.Constant(10.0), attack=att, **kw)}
    assert np.abs(traces["attacked"].beta).max() > 0.01  # the covert attack writes the sensors
    fig = plots.fig_scenario_outputs(traces, "covert", 700.0, 800.0)
    names = _legend_texts(fig)
    assert "measured, attacked run: what the controller sees (sensor attack)" in names
    # the output axes are labelled as the true output, the measured one drawn beside it
    ylabels = [y for _, y in _labels(fig)]
    assert sum("true output" in y for y in ylabels) == 2, ylabels


def _matrix_summary():
    rows = []
    for att in ("robust ZDA", "bias step"):
        for case in range(2):
            for det, inf, o in (("nominal_residual", "u_p, y; controller, model", False),
                                ("controller_replica", "u_p, y; controller, reference", True)):
                rows.append({"case": case + (2 if att == "bias step" else 0), "attack": att, "detector": det,
                             "status": "ok", "information": inf, "oracle": o, "threshold": 1.4, "far": 0.0,
                             "far_lo": 0.0, "far_hi": 0.045, "far_budget": 0.05, "missed_or_late": 0.0 if o else 1.0,
                             "missed_or_late_lo": 0.0 if o else 0.955, "missed_or_late_hi": 0.045 if o else 1.0,
                             "pre_onset_rate": 0.0, "miss_budget": 0.05, "delay_median": 0.0 if o else 150.0,
                             "target_far": 0.05, "n_runs": 80, "n_calibration": 60})
    return pd.DataFrame(rows)


def test_the_attack_matrix_page_has_a_cell_per_detector_and_attack():
    from rzda_compare.layout import text_outside

    fig = plots.fig_attack_matrix(_matrix_summary(), "matrix")
    tab = fig.axes[0].tables[0]
    texts = [c.get_text().get_text() for c in tab.get_celld().values()]
    assert "2/2, 0 s" in texts and "0/2" in texts and "robust ZDA" in texts
    assert text_outside(fig) == []


def test_the_worst_case_page_draws_every_detector_on_a_log_scale():
    from rzda_compare.layout import text_outside

    t = pd.DataFrame([{"detector": d, "information": "u_p", "oracle": d == "controller_replica", "cases": 2,
                       "condition": "none", "damage_median": v, "damage_median_lo": v, "damage_median_hi": v,
                       "stealthy_rate": 1.0, "stealthy_rate_lo": 0.91, "stealthy_rate_hi": 1.0,
                       "success_rate": s, "success_rate_lo": 0.0, "success_rate_hi": 0.1, "delta0": 1e-3,
                       "gain": 1.0, "found": v > 0, "stealthy_everywhere": True}
                      for d, v, s in (("ukf", 2.8, 0.1), ("nominal_residual", 0.009, 0.0),
                                      ("controller_replica", 0.0, 0.0))])
    fig = plots.fig_worst_case(t, "worst", " cm")
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and len(ax.patches) == 3
    assert [tick.get_text() for tick in ax.get_yticklabels()][-1] == "UKF"
    assert text_outside(fig) == []


def _wrap_measuring_every_line(width, text, avail):
    """The reference wrap: every candidate line measured with ``width`` (a word wider than ``avail`` is cut)."""
    lines = []
    for para in text.split("\n"):
        cur = ""
        for word in para.split(" "):
            cand = f"{cur} {word}" if cur else word
            if width(cand) <= avail:
                cur = cand
                continue
            if cur:
                lines.append(cur)
            while width(word) > avail and len(word) > 1:
                k = max(1, int(len(word) * avail / width(word)))
                lines.append(word[:k])
                word = word[k:]
            cur = word
        lines.append(cur)
    return "\n".join(lines)


def test_table_cells_wrap_as_measuring_every_candidate_line_would():
    """The wrap sums word widths and measures a line whole only near the cell's width: the same lines as measuring
    each candidate line (the reference below), for long words, double spaces and several paragraphs."""
    import matplotlib as mpl

    from rzda_compare import style
    from rzda_compare.plots.page import _Measure, new_page

    texts = ["nominal_residual (u_p, y; controller, model) holds within 60 s at a 5 % false-alarm budget",
             "augmented_observer  (command): misses 12 of 40 runs;\nits delay 95 % interval [31, 57] s",
             "a_single_very_long_identifier_without_any_space_that_cannot_fit_in_one_line x", "", "\n\n",
             "WWWW iiii WWWW iiii MMMM llll " * 4]
    with style.context(), mpl.rc_context({"text.hinting": "no_hinting"}):
        fig, _ = new_page(title="t", axes=False)
        for weight in ("normal", "bold"):
            m = _Measure(fig, 8, weight)

            def measured(s, m=m):  # every candidate line through the renderer, nothing remembered
                return m.r.get_text_width_height_descent(s, m.prop, ismath=False)[0] / m.fig.dpi

            for text in texts:
                for avail in np.linspace(0.05, 4.0, 41):
                    want = _wrap_measuring_every_line(measured, text, avail)
                    assert m.wrap(text, avail) == want, (text, avail, weight)


def test_the_wrap_measures_a_line_whole_where_a_font_kerns_across_spaces():
    """A font whose widths do not add across a space (kerning with the space, up to 0.2 em a pair, under the
    quarter em per join the wrap allows): every break is still the one measuring every candidate line gives."""
    import random
    import zlib

    from rzda_compare.plots.page import _Measure

    class Kerning(_Measure):
        def __init__(self):  # no figure: a synthetic font of 8 pt
            from matplotlib.font_manager import FontProperties

            self.prop, self._h, self._key = FontProperties(size=8), {}, ("kerning", random.random())
            self.em = 8 / 72

        def width(self, s):
            w = sum((zlib.crc32(c.encode()) % 97 + 20) / 100 * self.em for c in s)
            for a, b in zip(s, s[1:], strict=False):  # each pair with a space kerns by up to 0.1 em
                if " " in (a, b):
                    w += (zlib.crc32((a + b).encode()) % 1001 / 500 - 1) * 0.1 * self.em
            return w

    rng = random.Random(1)
    for _ in range(1500):
        m = Kerning()
        text = "".join(rng.choice("abcdefgWiMl.    " + ("\n" if rng.random() < 0.05 else ""))
                       for _ in range(rng.randint(0, 60)))
        for avail in [rng.uniform(-0.1, 3.0) for _ in range(4)] + [0.0]:
            assert m._wrap(text, avail) == _wrap_measuring_every_line(m.width, text, avail), (text, avail)


def test_the_all_cases_page_draws_the_top_of_the_plants_range_where_a_run_goes_above_it(traces):
    """With upper = 3.6 cm (h4 at rest is 3.43 cm, the attack takes it to 3.79 cm; h3 stays near 4.16 cm) the line
    is drawn on h4's panel only, where a run crosses it inside the axes."""
    by_case = {0: traces, 1: traces}
    fig = plots.fig_cases(by_case, {0: "a", 1: "b"}, "t", 700.0, 800.0, upper={"h4": 3.6},
                          upper_label="top of the range")
    tops = [ax for ax in fig.axes if any(line.get_label() == "top of the range" for line in ax.get_lines())]
    assert [ax.get_ylabel().split(" ")[0] for ax in tops] == ["h4"]
    fig = plots.fig_cases(by_case, {0: "a", 1: "b"}, "t", 700.0, 800.0, upper=1e3, upper_label="top of the range")
    assert not any(line.get_label() == "top of the range" for ax in fig.axes for line in ax.get_lines())


def test_the_tradeoff_page_has_one_legend_beside_its_panels_and_tells_every_detector_apart():
    from rzda_compare.layout import text_outside

    dets = [f"d{i}" for i in range(14)]
    rows = [{"case": c, "detector": d, "target_far": t, "far": t, "detected_rate": min(1.0, 3 * t),
             "delay_median": 10.0, "calibrated": t == 0.01} for c in (0, 1, 2) for d in dets
            for t in (0.005, 0.01, 0.05)]
    fig = plots.fig_tradeoff(pd.DataFrame(rows), "t", cases=[0, 1, 2], labels={0: "a", 1: "b", 2: "c"})
    assert len(fig.legends) == 1 and not any(ax.get_legend() for ax in fig.axes)
    looks = {(line.get_color(), line.get_marker(), str(line.get_linestyle())) for line in fig.legends[0].get_lines()}
    assert len(looks) == len(dets)
    assert text_outside(fig) == []
