"""Metrics against values computed by hand, and the paired test against exact Wilcoxon tables."""
import math

import numpy as np
import pytest

from gaitcast.errors import DataError
from gaitcast import metrics

Y = [0.0, 2.0, 4.0, 6.0]
P = [1.0, 2.0, 3.0, 8.0]  # errors 1, 0, -1, 2


def test_rmse_nrmse_r2_mae_by_hand():
    # squared errors 1, 0, 1, 4 -> mean 1.5; range 6; mean(y) 3 -> SS_tot 9+1+1+9 = 20
    assert metrics.rmse(Y, P) == pytest.approx(math.sqrt(1.5))
    assert metrics.nrmse(Y, P) == pytest.approx(math.sqrt(1.5) / 6)
    assert metrics.r2(Y, P) == pytest.approx(1 - 6 / 20)
    assert metrics.mae(Y, P) == pytest.approx(1.0)
    s = metrics.scores(Y, P)
    assert s["n_windows"] == 4 and s["r2"] == pytest.approx(0.7)


def test_perfect_prediction():
    assert metrics.rmse(Y, Y) == 0 and metrics.r2(Y, Y) == 1


def test_component_errors_only_for_predicted_components():
    true = {"pattern": [1.0, -1.0], "mu": [30.0, 30.0], "sigma": [20.0, 22.0]}
    out = metrics.component_errors(true, {"pattern": [0.0, -1.0], "mu": None, "sigma": [20.0, 20.0]})
    assert out == {"pattern_rmse": pytest.approx(math.sqrt(0.5)), "sigma_rmse": pytest.approx(math.sqrt(2.0))}


def test_mean_std_is_population_std_over_finite_values():
    ms = metrics.mean_std([1.0, 2.0, 3.0, float("nan"), None])
    assert ms["mean"] == 2.0 and ms["std"] == pytest.approx(math.sqrt(2 / 3)) and ms["n"] == 3
    assert metrics.fmt_mean_std(ms) == "2.00 (0.82)"
    assert metrics.fmt_mean_std(metrics.mean_std([])) == "–"


def test_wilcoxon_exact_p_values():
    # all five differences positive: W = 0, exact two-sided p = 2 / 2^5
    a = {f"s{i}": 10.0 + d for i, d in enumerate([1, 2, 3, 4, 5])}
    b = {f"s{i}": 10.0 for i in range(5)}
    t = metrics.paired_test(a, b)
    assert t["n"] == 5 and t["statistic"] == 0 and t["p"] == pytest.approx(2 / 32)
    assert t["median_diff"] == 3
    # differences 1, -2, 3, 4, 5: W- = 2; subsets of ranks with sum <= 2: {}, {1}, {2} -> p = 2*3/32
    a2 = dict(a, s1=8.0)
    assert metrics.paired_test(a2, b)["p"] == pytest.approx(6 / 32)


def test_wilcoxon_uses_common_subjects_and_reports_undefined():
    t = metrics.paired_test({"a": 1.0, "b": 2.0}, {"a": 1.0, "c": 5.0})
    assert t["n"] == 1 and t["p"] is None
    assert metrics.paired_test({"a": 1.0, "b": 2.0}, {"a": 1.0, "b": 2.0})["p"] is None


@pytest.mark.parametrize("y,p,msg", [
    ([1.0, 2.0], [1.0], "differ in length"),
    ([], [], "no test windows"),
    ([1.0, 2.0], [1.0, np.nan], "non-finite"),
])
def test_bad_inputs_are_clear_errors(y, p, msg):
    with pytest.raises(DataError, match=msg):
        metrics.rmse(y, p)


def test_constant_labels_make_nrmse_and_r2_undefined():
    with pytest.raises(DataError, match="constant"):
        metrics.nrmse([3.0, 3.0], [1.0, 2.0])
    with pytest.raises(DataError, match="constant"):
        metrics.r2([3.0, 3.0], [1.0, 2.0])


def test_one_metrics_module_session_accuracy_drops_what_scores_refuses():
    """One module, two documented policies: a session's unsent targets (NaN) are dropped and
    counted by `accuracy`; `scores` (the evaluation's) refuses them."""
    import math

    import pytest

    from gaitcast.errors import DataError
    y = np.array([0.0, 10.0, 20.0, 30.0])
    p = np.array([1.0, np.nan, 19.0, 31.0])
    a = metrics.accuracy(p, y)
    assert a["n"] == 3 and a["dropped"] == 1
    assert math.isclose(a["rmse"], metrics.scores(y[[0, 2, 3]], p[[0, 2, 3]])["rmse"])
    with pytest.raises(DataError, match="non-finite"):
        metrics.scores(y, p)
    assert math.isnan(metrics.accuracy([1.0], [2.0])["rmse"])
