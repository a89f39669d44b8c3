"""Where to shoot next to tell the criteria apart (issue 24): an adaptive design.

A campaign shot where the outcome changes under the peak criterion tells the criteria apart
poorly (measured: benchmarks/criteria_coverage.py; 60 sliding-block shots prefer the sliding
block in 0.35 of campaigns). The criteria fitted so far each predict every shot's chance to
collapse, P_c = Phi((Y*_c - a_c) / s_c) (the likelihood of :mod:`.criteria`); where they
predict alike a shot says nothing about which is right, where they differ it does. So the
next shots go where the criteria, weighted by how well each explains the shots so far,
disagree most: Box & Hill's discrimination design (Box & Hill 1967, Technometrics 9, 57;
their criterion for two rival models, the expected divergence of their predictions, here
the squared difference of the two collapse probabilities, summed over pairs with the
Akaike weights w_c ~ exp(-dAIC_c / 2) of Burnham & Anderson 2002, Sec. 2.9).

What a lab can choose and what it cannot: the inclination theta, and the projectile and water
content (so the pulse's shape and duration: a shot like one already recorded). The pulse's
amplitude scatters from shot to shot, so each candidate's score is averaged over amplitudes
like the campaign's: the candidate pulse scaled so that its alpha_peak takes the campaign's
alpha_peak deciles (a record scaled by c scales the peak, the impulse and the sliding
block's displacement at a level scaled alike by c, and Arias intensity by c^2).

The next shots are drawn at random (seeded) from the candidates with probability
proportional to the score raised to :data:`SCORE_POWER`, so that a batch spreads over the
regions where the criteria disagree instead of repeating one shot.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
from scipy import special

from ..constants import STANDARD_GRAVITY_MPS2
from .block import collapse_margin
from .criteria import PulseFeatures, _demand, _stack

__all__ = ["scaled_features", "collapse_probabilities", "discrimination_scores",
           "suggest_shots", "SCORE_POWER", "DESIGN_OFFSETS_DEG", "MIN_DIFFERENCE"]

#: Exponent of the score in the draw of the next shots. Chosen on prototypes (20 seeded
#: sliding-block campaigns of 60 shots each, candidates half-sines of six durations): the
#: sliding block preferred in 0.50 of campaigns drawn by the score (30 shots, then 3 rounds of
#: 10), 0.65 by score^4 (20, then 4 of 10), 0.60 by score^16 (20, then 5 of 8); with this
#: module's candidates, the recorded pulses, 0.65 of 40 (benchmarks/criteria_coverage.py,
#: newmark-adaptive).
SCORE_POWER = 4.0

#: Inclinations the design may choose, in degrees below theta_m: 0 to 6 deg in 0.025 deg.
DESIGN_OFFSETS_DEG = np.linspace(0.0, 6.0, 241)

#: Below this largest difference of two criteria's collapse probabilities no candidate can
#: tell them apart and no shot is suggested.
MIN_DIFFERENCE = 0.05

#: Amplitude deciles each candidate is averaged over.
AMPLITUDE_QUANTILES = np.linspace(0.1, 0.9, 9)


def scaled_features(f: PulseFeatures, c: float) -> PulseFeatures:
    """The features of the record c a(t) [c > 0, -]: the peak, alpha_peak, the impulse and
    the displacement at a level (a fixed fraction of the peak) scale by c, Arias intensity by
    c^2, the duration not at all (Newmark's block is linear in the pulse and the yield
    together: D(c a, c y) = c D(a, y))."""
    if not c > 0:
        raise ValueError(f"c: expected > 0, got {c!r}")
    return replace(f, peak_mps2=c * f.peak_mps2, arias_mps=c * c * f.arias_mps,
                   newmark_m=c * np.asarray(f.newmark_m, float),
                   impulse_mps=c * np.asarray(f.impulse_mps, float),
                   alpha_peak_mps2=None if f.alpha_peak_mps2 is None else c * f.alpha_peak_mps2)


def collapse_probabilities(fits: dict, features, theta_deg, theta_m_deg=None,
                           g: float = STANDARD_GRAVITY_MPS2) -> dict:
    """Each fitted criterion's chance that each shot collapses, Phi((Y* - a_c) / s).

    Parameters
    ----------
    fits : dict
        name -> CriterionFit dict (:func:`~labkit.model.criteria.compare_criteria`'s
        ``criteria``); unfitted ones are left out.
    features : sequence of PulseFeatures
        The shots' pulses.
    theta_deg : array_like
        Their inclinations [deg]; broadcast against the shots (an array of shape (m, 1)
        gives m inclinations for every pulse).
    theta_m_deg : float or array_like, optional
        Maximum stable angle [deg] of the margins, scalar or per shot; default each
        criterion's own (fitted, where theta_m was a nuisance parameter).

    Returns
    -------
    dict
        name -> array of probabilities, of the broadcast shape.
    """
    stacked = _stack(list(features))
    th = np.asarray(theta_deg, float)
    out = {}
    for name, f in fits.items():
        tm = f.get("theta_m_deg") if theta_m_deg is None else theta_m_deg
        p = _probability(name, f, stacked, th, tm, g)
        if p is not None:
            out[name] = p
    return out


def _probability(name: str, f: dict, stacked: tuple, th, tm, g: float):
    """:func:`collapse_probabilities` of one criterion on :func:`_stack`'s arrays; None where
    the criterion is unfitted."""
    if name == "angle":  # the inclination alone: Phi((theta - (theta_m - delta)) / s)
        if not (np.isfinite(f.get("aic", np.nan)) and f.get("s_deg", 0) > 0):
            return None
        tm = np.broadcast_to(np.asarray(tm, float), stacked[0].shape)
        return special.ndtr((th - tm + f["threshold"]) / f["s_deg"])
    if not (np.isfinite(f.get("aic", np.nan)) and np.isfinite(f["k"]) and f["s_mps2"] > 0):
        return None
    peak, arias, nm, imp, alpha = stacked
    tm = np.broadcast_to(np.asarray(tm, float), peak.shape)
    mu = np.tan(np.deg2rad(tm))
    p = f["threshold"] if np.isfinite(f["threshold"]) else 1.0
    y = _demand(name, f["k"], p, peak, arias, nm, imp, mu, alpha)
    return special.ndtr((y - collapse_margin(th, tm, g)) / f["s_mps2"])


def _weights(cmp: dict) -> dict:
    d = cmp["delta_aic"]
    w = {c: math.exp(-0.5 * v) for c, v in d.items() if np.isfinite(v)}
    tot = sum(w.values())
    return {c: v / tot for c, v in w.items()}


def _criterion_theta_m(fit: dict, theta_m_deg, n: int) -> np.ndarray:
    """theta_m [deg] per shot a criterion's margins use: its fitted value where the campaign's
    is one scalar (theta_m a nuisance parameter), else the campaign's per shot."""
    tm = fit["theta_m_deg"] if np.ndim(theta_m_deg) == 0 else theta_m_deg
    return np.broadcast_to(np.asarray(tm, float), (n,))


def _design_table(cmp: dict, features, theta_m_deg, offsets_deg, alpha_like, g):
    """(score, {criterion: P averaged over the amplitudes}, the largest difference of two
    criteria's averaged P), each of shape (len(offsets_deg), len(features))."""
    features = list(features)
    n = len(features)
    w = _weights(cmp)
    names = [c for c in w if c in cmp["criteria"]]
    off = np.asarray(offsets_deg, float)[:, None]
    alpha = np.array([f.alpha for f in features], float)
    like = alpha if alpha_like is None else np.asarray(alpha_like, float)
    targets = np.quantile(like[like > 0], AMPLITUDE_QUANTILES)
    theta = np.broadcast_to(np.asarray(theta_m_deg, float), (n,))[None, :] - off
    fits = {c: cmp["criteria"][c] for c in names}
    score = np.zeros((off.shape[0], n))
    mean_p = {}
    ok = alpha > 0
    for q in targets:
        stacked = _stack([scaled_features(f, q / a) if a > 0 else f
                          for f, a in zip(features, alpha, strict=True)])
        P = {}
        for c in names:
            pc = _probability(c, fits[c], stacked, theta,
                              _criterion_theta_m(fits[c], theta_m_deg, n), g)
            if pc is not None:
                P[c] = pc
                mean_p[c] = mean_p.get(c, 0.0) + pc / len(targets)
        got = list(P)
        for i, a in enumerate(got):
            for b in got[i + 1:]:
                score += w[a] * w[b] * (P[a] - P[b]) ** 2
    score /= len(targets)
    score[:, ~ok] = 0.0  # a shot with no pulse is no candidate
    got = list(mean_p)
    spread = np.zeros_like(score)
    for i, a in enumerate(got):
        for b in got[i + 1:]:
            spread = np.maximum(spread, np.abs(mean_p[a] - mean_p[b]))
    spread[:, ~ok] = 0.0
    return score, mean_p, spread


def discrimination_scores(cmp: dict, features, theta_m_deg, offsets_deg=DESIGN_OFFSETS_DEG,
                          alpha_like=None, g: float = STANDARD_GRAVITY_MPS2) -> np.ndarray:
    """The design's score of a shot like each recorded one at each inclination.

    Score(theta, j) = sum over pairs of criteria a < b of w_a w_b (P_a - P_b)^2, averaged
    over the amplitudes (pulse j scaled to alpha_peak at the deciles of ``alpha_like``,
    default the shots' own alpha_peak), w the Akaike weights, P the collapse probabilities
    (:func:`collapse_probabilities`) at theta = theta_m - offset. Zero where one criterion
    holds all the weight.

    Parameters
    ----------
    cmp : dict
        :func:`~labkit.model.criteria.compare_criteria`'s result on these shots.
    features : sequence of PulseFeatures
        The recorded shots, the candidates' pulse shapes.
    theta_m_deg : float or array_like
        The campaign's theta_m [deg], scalar or per shot (a candidate like shot j is shot at
        shot j's water content), as the criteria were fitted with; the inclinations are
        theta_m - offset. Where it is a scalar each criterion's margin uses its own fitted
        theta_m (the nuisance parameter's maximum).
    offsets_deg : array_like
        Inclinations to score, in degrees below theta_m [deg].
    alpha_like : array_like, optional
        alpha_peak [m/s2] of the amplitudes a shot may get.

    Returns
    -------
    ndarray, shape (len(offsets_deg), len(features))
    """
    return _design_table(cmp, features, theta_m_deg, offsets_deg, alpha_like, g)[0]


def suggest_shots(cmp: dict, features, theta_m_deg, n: int, rng: np.random.Generator,
                  run_ids=None, offsets_deg=DESIGN_OFFSETS_DEG, alpha_like=None,
                  power: float = SCORE_POWER, g: float = STANDARD_GRAVITY_MPS2) -> dict:
    """The next ``n`` shots: drawn from the candidates (a shot like recorded shot j, at
    theta_m - offset) with probability proportional to :func:`discrimination_scores` raised
    to ``power``.

    Returns
    -------
    dict
        ``shots``: one dict per suggested shot, by descending score: ``like`` (the run id
        whose projectile and water content to repeat), ``index`` (its position in
        ``features``), ``duration_s`` (its pulse's width), ``below_theta_m_deg``,
        ``theta_deg``, ``score`` and ``p_collapse`` {criterion: P averaged over the
        amplitudes}; ``largest_difference``: the largest difference of two criteria's
        averaged P over every candidate; ``verdict``: in words. No shot is suggested where
        that difference is below :data:`MIN_DIFFERENCE` (the criteria predict every
        candidate alike: shots like these cannot tell them apart) or no rival is fitted.
    """
    features = list(features)
    if n < 0:
        raise ValueError(f"n: expected >= 0, got {n}")
    ids = list(run_ids) if run_ids is not None else [str(i) for i in range(len(features))]
    off = np.asarray(offsets_deg, float)
    sc, mean_p, spread = _design_table(cmp, features, theta_m_deg, off, alpha_like, g)
    top = float(spread.max()) if spread.size else 0.0
    out = {"shots": [], "largest_difference": top, "power": power}
    if len(mean_p) < 2:
        out["verdict"] = "no shot suggested: fewer than two criteria fitted, nothing to compare"
        return out
    if top < MIN_DIFFERENCE:
        out["verdict"] = (f"no shot suggested: the fitted criteria predict every candidate "
                          f"alike (their collapse probabilities differ by at most {top:.3f} "
                          f"at any inclination 0-{off.max():g} deg below theta_m, for a "
                          "pulse like any recorded one): shots like these cannot tell them "
                          "apart; a pulse of another duration might")
        return out
    wts = np.where(sc > 0, sc, 0.0) ** power
    if not wts.sum() > 0:
        out["verdict"] = ("no shot suggested: one criterion holds all the weight (the others' "
                          "AIC lie so far above it that their disagreement scores zero)")
        return out
    if n == 0:
        out["verdict"] = "0 shots asked"
        return out
    pick = rng.choice(wts.size, n, p=(wts / wts.sum()).ravel())
    tm_shot = np.broadcast_to(np.asarray(theta_m_deg, float), (len(features),))
    for flat in pick:
        i, j = np.unravel_index(int(flat), sc.shape)
        out["shots"].append({"like": ids[j], "index": int(j),
                             "duration_s": features[j].duration_s,
                             "below_theta_m_deg": float(off[i]),
                             "theta_deg": float(tm_shot[j] - off[i]),
                             "score": float(sc[i, j]),
                             "p_collapse": {c: float(v[i, j]) for c, v in mean_p.items()}})
    out["shots"].sort(key=lambda r: -r["score"])
    out["verdict"] = (f"{n} shots where the criteria disagree most (their collapse "
                      f"probabilities differ by up to {top:.2f})")
    return out
