import pytest

from cpgbench.stats import mean_ci, permutation_pvalue, tracking


def test_mean_ci_hand_computed():
    m, h = mean_ci([1.0, 2.0, 3.0])
    assert m == 2.0 and h == pytest.approx(4.303 * 1.0 / 3**0.5)
    assert mean_ci([5.0]) == (5.0, 0.0)


def test_tracking_slope_and_errors():
    recs = [{"omega": w, "observed_omega": 0.5 * w + 1, "cycle_omega": w} for w in (10.0, 15.0, 20.0, 25.0)]
    t = tracking(recs, trained=(10.0, 25.0))
    assert t["slope_vs_cycle"] == pytest.approx(0.5)
    assert t["monotonic"] is True
    assert t["rel_err_cycle_trained"] == pytest.approx((0.4 + 0.46) / 2)
    flat = [{"omega": w, "observed_omega": 9.0, "cycle_omega": w} for w in (10.0, 25.0)]
    assert tracking(flat)["slope_vs_cycle"] == pytest.approx(0.0, abs=1e-12)


def test_permutation_pvalue_by_hand():
    # a = {0, 1} vs b = {2, 3}: of the 6 relabelings into two pairs, only {0,1}|{2,3} and {2,3}|{0,1} have a mean
    # difference as large as the observed 2
    assert permutation_pvalue([0, 1], [2, 3]) == pytest.approx(2 / 6)
    assert permutation_pvalue([1, 2, 3], [1, 2, 3]) == 1.0
    far = permutation_pvalue(list(range(10)), list(range(100, 110)), max_splits=5000)  # sampled branch
    assert far < 0.001
