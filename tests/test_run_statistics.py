"""The intervals over runs (inference.run_statistics, fmdp.render.curves) against scipy's own
Student-t and Welch intervals, and the plotting helpers leaving the caller's matplotlib alone."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from scipy import stats

from fmdp.render.curves import mean_band
from inference.run_statistics import difference, estimate, ratio


@pytest.mark.parametrize("n", [2, 3, 4, 30])
def test_an_estimate_is_the_student_t_interval(n):
    values = np.random.default_rng(n).normal(3.0, 2.0, n)
    e = estimate(values)
    low, high = stats.ttest_1samp(values, 0.0).confidence_interval(0.95)
    assert (e.mean, e.runs) == (pytest.approx(values.mean(), abs=1e-12), n)
    assert (e.low, e.high) == (pytest.approx(low, abs=1e-10), pytest.approx(high, abs=1e-10))
    assert e.high - e.low > 2 * 1.96 * values.std(ddof=1) / np.sqrt(n)  # wider than the normal interval


def test_a_difference_is_welchs_interval():
    rng = np.random.default_rng(7)
    a, b = rng.normal(1.0, 1.0, 4), rng.normal(0.0, 3.0, 6)
    d = difference(estimate(a), estimate(b))
    low, high = stats.ttest_ind(a, b, equal_var=False).confidence_interval(0.95)
    assert d.mean == pytest.approx(a.mean() - b.mean(), abs=1e-12)
    assert (d.low, d.high) == (pytest.approx(low, abs=1e-9), pytest.approx(high, abs=1e-9))


def test_a_ratio_is_welchs_interval_on_the_log_scale():
    rng = np.random.default_rng(3)
    a, b = rng.uniform(4, 6, 5), rng.uniform(1, 3, 8)
    r = ratio(estimate(a), estimate(b))
    va, vb = a.var(ddof=1) / a.size / a.mean() ** 2, b.var(ddof=1) / b.size / b.mean() ** 2  # delta method, by hand
    df = (va + vb) ** 2 / (va**2 / (a.size - 1) + vb**2 / (b.size - 1))
    half = stats.t.ppf(0.975, df) * np.sqrt(va + vb)
    center = np.log(a.mean() / b.mean())
    assert (r.mean, r.low, r.high) == (
        pytest.approx(a.mean() / b.mean()),
        pytest.approx(np.exp(center - half)),
        pytest.approx(np.exp(center + half)),
    )


def test_the_curves_band_is_each_columns_interval():
    values = np.random.default_rng(0).normal(size=(3, 5))
    values[0, 4] = np.nan  # two runs in the last column
    mean, half = mean_band(values)
    for j in range(5):
        e = estimate(values[:, j])
        assert mean[j] == pytest.approx(e.mean) and half[j] == pytest.approx((e.high - e.low) / 2)


def test_the_plotting_helpers_leave_the_callers_backend_alone(tmp_path):
    code = (
        "import matplotlib, sys, numpy as np\n"
        "matplotlib.use('pdf')\n"
        "from fmdp.render.curves import plot_panels\n"
        "x = np.arange(10.0)\n"
        f"plot_panels({{'a': {{'run': [(x, x), (x, x + 1)]}}}}, {str(tmp_path / 'p.png')!r})\n"
        "assert matplotlib.get_backend() == 'pdf', matplotlib.get_backend()\n"
        "assert 'matplotlib.pyplot' not in sys.modules\n"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert (tmp_path / "p.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
