"""The adaptive design (labkit.model.design, issue 24): where the next shots tell the
criteria apart.

References:
- Newmark (1965), Geotechnique 15, 139: the rigid block's equation is linear in the pulse and
  the yield together, so D(c a, c y) = c D(a, y); the impulse above a level scales alike, and
  Arias' I_a = pi / (2 g) int a^2 dt by c^2 (Arias 1970).
- Box & Hill (1967), Technometrics 9, 57: a shot discriminates between two models where their
  predictions differ; for two probit models of one scatter s, Phi((y1 - m) / s) -
  Phi((y2 - m) / s) is largest where the margin m is midway between y1 and y2.
"""

import math

import numpy as np
import pytest
from scipy import special

from labkit.model import compare_criteria, pulse_features
from labkit.model.block import collapse_margin
from labkit.model.design import (
    MIN_DIFFERENCE,
    collapse_probabilities,
    discrimination_scores,
    scaled_features,
    suggest_shots,
)
from tests.independent_campaigns import criterion_campaign

FS = 5e4


def _record(A, T, rng=None, noise=6e-3):
    t = np.arange(int(5e-3 * FS)) / FS
    x = np.where(t < T, A * np.sin(np.pi * t / T), 0.0)
    return x if rng is None else x + rng.normal(0, noise, t.size)


@pytest.mark.parametrize("c", [0.3, 1.7, 12.0])
def test_scaled_features_are_the_features_of_the_scaled_record(c):
    """Newmark's block, the impulse above a level and Arias intensity of c a(t), from the
    tables of a(t): equal to tabulating c a(t) itself (1e-12 relative; the tables are at
    fixed fractions of the peak, so the levels scale with the record)."""
    rng = np.random.default_rng(5)
    x = _record(8.2, 0.4e-3, rng)
    f, ref = scaled_features(pulse_features(x, FS), c), pulse_features(c * x, FS)
    assert f.peak_mps2 == pytest.approx(ref.peak_mps2, rel=1e-12)
    assert f.alpha == pytest.approx(ref.alpha, rel=1e-12)
    assert f.arias_mps == pytest.approx(ref.arias_mps, rel=1e-12)
    assert f.duration_s == ref.duration_s
    np.testing.assert_allclose(f.newmark_m, ref.newmark_m, rtol=1e-12, atol=0)
    np.testing.assert_allclose(f.impulse_mps, ref.impulse_mps, rtol=1e-12, atol=0)
    with pytest.raises(ValueError, match="c: expected > 0"):
        scaled_features(f, 0.0)


def test_probabilities_are_the_fits_likelihood():
    """The collapse probabilities at the shots' own inclinations reproduce each criterion's
    maximised log-likelihood (sum of log P over collapses and log (1 - P) over craters, plus
    theta_m's Gaussian term, the fit's nuisance parameter; 1e-9 absolute): the design reads the
    very model the comparison fitted, computed by another path (numpy here, the compiled pass
    there)."""
    rng = np.random.default_rng([24, 3])
    alpha, tau, th, y, tm, sem = criterion_campaign(rng, "newmark", durations=(1e-4, 1e-3),
                                                    below_deg=(0.05, 2.0))
    feats = [pulse_features(_record(a, T, rng), FS) for a, T in zip(alpha, tau, strict=True)]
    cmp = compare_criteria(feats, th, y, tm, theta_m_err_deg=sem)
    P = collapse_probabilities(cmp["criteria"], feats, th)
    assert set(P) == {"angle", "peak", "newmark", "impulse", "arias"}
    for name, p in P.items():
        f = cmp["criteria"][name]
        dz = (f["theta_m_deg"] - tm) / sem
        logl = np.sum(np.log(np.where(y, p, 1.0 - p))) - 0.5 * dz * dz
        assert logl == pytest.approx(f["loglik"], abs=1e-9), name


def _fit(k, s, tm, aic=10.0):
    return {"k": k, "s_mps2": s, "threshold": float("nan"), "theta_m_deg": tm, "aic": aic}


def test_score_peaks_midway_between_two_rival_boundaries():
    """Two rivals that differ in k alone (the peak with k1; Arias with c set so that its
    demand is k2 alpha_peak on this pulse), equal scatter, equal AIC: the score is
    w^2 (Phi((k1 alpha - m) / s) - Phi((k2 alpha - m) / s))^2 (w = 1/2), largest where the
    margin m = g sin(theta_m - theta) / sin(theta_m) is (k1 + k2) alpha / 2 (Box & Hill's
    criterion for two models; one grid step of 0.025 deg)."""
    tm, s, k1, k2, a = 68.4, 0.02, 0.03, 0.05, 8.0
    f = pulse_features(_record(a, 0.5e-3), FS)
    c = k2 * f.alpha / math.sqrt(f.arias_mps)
    cmp = {"criteria": {"peak": _fit(k1, s, tm), "arias": _fit(c, s, tm)},
           "delta_aic": {"peak": 0.0, "arias": 0.0}}
    off = np.linspace(0.0, 6.0, 241)
    sc = discrimination_scores(cmp, [f], tm, off, alpha_like=[f.alpha] * 10)[:, 0]
    m = collapse_margin(tm - off, tm)
    want = 0.25 * (special.ndtr((k1 * f.alpha - m) / s)
                   - special.ndtr((k2 * f.alpha - m) / s)) ** 2
    np.testing.assert_allclose(sc, want, rtol=1e-10, atol=1e-15)
    best = off[int(np.argmax(sc))]
    mid = np.interp(0.5 * (k1 + k2) * f.alpha, m, off)  # m rises with the offset
    assert abs(best - mid) <= 0.025
    # the suggestions go there: seeded draws proportional to score^4
    design = suggest_shots(cmp, [f], tm, 20, np.random.default_rng(0), run_ids=["R7"])
    nxt = design["shots"]
    assert design["largest_difference"] > 0.99 and "disagree most" in design["verdict"]
    assert len(nxt) == 20 and {r["like"] for r in nxt} == {"R7"}
    # ... between the two boundaries (there one criterion says collapse, the other not)
    lo, hi = np.interp([k1 * f.alpha, k2 * f.alpha], m, off)
    assert all(lo < r["below_theta_m_deg"] < hi for r in nxt)
    assert all(r["theta_deg"] == pytest.approx(tm - r["below_theta_m_deg"]) for r in nxt)
    assert [r["score"] for r in nxt] == sorted((r["score"] for r in nxt), reverse=True)
    r = nxt[0]  # one amplitude here: P is the criterion's at the shot's own alpha_peak
    mr = collapse_margin(r["theta_deg"], tm)
    assert r["p_collapse"]["peak"] == pytest.approx(special.ndtr((k1 * f.alpha - mr) / s))
    assert design == suggest_shots(cmp, [f], tm, 20, np.random.default_rng(0),
                                   run_ids=["R7"])


def test_nothing_to_tell_apart_suggests_nothing():
    """One criterion fitted (the others unfitted, AIC NaN): no rival, every score zero, no
    shot suggested, and said; two that predict alike: none suggested, said; a criterion far
    behind (dAIC 60) weighs e^-30 and scores near zero."""
    tm = 68.4
    f = pulse_features(_record(8.0, 0.5e-3), FS)
    nan = float("nan")
    one = {"criteria": {"peak": _fit(0.03, 0.02, tm), "arias": _fit(nan, 0.02, tm, aic=nan)},
           "delta_aic": {"peak": 0.0}}
    assert not discrimination_scores(one, [f], tm).any()
    got = suggest_shots(one, [f], tm, 5, np.random.default_rng(0))
    assert got["shots"] == [] and "fewer than two criteria" in got["verdict"]
    # two rivals that predict alike (k 0.1 % apart: P differs by < 0.05 everywhere)
    c = 0.03003 * f.alpha / math.sqrt(f.arias_mps)
    alike = {"criteria": {"peak": _fit(0.03, 0.02, tm), "arias": _fit(c, 0.02, tm)},
             "delta_aic": {"peak": 0.0, "arias": 0.0}}
    got = suggest_shots(alike, [f], tm, 5, np.random.default_rng(0))
    assert got["shots"] == [] and got["largest_difference"] < MIN_DIFFERENCE
    assert "predict every candidate alike" in got["verdict"]
    c = 0.05 * f.alpha / math.sqrt(f.arias_mps)
    far = {"criteria": {"peak": _fit(0.03, 0.02, tm), "arias": _fit(c, 0.02, tm, 70.0)},
           "delta_aic": {"peak": 0.0, "arias": 60.0}}
    assert discrimination_scores(far, [f], tm).max() < 1e-12
    with pytest.raises(ValueError, match="n: expected >= 0"):
        suggest_shots(far, [f], tm, -1, np.random.default_rng(0))


def test_a_theta_m_per_shot_puts_each_candidate_below_its_own():
    """With theta_m per shot (the analysis' W-interpolated rule) a candidate like shot j is
    shot at shot j's water content: its inclination is theta_m[j] - offset, and its margins
    use theta_m[j] (the probabilities of a shot at 68.4 deg and of its copy at 60 deg, both
    the same offset below their own theta_m, differ as their a_c do)."""
    tm = np.array([68.4, 60.0])
    s, k1, k2 = 0.02, 0.03, 0.05
    f = pulse_features(_record(8.0, 0.5e-3), FS)
    c = k2 * f.alpha / math.sqrt(f.arias_mps)
    cmp = {"criteria": {"peak": _fit(k1, s, float("nan")), "arias": _fit(c, s, float("nan"))},
           "delta_aic": {"peak": 0.0, "arias": 0.0}}
    design = suggest_shots(cmp, [f, f], tm, 30, np.random.default_rng(3), run_ids=["A", "B"])
    assert {r["like"] for r in design["shots"]} == {"A", "B"}
    for r in design["shots"]:
        assert r["theta_deg"] == pytest.approx(tm[r["index"]] - r["below_theta_m_deg"])
        m = collapse_margin(r["theta_deg"], tm[r["index"]])
        assert r["p_collapse"]["peak"] == pytest.approx(special.ndtr((k1 * f.alpha - m) / s))
