"""k from the labelled shots: a probit likelihood of the block model's threshold, fitted by
maximum likelihood and integrated over the threshold's scatter (and theta_m) for intervals."""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass

import lmfit
import numpy as np
from scipy import special

from ..constants import STANDARD_GRAVITY_MPS2
from .block import collapse_margin, predicts_collapse
from .k_law import ONE_SIGMA


# ----------------------------------------------------------------------------------------
# k from the labelled shots
# ----------------------------------------------------------------------------------------
@dataclass
class ShotFit:
    """k from labelled shots with a probit likelihood.

    P(collapse) = Phi((k alpha_peak - m(theta)) / s), m = g (cos theta - sin theta / tan theta_m),
    s [m/s2] the shot-to-shot scatter of the collapse threshold in effective acceleration.

    ``k_low``..``k_high`` is the central ``level`` interval of k from the likelihood integrated
    over s and theta_m (:func:`shot_likelihood_k`), in every status; ``k`` is the maximum-
    likelihood value only where there is one (status 'fit'), NaN where the shots only bound k.
    ``k95`` is the 95 % interval (central; one-sided, from 0 or to infinity, in status
    'one_class').
    """

    status: str  # 'fit', 'separated', 'one_class', 'too_few'
    message: str
    n: int
    n_collapse: int
    k: float = float("nan")
    k_err: float = float("nan")  # linear (Hessian) 1 sigma of the maximum-likelihood fit
    k_low: float = float("nan")  # central 68 % interval (integrated likelihood)
    k_high: float = float("nan")
    s_mps2: float = float("nan")
    s_err_mps2: float = float("nan")
    corr_logk_logs: float = float("nan")
    misclassification_rate: float = float("nan")
    loglike: float = float("nan")
    theta_m_deg: float = float("nan")  # the mean of the shots' theta_m where each has its own
    #: each shot has its own theta_m (interpolated in W); theta_m_deg is then their mean
    theta_m_per_shot: bool = False
    k_separating: tuple = (float("nan"), float("nan"))
    k_median: float = float("nan")
    level: float = ONE_SIGMA
    k95: tuple = (float("nan"), float("nan"))
    interval_method: str = ""

    def to_dict(self) -> dict:
        d = asdict(self)
        d["k_separating"] = list(self.k_separating)
        d["k95"] = list(self.k95)
        return d

    @property
    def interval_over_theta_m(self) -> bool:
        """True where the interval integrates over theta_m's uncertainty too (a scalar theta_m
        with its standard error: a nuisance parameter)."""
        return "theta_m" in self.interval_method

    @property
    def is_bound(self) -> bool:
        """True where the shots only bound k (no maximum-likelihood value)."""
        return self.status in ("separated", "one_class")


def _separating_interval(alpha, margin, collapse):
    """The k interval that classifies every shot right (lo, hi); lo >= hi: none."""
    lo = 0.0
    hi = math.inf
    pos = margin > 0
    c_mask = collapse & pos
    if c_mask.any():
        lo = float(np.max(margin[c_mask] / alpha[c_mask]))
    r_mask = ~collapse
    if r_mask.any():
        if np.any(margin[r_mask] <= 0):
            hi = 0.0  # a crater beyond theta_m: no k explains it
        else:
            hi = float(np.min(margin[r_mask] / alpha[r_mask]))
    return lo, hi


#: Grid of the integrated likelihood: points in k, in s and in theta_m (second, fine pass;
#: the first, coarse pass over the whole prior range finds where the mass is).
SHOT_GRID = (160, 24, 11)
_COARSE_GRID = (48, 16, 7)


def _loglike_grid(a, sign, m, k, sg):
    """log L on the (k, s, theta_m) grid: sum over shots of log Phi(sign (k a - m) / s)."""
    z = (k[:, None, None, None] * a - m.T[None, None, :, :]) / sg[None, :, None, None]
    return special.log_ndtr(z * sign).sum(-1)  # (K, S, T)


def shot_likelihood_k(alpha_peak_mps2, theta_deg, collapse, theta_m_deg,
                      g: float = STANDARD_GRAVITY_MPS2, theta_m_err_deg: float | None = None,
                      grid: tuple = SHOT_GRID) -> dict:
    """The likelihood of k with s and theta_m integrated out, on a grid.

    L(k) = int int L(k, s, theta_m) pi(s) pi(theta_m) ds dtheta_m, with

    - pi(s) uniform on (0, s_max], s_max = the largest abs(margin) m(theta) among the shots
      [m/s2]: a scatter larger than the whole range of thresholds would make every outcome a
      coin flip, so the data allow no more (and s -> 0, which separated outcomes favour, is
      weighed by how little of (0, s_max] it occupies instead of being taken as the answer);
    - pi(theta_m) normal about ``theta_m_deg`` with its standard error (theta_m exact when no
      error is given, or when theta_m is given per shot);
    - k uniform on (0, k_max], k_max = 4 x the largest k at which a shot flips.

    Integrating rather than maximising over s is what makes the interval cover: on
    campaigns from an independent generator the profile-likelihood interval (s maximised)
    held the true k in only 25-73 % of them, this one in 63-82 % against the nominal 68 %
    (tests/test_coverage.py, benchmarks/shot_coverage.py).

    Two passes: a coarse grid over three decades of k below k_max finds the range that holds
    all but 1e-6 of the mass, a fine grid (``grid``: points in k, s, theta_m) integrates it.

    Returns
    -------
    dict
        ``k`` (grid [-]), ``weight`` (posterior mass per grid point, sums to 1), ``s``
        (grid [m/s2]), ``s_weight``, ``loglike_max`` (the largest log-likelihood on the grid),
        ``s_max``, ``k_max``, ``profile_loglike`` (log L maximised over s and theta_m at each
        k, with theta_m's Gaussian term: the profile likelihood, for comparison).
    """
    a = np.asarray(alpha_peak_mps2, float)
    th = np.asarray(theta_deg, float)
    y = np.asarray(collapse, bool)
    sign = np.where(y, 1.0, -1.0)
    tm_arr = np.broadcast_to(np.asarray(theta_m_deg, float), a.shape)
    per_shot = np.ndim(theta_m_deg) > 0
    use_err = (not per_shot and theta_m_err_deg is not None and np.isfinite(theta_m_err_deg)
               and theta_m_err_deg > 0)
    m_exact = collapse_margin(th, tm_arr, g)
    pos = m_exact > 0
    flip = m_exact[pos] / a[pos]
    k_max = 4.0 * float(flip.max()) if flip.size else 1.0
    s_max = max(float(np.max(np.abs(m_exact))), 1e-6)

    def margins(nt):
        if not use_err:
            return m_exact[:, None], np.ones(1)
        offs = np.linspace(-3.5, 3.5, nt) * theta_m_err_deg
        return (collapse_margin(th[:, None], float(theta_m_deg) + offs[None, :], g),
                np.exp(-0.5 * (offs / theta_m_err_deg) ** 2))

    def mass(lk_lo, lk_hi, nk, ns, nt):
        lk = np.linspace(lk_lo, lk_hi, nk)
        ls = np.linspace(math.log(s_max * 1e-4), math.log(s_max), ns)
        k, sg = np.exp(lk), np.exp(ls)
        m, prior_t = margins(nt)
        logl = _loglike_grid(a, sign, m, k, sg)
        top = float(logl.max())
        # log grids weighted to uniform priors in k and s (x d(log x) = dx)
        joint = np.exp(logl - top) * prior_t[None, None, :] * (k[:, None, None]
                                                               * sg[None, :, None])
        prof = (logl + np.log(prior_t)[None, None, :]).max(axis=(1, 2))
        return k, sg, joint, top, prof

    lo0, hi0 = math.log(k_max * 1e-3), math.log(k_max)
    k, _, joint, _, _ = mass(lo0, hi0, *_COARSE_GRID)
    wk = joint.sum(axis=(1, 2))
    c = np.cumsum(wk) / wk.sum()
    i0 = max(int(np.searchsorted(c, 1e-6)) - 1, 0)
    i1 = min(int(np.searchsorted(c, 1 - 1e-6)) + 1, len(k) - 1)
    k, sg, joint, top, prof = mass(math.log(k[i0]), math.log(k[i1]), *grid)
    wk = joint.sum(axis=(1, 2))
    ws = joint.sum(axis=(0, 2))
    return {"k": k, "weight": wk / wk.sum(), "s": sg, "s_weight": ws / ws.sum(),
            "loglike_max": top, "s_max": s_max, "k_max": k_max, "profile_loglike": prof}


def _quantile(x, w, p):
    """Quantile p of a distribution given by mass w on the increasing grid x (linear in x
    between grid points)."""
    c = np.cumsum(w)
    c = np.concatenate([[0.0], c / c[-1]])
    xe = np.concatenate([[x[0] - (x[1] - x[0]) / 2], (x[1:] + x[:-1]) / 2,
                         [x[-1] + (x[-1] - x[-2]) / 2]])
    return float(np.interp(p, c, xe))


def fit_k_from_shots(alpha_peak_mps2, theta_deg, collapse, theta_m_deg,
                     g: float = STANDARD_GRAVITY_MPS2,
                     theta_m_err_deg: float | None = None,
                     level: float = ONE_SIGMA) -> ShotFit:
    """k (and the threshold scatter s) from labelled shots: maximum likelihood (lmfit) where
    the likelihood has a maximum, and in every status an interval that covers.

    Parameters
    ----------
    alpha_peak_mps2 : array_like
        alpha_peak of each shot [m/s2].
    theta_deg : array_like
        Inclination of each shot [deg].
    collapse : array_like of bool
        True for a collapse, False for a crater.
    theta_m_deg : float or array_like
        Maximum stable angle for each shot [deg] (the plateau value in the paper).
    g : float
        Gravitational acceleration [m/s2].
    theta_m_err_deg : float, optional
        Standard error of a scalar ``theta_m_deg`` [deg]. When given, theta_m is a third,
        nuisance parameter, constrained by the Gaussian term
        ((theta_m - theta_m_deg) / theta_m_err_deg)^2 in -2 log L (maximum likelihood) and
        integrated over with that weight (the interval), so its uncertainty is propagated
        into k: a 0.2 deg error on theta_m moves the threshold near theta_m by ~0.04 m/s2, as
        much as the scatter.
    level : float
        Probability of the interval k_low..k_high (default one sigma, 0.6827).

    Returns
    -------
    ShotFit
        ``k_low``..``k_high``: the central ``level`` interval of the likelihood integrated
        over s and theta_m (:func:`shot_likelihood_k`), in statuses 'fit', 'separated' and
        'one_class' alike.
        ``status == 'fit'``: also the maximum-likelihood k and s, fitted in log k and log s,
        with the linear (Hessian) errors k_err, s_err (lmfit + numdifftools).
        ``'separated'``: the outcomes are perfectly separated by the boundary, so the
        likelihood has no finite maximum (s -> 0): ``k`` is NaN, ``k_separating`` the interval
        of k that classifies every shot right, and ``bound_95`` the one-sided 95 % bounds.
        ``'one_class'``: every shot has the same outcome: k is bounded on one side only
        (``bound_95``; the 68 % interval runs from 0 or to the grid's end).
        ``'too_few'``: fewer than 3 shots.
    """
    a = np.asarray(alpha_peak_mps2, float)
    th = np.asarray(theta_deg, float)
    y = np.asarray(collapse, bool)
    tm = np.broadcast_to(np.asarray(theta_m_deg, float), a.shape)
    n, nc = len(a), int(y.sum())
    tm_report = float(np.mean(tm)) if n else float("nan")
    per_shot = bool(np.ndim(theta_m_deg) > 0 and n and np.ptp(tm) > 0)
    if n < 3:
        return ShotFit("too_few", f"{n} shots: at least 3 are needed", n, nc,
                       theta_m_deg=tm_report, theta_m_per_shot=per_shot)
    m = collapse_margin(th, tm, g)
    lo, hi = _separating_interval(a, m, y)
    post = shot_likelihood_k(a, th, y, theta_m_deg, g, theta_m_err_deg)
    p_lo, p_hi = 0.5 - level / 2, 0.5 + level / 2
    k_low = _quantile(post["k"], post["weight"], p_lo)
    k_high = _quantile(post["k"], post["weight"], p_hi)
    k_med = _quantile(post["k"], post["weight"], 0.5)
    method = ("likelihood integrated over s (uniform on (0, "
              f"{post['s_max']:.3g}] m/s2)" + (" and theta_m" if theta_m_err_deg else "")
              + f", central {level:.1%}")
    k95 = (_quantile(post["k"], post["weight"], 0.025),
           _quantile(post["k"], post["weight"], 0.975))
    common = dict(k_low=k_low, k_high=k_high, k_median=k_med, level=level,
                  interval_method=method, theta_m_deg=tm_report, theta_m_per_shot=per_shot)
    if nc == 0 or nc == n:
        word = "crater" if nc == 0 else "collapse"
        if nc == 0:  # every shot held: k is bounded above
            k95 = (0.0, _quantile(post["k"], post["weight"], 0.95))
            k_low, k_high = 0.0, _quantile(post["k"], post["weight"], level)
            text = f"k < {k95[1]:.3g} (95 %)"
        else:  # every shot collapsed: bounded below
            k95 = (_quantile(post["k"], post["weight"], 0.05), math.inf)
            k_low, k_high = _quantile(post["k"], post["weight"], 1 - level), math.inf
            text = f"k > {k95[0]:.3g} (95 %)"
        common.update(k_low=k_low, k_high=k_high)
        return ShotFit("one_class", f"every shot is a {word}: k is bounded on one side only, "
                       f"{text}", n, nc, k_separating=(lo, hi), k95=k95, **common)
    if lo < hi:
        return ShotFit("separated", f"the outcomes are perfectly separated: every k in "
                       f"({lo:.4g}, {hi:.4g}) classifies all {n} shots right; the likelihood "
                       "has no finite maximum (scatter -> 0), so k is bounded, not fitted",
                       n, nc, misclassification_rate=0.0, k_separating=(lo, hi),
                       k95=k95, **common)

    nuisance = theta_m_err_deg is not None and np.ndim(theta_m_deg) == 0 \
        and np.isfinite(theta_m_err_deg) and theta_m_err_deg > 0
    tm0 = float(np.mean(tm))

    def residual(p):
        k = math.exp(p["log_k"].value)
        s = math.exp(p["log_s"].value)
        mm = collapse_margin(th, p["theta_m"].value, g) if nuisance else m
        z = (k * a - mm) / s
        logp = np.where(y, special.log_ndtr(z), special.log_ndtr(-z))
        r = np.sqrt(-2.0 * logp)  # sum of squares = -2 log L
        if nuisance:
            r = np.append(r, (p["theta_m"].value - tm0) / theta_m_err_deg)
        return r

    # start: the k that misclassifies least, s from the spread of margins around it
    pos = m > 0
    cand = np.quantile(m[pos] / a[pos], np.linspace(0.02, 0.98, 49)) if pos.any() else [0.05]
    errs = [np.mean((kc * a > m) != y) for kc in cand]
    k_start = float(cand[int(np.argmin(errs))])
    s_start = max(float(np.std(k_start * a - m)) * 0.3, 1e-6)
    best = None
    for s0 in (s_start, s_start * 0.1):
        params = lmfit.Parameters()
        params.add("log_k", value=math.log(k_start), min=math.log(1e-8), max=math.log(1e3))
        params.add("log_s", value=math.log(s0), min=math.log(1e-9), max=math.log(1e3))
        params.add("theta_m", value=tm0, min=max(tm0 - 10 * (theta_m_err_deg or 1), 1e-6),
                   max=min(tm0 + 10 * (theta_m_err_deg or 1), 90 - 1e-6), vary=nuisance)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # ill-conditioned Hessians are reported below
            res = lmfit.minimize(residual, params, method="nelder", scale_covar=False,
                                 options={"xatol": 1e-9, "fatol": 1e-9, "maxiter": 40000})
        if best is None or res.chisqr < best.chisqr:
            best = res
    res = best
    logk = res.params["log_k"]
    logs = res.params["log_s"]
    k = math.exp(logk.value)
    s = math.exp(logs.value)
    if res.covar is None or logk.stderr is None or not np.isfinite(logk.stderr):
        sig_k = float("nan")
        sig_s = float("nan")
        corr = float("nan")
        msg = "fit converged but its covariance could not be estimated"
    else:
        sig_k = float(logk.stderr)
        sig_s = float(logs.stderr)
        corr = float(res.covar[0, 1] / (sig_k * sig_s))
        msg = "maximum-likelihood probit fit"
        if nuisance:
            msg += f" (theta_m a nuisance parameter, {tm0:.2f} +/- {theta_m_err_deg:.2f} deg)"
    at_bound = [p.name for p in res.params.values()
                if p.vary and (np.isclose(p.value, p.min) or np.isclose(p.value, p.max))]
    if at_bound:
        msg += f"; warning: {at_bound} at a bound"
    tm_fit = res.params["theta_m"].value if nuisance else tm
    pred = predicts_collapse(a, th, tm_fit, k, g)
    common["theta_m_deg"] = float(np.mean(tm_fit))
    return ShotFit("fit", msg, n, nc, k=k, k_err=k * sig_k, s_mps2=s, s_err_mps2=s * sig_s,
                   corr_logk_logs=corr, misclassification_rate=float(np.mean(pred != y)),
                   loglike=float(-0.5 * res.chisqr), k_separating=(lo, hi), k95=k95, **common)
