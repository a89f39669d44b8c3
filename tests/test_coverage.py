"""Honest uncertainties: 68 % intervals cover the truth in 68 % of synthetic campaigns.

Each check counts how often the interval contains the true value over many seeded synthetic
campaigns and compares the rate with 0.6827 within three binomial standard deviations
(n campaigns: sd = sqrt(p (1 - p) / n)). A too-narrow interval (e.g. k from shots with theta_m
taken as exact: ~35 %) fails; so does a too-wide one.
"""

import math

import numpy as np
import pytest

from labkit.attenuation import AttenuationLaw
from labkit.model import Base, fit_k_from_shots, k_from_attenuation, k_from_beta, theta_m_plateau
from labkit.synth import SynthConfig, draw_shots, draw_theta_m
from tests.independent_campaigns import plateau_campaign

P68 = 0.6826894921370859


def assert_coverage(hits, label):
    n = len(hits)
    rate = float(np.mean(hits))
    sd = math.sqrt(P68 * (1 - P68) / n)
    print(f"{label}: coverage {rate:.3f} over {n} campaigns (nominal {P68:.3f} +/- {sd:.3f})")
    assert abs(rate - P68) < 3 * sd, f"{label}: coverage {rate:.3f} over {n}"
    return rate


#: Campaigns on the plateau with several shots near theta_m, where the fit is informative.
SHOT_CFG = SynthConfig(W_grid=(0.0069, 0.010, 0.020), threshold_scatter_mps2=0.1,
                       theta_grid_deg=(40.0,), shots_min=2, shots_max=3,
                       theta_offsets_deg=(3, 2.5, 2, 1.5, 1.25, 1, 0.75, 0.5, 0.25))


#: Campaigns per scatter, and the fewest campaigns of one status whose coverage is asserted
#: (fewer: printed only; 3 binomial sd at n = 40 is +/- 0.22).
N_CAMPAIGNS = 200
MIN_PER_STATUS = 40


@pytest.mark.slow
@pytest.mark.parametrize("scatter", [0.01, 0.035, 0.1])
def test_k_from_shots_covers_in_every_status_on_independent_campaigns(scatter):
    """50 plateau shots, true k = 0.034, theta_m measured 15 times (sd 0.8 deg), threshold
    scatter s; s = 0.01 gives near-separated campaigns (two thirds separated). The 68 %
    interval must hold the true k in 68 % of the campaigns of each status, separated ones
    included (where the separating interval alone held it in only 23-44 %:
    benchmarks/shot_coverage.py)."""
    by_status: dict = {}
    rng = np.random.default_rng([2026, int(scatter * 1000)])
    for _ in range(N_CAMPAIGNS):
        a, th, y, tm, sem = plateau_campaign(rng, k=0.034, s=scatter)
        fit = fit_k_from_shots(a, th, y, tm, theta_m_err_deg=sem)
        by_status.setdefault(fit.status, []).append(fit.k_low <= 0.034 <= fit.k_high)
        if fit.status == "separated":
            assert not np.isfinite(fit.k)  # a bound is never given as a point value
    tested = 0
    for status, hits in sorted(by_status.items()):
        if len(hits) >= MIN_PER_STATUS:
            assert_coverage(hits, f"k from shots, s = {scatter}, status {status}")
            tested += 1
        else:
            print(f"k from shots, s = {scatter}, status {status}: {np.mean(hits):.3f} over "
                  f"{len(hits)} (too few to test)")
    assert tested >= 1
    assert_coverage([h for v in by_status.values() for h in v], f"k from shots, s = {scatter}")


@pytest.mark.slow
def test_k_from_shots_interval_covers_true_k():
    hits, statuses = [], []
    for seed in range(150):
        rng = np.random.default_rng([seed, 68])
        tm = draw_theta_m(SHOT_CFG, rng)
        shots = draw_shots(SHOT_CFG, rng)
        # measured alpha_peak: the truth plus the reduction's noise (~6 mm/s2 at SNR > 100)
        alpha = shots.alpha_peak_true_mps2.to_numpy() + rng.normal(0, 6e-3, len(shots))
        plateau = theta_m_plateau(tm)
        fit = fit_k_from_shots(alpha, shots.theta_deg.to_numpy(),
                               (shots.outcome == "collapse").to_numpy(), plateau["mean_deg"],
                               theta_m_err_deg=plateau["sem_deg"])
        statuses.append(fit.status)
        hits.append(fit.k_low <= SHOT_CFG.k <= fit.k_high)
    assert statuses.count("fit") >= 0.9 * len(statuses)
    assert_coverage(hits, "k from shots (theta_m nuisance), labkit.synth campaigns")


def test_k_from_attenuation_intervals_cover_true_k():
    """Fit results (beta0, gamma2) drawn from their stated covariance around the truth."""
    rng = np.random.default_rng(2026)
    cov = np.array([[0.05**2, -0.5 * 0.05 * 0.05], [-0.5 * 0.05 * 0.05, 0.05**2]])
    base = Base.rectangle(98e-3, 148e-3)
    k_true = float(k_from_beta(0.33, 1.36, 28e-3, 0.4e-3, base))
    lin_hits, mc_hits = [], []
    for b0, g2 in rng.multivariate_normal([0.33, 1.36], cov, size=400):
        full = np.zeros((4, 4))
        full[2:, 2:] = cov
        law = AttenuationLaw(np.nan, np.nan, b0, g2, full)
        lin = k_from_attenuation(law, base=base, method="linear")
        mc = k_from_attenuation(law, base=base, method="montecarlo", n_draws=4000,
                                seed=int(rng.integers(2**31)))
        lin_hits.append(lin.k_low <= k_true <= lin.k_high)
        mc_hits.append(mc.k_low <= k_true <= mc.k_high)
    assert_coverage(lin_hits, "k from attenuation, linear")
    assert_coverage(mc_hits, "k from attenuation, Monte Carlo")


def test_theta_m_plateau_standard_error_covers_truth():
    cfg = SynthConfig(W_grid=(0.0069, 0.010, 0.020))
    hits = []
    for seed in range(1000):
        rng = np.random.default_rng([seed, 7])
        p = theta_m_plateau(draw_theta_m(cfg, rng))
        hits.append(abs(p["mean_deg"] - cfg.theta_m_plateau_deg) <= p["sem_deg"])
    # 15 measurements: with an estimated standard error the t(14) rate is 0.667
    assert_coverage(hits, "theta_m plateau")


def test_shot_coverage_would_fail_without_the_theta_m_nuisance():
    """The same campaigns, theta_m taken as exact: the interval is too narrow. (The check
    above can fail.)"""
    hits = []
    for seed in range(100):
        rng = np.random.default_rng([seed, 68])
        tm = draw_theta_m(SHOT_CFG, rng)
        shots = draw_shots(SHOT_CFG, rng)
        fit = fit_k_from_shots(shots.alpha_peak_true_mps2.to_numpy(), shots.theta_deg.to_numpy(),
                               (shots.outcome == "collapse").to_numpy(),
                               theta_m_plateau(tm)["mean_deg"])
        hits.append(fit.k_low <= SHOT_CFG.k <= fit.k_high)
    print(f"k from shots, theta_m taken as exact: coverage {np.mean(hits):.3f}")
    assert np.mean(hits) < P68 - 3 * math.sqrt(P68 * (1 - P68) / len(hits))


@pytest.mark.slow
def test_newmark_interval_covers_true_k_on_independent_campaigns():
    """Issue 24: the sliding-block criterion's 68 % interval (the likelihood-ratio set of its
    profile likelihood) holds the true k at its level on campaigns of the independent
    generator whose outcomes follow the closed-form half-sine slide (D_c = 10 nm, k = 0.034;
    the sliding block's design of tests/independent_campaigns.CRITERION_DESIGNS: 60 shots,
    0.1-1 ms, 0.05-2 deg below theta_m), each shot's record sampled at 50 kS/s with 6 mm/s2
    noise. benchmarks/criteria_coverage.py measures it over 40 campaigns (0.62) and 20 of 240
    shots (0.60); here 30 seeded campaigns, within 3 binomial sd of 0.68 (+/- 0.26)."""
    from labkit.model import fit_criterion, pulse_features
    from tests.independent_campaigns import CRITERION_DESIGNS, criterion_campaign

    gen, durations, below = CRITERION_DESIGNS["newmark"]
    fs = 5e4
    t = np.arange(int(5e-3 * fs)) / fs
    hits = []
    for seed in range(30):
        rng = np.random.default_rng([seed, 24])
        alpha, tau, th, y, tm, sem = criterion_campaign(rng, gen, durations=durations,
                                                        below_deg=below)
        feats = [pulse_features(np.where(t < T, a * np.sin(np.pi * t / T), 0.0)
                                + rng.normal(0, 6e-3, t.size), fs)
                 for a, T in zip(alpha, tau, strict=True)]
        fit = fit_criterion("newmark", feats, th, y, tm, theta_m_err_deg=sem)
        hits.append(fit.k_low <= 0.034 <= fit.k_high)
    assert_coverage(hits, "newmark's k (profile likelihood), independent sliding-block campaigns")
