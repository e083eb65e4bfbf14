"""Intervals: binomial against scipy, bootstrap seeded and covering, the rank AUC against the ROC's area."""

import numpy as np
import pytest
from scipy import stats as st

import rzda_compare as rc
from rzda_compare.metrics import auc, roc_from_maxima
from rzda_compare.stats import (
    auc_interval,
    binomial_interval,
    bootstrap_interval,
    calibration_note,
    certifiable_far,
    median_interval,
    rank_auc,
    runs_to_certify,
)

COUNTS = [(3, 100), (0, 50), (50, 50), (1, 20), (7, 13), (0, 1), (1, 1)]


@pytest.mark.parametrize("method, scipy_method", [("clopper_pearson", "exact"), ("wilson", "wilson")])
@pytest.mark.parametrize("k, n", COUNTS)
def test_binomial_interval_agrees_with_scipy_binomtest(k, n, method, scipy_method):
    ci = st.binomtest(k, n).proportion_ci(confidence_level=0.95, method=scipy_method)
    lo, hi = binomial_interval(k, n, method=method)
    assert isinstance(lo, float) and isinstance(hi, float)
    assert lo == pytest.approx(ci.low, abs=1e-12) and hi == pytest.approx(ci.high, abs=1e-12)


def test_binomial_interval_ends_exactly_at_0_and_1_and_is_vectorised():
    for method in ("clopper_pearson", "wilson"):
        assert binomial_interval(0, 50, method=method)[0] == 0.0
        assert binomial_interval(50, 50, method=method)[1] == 1.0
    k, n = np.array([[0, 3], [7, 13]]), np.array([[50, 100], [13, 13]])
    lo, hi = binomial_interval(k, n, level=0.9)
    assert lo.shape == hi.shape == (2, 2)
    for i in np.ndindex(k.shape):
        assert (lo[i], hi[i]) == binomial_interval(int(k[i]), int(n[i]), level=0.9)
    # no false alarm in n runs: the two-sided 95 % upper end is 1 - 0.025^(1/n)
    assert binomial_interval(0, 300)[1] == pytest.approx(1 - 0.025 ** (1 / 300), rel=1e-12)


def _coverage(n, p, method):
    """Exact probability that the interval of k ~ Binomial(n, p) contains p."""
    k = np.arange(n + 1)
    lo, hi = binomial_interval(k, n, method=method)
    return float(st.binom.pmf(k, n, p)[(lo <= p) & (p <= hi)].sum())


def test_clopper_pearson_covers_at_least_the_level_where_wilson_does_not():
    ps = np.linspace(0.005, 0.995, 199)
    exact = [_coverage(20, p, "clopper_pearson") for p in ps]
    score = [_coverage(20, p, "wilson") for p in ps]
    assert min(exact) >= 0.95
    assert min(score) < 0.94  # Wilson covers 95 % on average only (measured minimum 0.905; exact 0.958)


@pytest.mark.parametrize("args, kw, message", [
    ((-1, 10), {}, r"0 <= k <= n \(got k=-1, n=10\)"),
    ((11, 10), {}, r"0 <= k <= n \(got k=11, n=10\)"),
    ((0, 0), {}, r"n must be >= 1 trial \(got n=0\)"),
    ((1.5, 10), {}, "whole numbers"),
    ((1, 10), {"level": 1.0}, r"level must lie in \(0, 1\)"),
    ((1, 10), {"level": 0}, r"level must lie in \(0, 1\)"),
    ((1, 10), {"method": "agresti"}, "method must be one of"),
])
def test_binomial_interval_refuses_bad_counts_with_a_message(args, kw, message):
    with pytest.raises(ValueError, match=message):
        binomial_interval(*args, **kw)


def test_certifiable_far_is_the_upper_end_of_the_verdicts_interval_with_no_false_alarm():
    from rzda_compare.verdict import DECISION_LEVEL, decide

    for n in (20, 100, 300):
        assert certifiable_far(n) == pytest.approx(1 - 0.025 ** (1 / n), rel=1e-12)
        # the upper end of the two-sided 95 % Clopper-Pearson interval at k = 0: what the verdict decides from
        assert certifiable_far(n) == pytest.approx(binomial_interval(0, n, level=DECISION_LEVEL)[1], rel=1e-10)
    for target in (0.01, 0.05, 0.1, 0.001):
        n = runs_to_certify(target)
        assert certifiable_far(n) <= target < certifiable_far(n - 1)
        # runs_to_certify runs without a false alarm pass the budget; one run fewer leaves it undecided
        assert decide(*binomial_interval(0, n), target) == "passes"
        assert decide(*binomial_interval(0, n - 1), target) == "undecided"
    assert (runs_to_certify(0.01), runs_to_certify(0.05)) == (368, 72)


def test_calibration_note_says_when_the_run_count_cannot_resolve_the_target():
    assert calibration_note(368, 0.01) == "" and calibration_note(72, 0.05) == ""
    note = calibration_note(100, 0.01)  # accepted by calibrate_threshold (100 * 0.01 >= 1), yet not enough
    assert note == ("calibration.n_runs = 100 attack-free runs cannot resolve target_far = 0.01: even with no false "
                    "alarm the upper end of the 95 % interval of the false-alarm rate is 0.0362; at least 368 runs "
                    "are needed")
    assert "0.168; at least 72 runs" in calibration_note(20, 0.05)


# --- bootstrap -----------------------------------------------------------------------------------------

def test_bootstrap_is_reproducible_to_the_byte_and_depends_on_the_seed():
    rng = np.random.default_rng(5)
    x, y = rng.exponential(size=37), rng.normal(size=45)
    a = median_interval(x, seed=11)
    assert np.array(a).tobytes() == np.array(median_interval(x, seed=11)).tobytes()
    mean = bootstrap_interval(lambda r: r.mean(axis=1), x, seed=11)
    assert mean == bootstrap_interval(lambda r: r.mean(axis=1), x, seed=11)
    assert mean != bootstrap_interval(lambda r: r.mean(axis=1), x, seed=12)
    ss = np.random.SeedSequence([3, 7], spawn_key=(1, 2))
    b = auc_interval(x, y, seed=ss)
    assert np.array(b).tobytes() == np.array(auc_interval(x, y, seed=np.random.SeedSequence([3, 7], spawn_key=(1, 2)))
                                              ).tobytes()


def test_median_interval_covers_the_true_median_about_as_often_as_it_says():
    rng = np.random.default_rng(2024)
    hits = [lo <= np.log(2) <= hi for lo, hi in
            (median_interval(rng.exponential(size=40), n_boot=1000, seed=i) for i in range(200))]
    assert 0.88 <= np.mean(hits) <= 0.99  # measured 0.93


@pytest.mark.parametrize("n", [2, 3, 7, 40, 41])
@pytest.mark.parametrize("ties", [False, True])
def test_the_compiled_median_interval_is_the_bootstrap_of_numpys_median_bit_for_bit(n, ties):
    rng = np.random.default_rng(n)
    x = rng.normal(size=n) * 10
    x = np.round(x) if ties else x
    x[0] = np.nan  # dropped, as a missed attack's delay
    x[1:3] = -0.0  # numpy's median of zeros is +0.0
    finite = x[np.isfinite(x)]
    want = bootstrap_interval(lambda r: np.median(r, axis=1), finite, seed=5)
    assert np.array(median_interval(x, seed=5)).tobytes() == np.array(want).tobytes()


def test_auc_interval_covers_the_true_auc_stratified_and_paired():
    rng = np.random.default_rng(7)
    true = st.norm.cdf(1.0 / np.sqrt(2))  # P(N(1, 1) > N(0, 1))
    strat, paired = [], []
    for i in range(150):
        x0, e = rng.normal(size=(2, 40))
        x1 = 1.0 + 0.8 * x0 + 0.6 * e  # N(1, 1), correlated with its pair as with common random numbers
        lo, hi = auc_interval(x0, rng.normal(1.0, size=40), n_boot=1000, seed=i)
        strat.append(lo <= true <= hi)
        lo, hi = auc_interval(x0, x1, n_boot=1000, seed=i, paired=True)
        paired.append(lo <= true <= hi)
    assert 0.88 <= np.mean(strat) <= 0.99 and 0.88 <= np.mean(paired) <= 0.99  # measured 0.91, 0.93


def test_paired_bootstrap_sees_no_variation_for_a_statistic_blind_to_the_attack():
    x = np.random.default_rng(3).normal(size=100)
    assert auc_interval(x, x, paired=True) == (0.5, 0.5)
    lo, hi = auc_interval(x, x)  # resampled on their own, the two copies look like independent samples
    assert hi - lo > 0.1


def test_rank_auc_equals_the_trapezoidal_area_of_the_roc_with_ties():
    rng = np.random.default_rng(0)
    for _ in range(5):
        s0 = np.round(rng.normal(size=100), 1)  # rounded: many ties, within and across the two kinds
        s1 = np.round(rng.normal(0.7, size=100), 1)
        area = auc(*roc_from_maxima(s0, s1)[1:])
        brute = np.mean((s1[:, None] > s0[None, :]) + 0.5 * (s1[:, None] == s0[None, :]))
        assert rank_auc(s0, s1) == pytest.approx(area, abs=1e-12) == pytest.approx(brute, abs=1e-12)
    assert rank_auc([1.0, 1.0], [1.0]) == 0.5


def test_auc_interval_counts_the_same_draws_as_resampling_the_maxima():
    rng = np.random.default_rng(4)
    s0, s1 = np.round(rng.normal(size=60), 1), np.round(rng.normal(0.5, size=80), 1)
    fast = auc_interval(s0, s1, seed=9)
    slow = bootstrap_interval(lambda p, q: rank_auc(p, q, axis=1), s0, s1, seed=9)
    assert fast == pytest.approx(slow, abs=1e-12)


def _brute_paired_auc(p, q, u):
    """Per resample row: the area over pairs of draws of different units (twins not compared)."""
    out = []
    for a, b, w in zip(p, q, u, strict=True):
        other = w[:, None] != w[None, :]  # attacked draw i against attack-free draw j
        k = (b[:, None] > a[None, :]) + 0.5 * (b[:, None] == a[None, :])
        out.append(k[other].mean())
    return np.array(out)


def test_paired_auc_leaves_the_twins_out_of_the_estimate_and_of_every_resample():
    rng = np.random.default_rng(4)
    s0, s1 = np.round(rng.normal(size=60), 1), np.round(rng.normal(0.5, size=60), 1)
    k = (s1[:, None] > s0[None, :]) + 0.5 * (s1[:, None] == s0[None, :])
    assert rank_auc(s0, s1, paired=True) == pytest.approx(k[~np.eye(60, dtype=bool)].mean(), abs=1e-12)
    fast = auc_interval(s0, s1, seed=9, paired=True, n_boot=300)
    slow = bootstrap_interval(_brute_paired_auc, s0, s1, np.arange(60.0), seed=9, paired=True, n_boot=300)
    assert fast == pytest.approx(slow, abs=1e-12)


def test_a_statistic_blind_to_the_attack_has_a_paired_auc_interval_around_one_half():
    # twins with equal maxima (the detector does not see the attack): the unpaired count of the pairs (i, i) as
    # ties pulled a resample's area towards 0.5 by twice as much as the estimate's
    rng = np.random.default_rng(11)
    s = rng.gumbel(size=40)
    est = rank_auc(s, s, paired=True)
    lo, hi = auc_interval(s, s, seed=3, paired=True)
    assert est == pytest.approx(0.5) and lo <= 0.5 <= hi
    lo, hi = auc_interval(s, s + 0.01 * rng.normal(size=40), seed=3, paired=True)  # nearly blind
    assert lo < 0.5 < hi


def test_too_few_samples_give_nan():
    assert np.isnan(median_interval([np.nan, 3.0, np.nan])).all()  # one finite delay: no interval
    assert np.isnan(median_interval([])).all()
    assert np.isnan(auc_interval([1.0], [2.0, 3.0])).all()
    assert np.isnan(auc_interval([1.0, np.nan], [2.0, 3.0])).all()
    lo, hi = median_interval([30.0, np.nan, 40.0])
    assert 30.0 <= lo <= hi <= 40.0


def test_bootstrap_refuses_bad_arguments_with_a_message():
    with pytest.raises(ValueError, match=r"shape \(2000,\) \(got shape \(2000, 5\)\); make it reduce along axis 1"):
        bootstrap_interval(lambda r: r, np.arange(5.0))
    with pytest.raises(ValueError, match=r"paired samples must have one size \(got sizes \[3, 4\]\)"):
        bootstrap_interval(lambda a, b: a.mean(1), np.ones(3), np.ones(4), paired=True)
    with pytest.raises(ValueError, match="at least one sample"):
        bootstrap_interval(np.mean)
    with pytest.raises(ValueError, match="n_boot must be an integer >= 1"):
        bootstrap_interval(lambda r: r.mean(1), np.ones(3), n_boot=0)


def test_the_intervals_are_in_the_flat_api():
    assert rc.binomial_interval is binomial_interval and rc.calibration_note is calibration_note


def test_mean_interval_is_the_bootstrap_of_the_mean_of_the_finite_values():
    from rzda_compare.stats import mean_interval

    x = np.random.default_rng(3).normal(0.5, 0.05, 20)
    lo, hi = mean_interval(np.append(x, np.nan), seed=4)  # a nan (undefined run) is dropped
    assert (lo, hi) == bootstrap_interval(lambda r: r.mean(axis=1), x, seed=4)
    assert lo < x.mean() < hi and hi - lo < 0.1
    assert all(np.isnan(mean_interval([0.3])))  # one value: no interval
