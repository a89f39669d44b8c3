"""k from the shots (issue 35): an interval the data make, not the grid; the fits against an
independent probit (statsmodels); the interval's coverage at k from 0.002 to 0.5.

References:
- statsmodels' Probit (Seabold & Perktold 2010, statsmodels: econometric and statistical
  modeling with Python): a maintained maximum-likelihood probit. The peak criterion
  P(collapse) = Phi((k alpha_peak - a_c) / s) is the probit of the outcome on the columns
  (alpha_peak, -a_c) with no constant, coefficients (k / s, 1 / s); the inclination alone
  Phi((theta - theta_m + delta) / s) the probit on (1, theta - theta_m), coefficients
  (delta / s, 1 / s); arias the peak's with sqrt(I_a) for alpha_peak; newmark and impulse, at
  their fitted k and threshold, the probit on (Y* - a_c), coefficient 1 / s.
- The paper's collapse condition (Takizawa et al., Eq. collapse_condition):
  a_c = g cos(theta) - g sin(theta) / tan(theta_m), written out here, not taken from labkit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import special

from labkit.model import fit_criterion, fit_k_from_shots, pulse_features, shot_likelihood_k
from labkit.model.criteria import _demand, _stack
from labkit.model.k_shots import K_TOP, k_interval, k_prior_sensitivity
from tests.independent_campaigns import G, criterion_campaign, plateau_campaign

sm = pytest.importorskip("statsmodels.api", reason="statsmodels (the test extra) is the oracle")

P68 = 0.6826894921370859
FS = 5e4


def a_c(theta_deg, theta_m_deg):
    """The paper's critical acceleration [m/s2], written out (not labkit's)."""
    t, tm = np.radians(theta_deg), np.radians(theta_m_deg)
    return G * np.cos(t) - G * np.sin(t) / np.tan(tm)


def _probit(y, X):
    res = sm.Probit(y.astype(float), X).fit(disp=0, method="newton", maxiter=200, tol=1e-12)
    return res.params, float(res.llf)


def _half_sines(alpha, tau, rng, noise=6e-3):
    feats = []
    for a, T in zip(alpha, tau, strict=True):
        t = np.arange(int(max(3 * T, 2e-3) * FS)) / FS
        x = np.where(t < T, a * np.sin(np.pi * t / T), 0.0) + rng.normal(0, noise, t.size)
        feats.append(pulse_features(x, FS))
    return feats


def _campaign(seed=(35, 1), n=120, s=0.3):
    rng = np.random.default_rng(list(seed))
    alpha, th, y, tm, _ = plateau_campaign(rng, k=0.034, s=s, n_shots=n)
    return alpha, th, y, tm


# ----------------------------------------------------------------------------- the oracle
def test_peak_and_k_from_the_shots_are_statsmodels_probit():
    """k, s and log L of the peak criterion (fit_k_from_shots and fit_criterion('peak')) are
    statsmodels' probit on (alpha_peak, -a_c) without a constant (120 shots; measured when
    written: k 0.0350, s 0.30, log L -40.6; relative 1e-4 on k and s, 1e-6 on log L)."""
    alpha, th, y, tm = _campaign()
    (b1, b2), llf = _probit(y, np.column_stack([alpha, -a_c(th, tm)]))
    k_sm, s_sm = b1 / b2, 1.0 / b2
    f = fit_k_from_shots(alpha, th, y, tm)
    assert f.status == "fit"
    assert f.k == pytest.approx(k_sm, rel=1e-4) and f.s_mps2 == pytest.approx(s_sm, rel=1e-4)
    assert f.loglike == pytest.approx(llf, abs=1e-6)
    rng = np.random.default_rng(3)
    feats = _half_sines(alpha, np.full(alpha.size, 0.5e-3), rng, noise=0.0)
    # the criterion reads each record's alpha_peak between samples: the oracle gets the same
    alpha_read = np.array([ft.alpha for ft in feats])
    (b1, b2), llf = _probit(y, np.column_stack([alpha_read, -a_c(th, tm)]))
    c = fit_criterion("peak", feats, th, y, tm)
    assert c.k == pytest.approx(b1 / b2, rel=1e-4) and c.s_mps2 == pytest.approx(1 / b2, rel=1e-4)
    assert c.loglik == pytest.approx(llf, abs=1e-6)


def test_arias_is_statsmodels_probit_on_the_root_of_the_intensity():
    """arias: c sqrt(I_a) in place of k alpha_peak (durations 0.25-1 ms so that it differs
    from the peak): c, s, log L as statsmodels' (relative 1e-4, log L 1e-6)."""
    rng = np.random.default_rng([35, 2])
    alpha, tau, th, y, tm, _ = criterion_campaign(rng, "peak", s=0.1, n_shots=120,
                                                  durations=(0.25e-3, 1e-3))
    feats = _half_sines(alpha, tau, rng)
    root = np.sqrt(np.array([f.arias_mps for f in feats]))
    (b1, b2), llf = _probit(y, np.column_stack([root, -a_c(th, tm)]))
    c = fit_criterion("arias", feats, th, y, tm)
    assert c.status == "fit"
    assert c.k == pytest.approx(b1 / b2, rel=1e-4) and c.s_mps2 == pytest.approx(1 / b2, rel=1e-4)
    assert c.loglik == pytest.approx(llf, abs=1e-6)


def test_angle_is_statsmodels_probit_on_the_distance_below_theta_m():
    """The inclination alone: delta and s [deg] and log L as statsmodels' probit on
    (1, theta - theta_m) (relative 1e-5, log L 1e-7), and its delta interval holds the
    maximum."""
    alpha, th, y, tm = _campaign(seed=[35, 3])
    (b0, b1), llf = _probit(y, np.column_stack([np.ones_like(th), th - tm]))
    f = fit_criterion("angle", [None] * len(th), th, y, tm)
    assert f.status == "fit" and f.n_params == 2
    assert f.threshold == pytest.approx(b0 / b1, rel=1e-5)
    assert f.s_deg == pytest.approx(1 / b1, rel=1e-5)
    assert f.loglik == pytest.approx(llf, abs=1e-7)
    assert f.threshold_low < f.threshold < f.threshold_high
    assert f.aic == pytest.approx(4 - 2 * llf, abs=1e-6)
    assert not np.isfinite(f.k)  # it reads no pulse


@pytest.mark.parametrize("name", ["newmark", "impulse"])
def test_time_course_fits_are_statsmodels_probit_at_their_maximum(name):
    """newmark and impulse: at the fitted k and threshold, statsmodels' probit on
    (Y* - a_c) without a constant gives the fitted s and log L (relative 1e-4, 1e-6), and
    on a 5 x 5 grid of k and threshold about the maximum (+/- 10 %) no point has a higher
    statsmodels log-likelihood (1e-6): the maximum is the likelihood's."""
    rng = np.random.default_rng([35, 4])
    alpha, tau, th, y, tm, _ = criterion_campaign(rng, "newmark", s=0.05, n_shots=120,
                                                  durations=(0.1e-3, 1e-3),
                                                  below_deg=(0.05, 2.0))
    feats = _half_sines(alpha, tau, rng)
    f = fit_criterion(name, feats, th, y, tm)
    assert f.status == "fit"
    peak, arias, nm, imp, al = _stack(feats)
    mu = np.tan(np.radians(np.full(th.shape, tm)))
    ac = a_c(th, tm)

    def sm_at(k, p):
        d = _demand(name, k, p, peak, arias, nm, imp, mu, al) - ac
        (b,), llf = _probit(y, d[:, None])
        return 1.0 / b, llf

    s_sm, llf = sm_at(f.k, f.threshold)
    assert f.s_mps2 == pytest.approx(s_sm, rel=1e-4)
    assert f.loglik == pytest.approx(llf, abs=1e-6)
    for fk in (0.9, 0.95, 1.0, 1.05, 1.1):
        for fp in (0.9, 0.95, 1.0, 1.05, 1.1):
            if f.k * fk <= 1.0:
                assert sm_at(f.k * fk, f.threshold * fp)[1] <= f.loglik + 1e-6


# ------------------------------------------------------------------ the interval's range
def _far_campaign(rng, k, n=60, n_far=6):
    """Shots that straddle the boundary at k (inclinations scaled with k, the scatter with k)
    and ``n_far`` weak shots far below theta_m (10-25 deg below, alpha_peak 0.2-1 m/s2):
    the shots that made the old grid's k_max (4 x the largest k at which a shot flips)
    large. Returns alpha, theta, collapse, theta_m mean and its s.e."""
    scale = k / 0.034
    below = (0.05 * scale, min(3.0 * scale, 40.0))
    alpha, th, y, tm, sem = plateau_campaign(rng, k=k, s=0.035 * scale, n_shots=n,
                                             below_deg=below)
    th_far = 68.4 - rng.uniform(10.0, 25.0, n_far)
    a_far = rng.uniform(0.2, 1.0, n_far)
    eps = 0.035 * scale * rng.standard_normal(n_far)
    y_far = k * a_far > a_c(th_far, 68.4) + eps
    return (np.concatenate([alpha, a_far]), np.concatenate([th, th_far]),
            np.concatenate([y, y_far]), tm, sem)


def _old_grid_interval(alpha, th, y, tm, sem, level=P68):
    """The interval as it was before issue 35 (the negative control): k uniform on three
    decades below k_max = 4 x the largest k at which a shot flips, s uniform on
    (0, s_max], theta_m integrated; the coarse pass over that range, as
    labkit/model/k_shots.py had it (a2072bf)."""
    m = a_c(th, tm)
    pos = m > 0
    k_max = 4.0 * float((m[pos] / alpha[pos]).max())
    s_max = float(np.abs(m).max())
    sign = np.where(y, 1.0, -1.0)
    offs = np.linspace(-3.5, 3.5, 11) * sem
    mt = np.stack([a_c(th, tm + o) for o in offs], axis=1)
    pt = np.exp(-0.5 * (offs / sem) ** 2)
    k = np.exp(np.linspace(math.log(k_max * 1e-3), math.log(k_max), 160))
    sg = np.exp(np.linspace(math.log(s_max * 1e-4), math.log(s_max), 24))
    z = (k[:, None, None, None] * alpha - mt.T[None, None]) / sg[None, :, None, None]
    logl = special.log_ndtr(z * sign).sum(-1)
    w = (np.exp(logl - logl.max()) * pt * k[:, None, None] * sg[None, :, None]).sum(axis=(1, 2))
    c = np.cumsum(w) / w.sum()
    return (float(np.interp(0.5 - level / 2, c, k)), float(np.interp(0.5 + level / 2, c, k)))


def test_far_shots_no_longer_set_the_interval():
    """One campaign at k = 0.01 with six weak shots 10-25 deg below theta_m (the committed
    DEM wet campaign's case: maximum likelihood 0.0216 against '0.156-0.159'): the old grid
    starts above the truth and the maximum; the new interval holds the maximum, its median
    lies within 2x of the truth, and k_flat, the grid's start, lies below it by decades."""
    rng = np.random.default_rng([35, 10])
    alpha, th, y, tm, sem = _far_campaign(rng, 0.01)
    old = _old_grid_interval(alpha, th, y, tm, sem)
    f = fit_k_from_shots(alpha, th, y, tm, theta_m_err_deg=sem)
    assert f.status == "fit" and f.bound == "two-sided"
    assert old[0] > f.k and old[0] > 0.01  # the old grid's lower end above the maximum
    assert f.k_low <= f.k <= f.k_high
    # (whether it holds the truth is a rate: the coverage test below; here it is near it)
    assert 0.5 * 0.01 < f.k_median < 2 * 0.01
    post = shot_likelihood_k(alpha, th, y, tm, theta_m_err_deg=sem)
    assert post["k_flat"] < 1e-3 * f.k_low
    assert f.prior == "k uniform on (0, 1]" and "uniform on (0, 1]" in f.interval_method


def test_uniform_prior_interval_is_the_brute_force_one():
    """The interval under the uniform prior against a brute-force integral: k in 3,000 cells
    linear in (0, 0.2], s in 400 cells linear in (0, s_max] (no log grid, no passes),
    theta_m exact; the 16th, 50th and 84th percentiles agree to 1 % of the interval's width."""
    alpha, th, y, tm = _campaign(seed=[35, 5], n=60, s=0.05)
    m = a_c(th, tm)
    s_max = float(np.abs(m).max())
    sign = np.where(y, 1.0, -1.0)
    nk, ns = 3000, 400
    dk, ds = 0.2 / nk, s_max / ns
    k = np.arange(nk) * dk + dk / 2  # cell midpoints
    sg = np.arange(ns) * ds + ds / 2
    logl = np.concatenate([special.log_ndtr(sign * (kc[:, None, None] * alpha - m)
                                            / sg[None, :, None]).sum(-1)
                           for kc in np.array_split(k, 30)])
    lk = np.log(np.exp(logl - logl.max()).sum(axis=1))
    c = np.concatenate([[0.0], np.cumsum(np.exp(lk))])  # at the cells' edges
    c /= c[-1]
    edges = np.arange(nk + 1) * dk
    ref = [float(np.interp(p, c, edges)) for p in (0.5 - P68 / 2, 0.5, 0.5 + P68 / 2)]
    post = shot_likelihood_k(alpha, th, y, tm)
    iv = k_interval(post)
    assert iv["bound"] == "two-sided"
    width = ref[2] - ref[0]
    for got, want in zip((iv["k_low"], iv["k_median"], iv["k_high"]), ref, strict=True):
        assert abs(got - want) < 0.01 * width


def test_one_sided_where_the_inclination_alone_explains_the_shots():
    """Outcomes by the inclination alone (the pulse plays no part: k = 0): the shots bound k
    from above only; the interval says 'k < ...' with k_low = 0, the 95 % bound above the
    68 % one, and the maximum, where there is one, inside it; the text on the page is a
    one-sided bound."""
    from labkit.analysis import k_shots_text

    rng = np.random.default_rng([35, 6])
    alpha, th, y, tm, sem = plateau_campaign(rng, k=0.0, s=0.1, n_shots=40,
                                             below_deg=(0.05, 1.5))
    f = fit_k_from_shots(alpha, th, y, tm)
    assert f.bound == "upper" and f.k_low == 0.0 and f.k95[0] == 0.0
    assert 0 < f.k_high < f.k95[1] < K_TOP
    if f.status == "fit":
        assert f.k <= f.k_high
    assert "k < " in k_shots_text(f) and "one-sided" in k_shots_text(f)


def test_bounded_below_only_where_every_shot_collapsed():
    """Every shot a collapse: k > ... (68 %), no upper end from the shots (inf)."""
    rng = np.random.default_rng([35, 7])
    alpha, th, y, tm, sem = plateau_campaign(rng, k=0.5, s=0.05, n_shots=20,
                                             below_deg=(0.2, 2.0))
    assert y.all()
    f = fit_k_from_shots(alpha, th, y, tm)
    assert f.status == "one_class" and f.bound == "lower"
    assert f.k_low > 0 and math.isinf(f.k_high) and math.isinf(f.k95[1])


def test_prior_sensitivity_is_reported_and_moves_where_the_data_are_weak():
    """The sensitivity rows: five alternative priors; on a strong campaign (120 shots) the
    interval moves by less than 0.3 of its width under any of them; on a one-sided campaign
    a log-uniform prior over six decades moves the upper bound by more than half of it (the
    bound is set by the prior there, and the page says how much)."""
    alpha, th, y, tm = _campaign(seed=[35, 8], n=120, s=0.05)
    post = shot_likelihood_k(alpha, th, y, tm)
    sens = k_prior_sensitivity(post)
    assert len(sens["alternatives"]) == 5
    assert sens["largest_shift"] < 0.3
    rng = np.random.default_rng([35, 6])
    alpha, th, y, tm, sem = plateau_campaign(rng, k=0.0, s=0.1, n_shots=40,
                                             below_deg=(0.05, 1.5))
    weak = k_prior_sensitivity(shot_likelihood_k(alpha, th, y, tm))
    assert weak["default"]["bound"] == "upper"
    assert weak["largest_shift"] > 0.5
    f = fit_k_from_shots(alpha, th, y, tm)
    assert f.prior_sensitivity["largest_shift"] == pytest.approx(weak["largest_shift"])


# --------------------------------------------------------------------------- coverage
N_COVERAGE = 60


@pytest.mark.slow
@pytest.mark.parametrize("k_true", [0.002, 0.01, 0.034, 0.1, 0.5])
def test_interval_covers_from_k_0002_to_05_with_far_shots(k_true):
    """Campaigns of the independent generator at true k from 0.002 to 0.5 (60 shots that
    straddle the boundary, inclinations and scatter scaled with k, theta_m measured 15 times,
    plus six weak shots 10-25 deg below theta_m): the 68 % interval holds the true k in 68 %
    of 60 campaigns within 3 binomial sd (0.18; measured when written on 40 campaigns each:
    0.57, 0.65, 0.60, 0.62, 0.68 from k = 0.002 up). The old grid (three decades below 4 x
    the largest flip) is the negative control: at k = 0.002 and 0.01 it covered none of 40."""
    rng = np.random.default_rng([35, int(k_true * 1e4)])
    hits, old_hits = [], []
    for _ in range(N_COVERAGE):
        alpha, th, y, tm, sem = _far_campaign(rng, k_true)
        f = fit_k_from_shots(alpha, th, y, tm, theta_m_err_deg=sem)
        hits.append(f.k_low <= k_true <= f.k_high)
        lo, hi = _old_grid_interval(alpha, th, y, tm, sem)
        old_hits.append(lo <= k_true <= hi)
    sd = math.sqrt(P68 * (1 - P68) / N_COVERAGE)
    rate, old = float(np.mean(hits)), float(np.mean(old_hits))
    print(f"k = {k_true}: coverage {rate:.2f} (old grid {old:.2f}) over {N_COVERAGE}")
    assert abs(rate - P68) < 3 * sd, rate
    if k_true <= 0.01:
        assert old < P68 - 3 * sd, old
