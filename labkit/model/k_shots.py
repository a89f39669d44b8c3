"""k from the labelled shots: a probit likelihood of the block model's threshold, fitted by
maximum likelihood and integrated over the threshold's scatter (and theta_m) for intervals."""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field

import lmfit
import numpy as np
from scipy import special, stats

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

    ``k_low``..``k_high`` is the ``level`` interval of k from the likelihood integrated over s
    and theta_m (:func:`shot_likelihood_k`) under the prior ``prior`` (:data:`K_TOP`), in every
    status: central where the shots bound k on both sides (``bound`` 'two-sided'), "k <
    k_high" with ``k_low`` = 0 where they allow k -> 0 (``bound`` 'upper': the outcomes are
    explained by the inclination alone within the level), "k > k_low" with ``k_high`` = inf
    where they allow the prior's top (``bound`` 'lower'). ``k`` is the maximum-likelihood value
    only where there is one (status 'fit'), NaN where the shots only bound k. ``k95``: the 95 %
    interval by the same rule. ``prior_sensitivity``: the interval under other priors
    (:func:`k_prior_sensitivity`).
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
    bound: str = ""  # 'two-sided', 'upper' (k < k_high), 'lower' (k > k_low), 'none'
    prior: str = ""
    #: {"default": ..., "alternatives": [...], "largest_shift": ...}: k_prior_sensitivity
    prior_sensitivity: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        d = asdict(self)
        d["k_separating"] = list(self.k_separating)
        d["k95"] = list(self.k95)
        return d

    @property
    def ml_outside_interval(self) -> bool:
        """True where the maximum-likelihood k lies outside its own interval."""
        return self.status == "fit" and not self.k_low <= self.k <= self.k_high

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


#: The prior on k: uniform on (0, K_TOP]. k is the fraction of the sensor's acceleration the
#: layer takes (paper, Eq. definition_of_k: an attenuation, at most 1; the shots that no
#: k <= 1 explains are left out of the fit, and the time-course criteria search k up to the
#: same value). Uniform, not log-uniform: where the shots allow k -> 0 (the outcomes
#: explained by the inclination alone) a log-uniform prior has no lower end that the data
#: choose, and the bound it gives moves with whatever end is picked; a uniform prior is
#: proper down to 0, so such shots give an upper bound that no cut-off sets
#: (:func:`k_prior_sensitivity` measures how much the choice moves the interval).
K_TOP = 1.0

#: Grid of the integrated likelihood: points in k, in s and in theta_m of the fine pass (over
#: the range that holds the mass); the coarse pass spans k from where the likelihood is flat
#: (:data:`FLAT_FRACTION`) to twice the prior's top, 8 points a decade in k.
SHOT_GRID = (160, 24, 11)
_COARSE_PER_DECADE = 8
_COARSE_ST = (16, 9)

#: Below k_flat the likelihood no longer changes with k: every shot's k alpha_peak is below
#: this fraction of the smallest scatter on the grid and of the smallest margin a shot must
#: overcome (k -> 0 is the inclination alone; the integral from 0 to k_flat is the flat
#: likelihood times its length).
FLAT_FRACTION = 1e-3

#: The scatter's grid spans four decades below its prior's top s_max [m/s2].
S_DECADES = 4

#: theta_m's grid step, as a fraction of the likelihood's width in theta_m at fixed k, and
#: the most nodes in theta_m one pass takes (a finer need zooms onto the mass first).
THETA_M_STEP_OF_WIDTH = 0.3
THETA_M_MAX_NODES = 61


def _loglike_grid(a, sign, m, k, sg):
    """log L on the (k, s, theta_m) grid: sum over shots of log Phi(sign (k a - m) / s)."""
    z = (k[:, None, None, None] * a - m.T[None, None, :, :]) / sg[None, :, None, None]
    return special.log_ndtr(z * sign).sum(-1)  # (K, S, T)


def _cell_widths(x):
    """Widths of the cells around the sorted points x (edges at the midpoints, the ends
    half a neighbouring step out), and the edges."""
    e = np.concatenate([[x[0] - (x[1] - x[0]) / 2], (x[1:] + x[:-1]) / 2,
                        [x[-1] + (x[-1] - x[-2]) / 2]])
    e[0] = max(e[0], 0.0)
    return np.diff(e), e


def _s_log_weights(sg, s_prior):
    """log of each s grid point's quadrature weight under the prior ('uniform' on
    (0, s_max], or 'log-uniform' on the grid's range), normalised to sum to 1."""
    ls = np.log(sg)
    dls = np.gradient(ls)
    w = sg * dls if s_prior == "uniform" else dls
    return np.log(w / w.sum())


def _marginal(logl, log_ws, log_wt):
    """log of the likelihood integrated over s and theta_m at each k (logsumexp)."""
    t = logl + log_ws[None, :, None] + log_wt[None, None, :]
    top = t.max(axis=(1, 2))
    return top + np.log(np.exp(t - top[:, None, None]).sum(axis=(1, 2)))


def shot_likelihood_k(alpha_peak_mps2, theta_deg, collapse, theta_m_deg,
                      g: float = STANDARD_GRAVITY_MPS2, theta_m_err_deg: float | None = None,
                      grid: tuple = SHOT_GRID, k_top: float = K_TOP) -> dict:
    """The likelihood of k with s and theta_m integrated out, on a grid that the data set.

    L(k) = int int L(k, s, theta_m) pi(s) pi(theta_m) ds dtheta_m, with

    - pi(s) uniform on (0, s_max], s_max = the largest abs(margin) m(theta) among the shots
      [m/s2]: a scatter larger than the whole range of thresholds would make every outcome a
      coin flip, so the data allow no more (and s -> 0, which separated outcomes favour, is
      weighed by how little of (0, s_max] it occupies instead of being taken as the answer);
    - pi(theta_m) normal about ``theta_m_deg`` with its standard error (theta_m exact when no
      error is given, or when theta_m is given per shot);
    - k: the grid runs from k_flat, below which L(k) no longer changes (:data:`FLAT_FRACTION`:
      the inclination alone), to 2 ``k_top``, whatever the shots; the prior is applied after
      (:func:`k_posterior`: uniform on (0, ``k_top``] unless another is asked for).

    Integrating rather than maximising over s is what makes the interval cover
    (tests/test_coverage.py, tests/test_k_interval.py, benchmarks/shot_coverage.py).

    Two passes: a coarse grid over the whole range (:data:`_COARSE_PER_DECADE` points a
    decade) finds where the mass under the uniform prior lies, a fine grid (``grid``: points
    in k, s, theta_m) integrates that range and the maximum of the profile likelihood; the
    marginal likelihood of both passes is kept on one merged grid in k.

    Returns
    -------
    dict
        ``k`` (merged grid [-]), ``loglike_k`` (log L(k), s and theta_m integrated out, its
        maximum 0), ``loglike_k_logs`` (the same with s log-uniform on its grid, for the
        prior's sensitivity), ``weight`` (posterior mass per grid point under the uniform
        prior on (0, k_top], sums to 1), ``s`` (fine grid [m/s2]), ``s_weight``,
        ``loglike_max`` (the largest log-likelihood on the fine grid), ``s_max``, ``k_top``,
        ``k_flat``, ``flat_ratio`` (L(k -> 0) / max L), ``top_ratio`` (L(k_top) / max L),
        ``profile_loglike`` (log L maximised over s and theta_m at each fine-grid k, with
        theta_m's Gaussian term), ``k_profile`` (the fine grid).
    """
    a = np.asarray(alpha_peak_mps2, float)
    th = np.asarray(theta_deg, float)
    y = np.asarray(collapse, bool)
    if not (k_top > 0 and math.isfinite(k_top)):
        raise ValueError(f"k_top: expected a finite value > 0, got {k_top!r}")
    sign = np.where(y, 1.0, -1.0)
    tm_arr = np.broadcast_to(np.asarray(theta_m_deg, float), a.shape)
    per_shot = np.ndim(theta_m_deg) > 0
    use_err = (not per_shot and theta_m_err_deg is not None and np.isfinite(theta_m_err_deg)
               and theta_m_err_deg > 0)
    m_exact = collapse_margin(th, tm_arr, g)
    s_max = max(float(np.max(np.abs(m_exact))), 1e-6)
    s_lo = s_max * 10.0 ** -S_DECADES
    pos = (m_exact > 0) & (a > 0)
    flip_min = float(np.min(m_exact[pos] / a[pos])) if pos.any() else k_top
    a_max = max(float(np.max(np.abs(a))), 1e-300)
    k_flat = FLAT_FRACTION * min(s_lo / a_max, flip_min, k_top)

    sem = float(theta_m_err_deg) if use_err else 0.0

    def margins(offs):
        """Each shot's margin at theta_m + each offset [deg], and the offsets' log weights
        (theta_m's normal prior times the cell width: absolute, so passes over different
        ranges of theta_m stay comparable)."""
        if not use_err:
            return m_exact[:, None], np.zeros(1)
        d = (offs[1] - offs[0]) if len(offs) > 1 else 8.0 * sem
        lw = -0.5 * (offs / sem) ** 2 - 0.5 * math.log(2 * math.pi) + math.log(d / sem)
        return collapse_margin(th[:, None], float(theta_m_deg) + offs[None, :], g), lw

    def evaluate(k, ns, offs):
        sg = np.geomspace(s_lo, s_max, ns)
        m, log_wt = margins(offs)
        logl = _loglike_grid(a, sign, m, k, sg)
        lk = _marginal(logl, _s_log_weights(sg, "uniform"), log_wt)
        lk_logs = _marginal(logl, _s_log_weights(sg, "log-uniform"), log_wt)
        return sg, logl, log_wt, lk, lk_logs

    def mass_range(x, mass, pad=1):
        cum = np.cumsum(mass) / mass.sum()
        i0 = max(int(np.searchsorted(cum, 1e-7)) - pad, 0)
        i1 = min(int(np.searchsorted(cum, 1 - 1e-7)) + pad, len(x) - 1)
        return x[i0], x[i1]

    def joint_mass(k, sg, logl, log_wt):
        """(K, S, T) posterior mass under the uniform priors (k cells, s weights, theta_m's)."""
        wk, _ = _cell_widths(k)
        wk = np.where(k <= k_top, wk, 0.0)
        t = logl + _s_log_weights(sg, "uniform")[None, :, None] + log_wt[None, None, :]
        return np.exp(t - t.max()) * wk[:, None, None]

    decades = math.log10(2.0 * k_top / k_flat)
    kc = np.geomspace(k_flat, 2.0 * k_top, max(int(math.ceil(decades * _COARSE_PER_DECADE)), 16))
    offs_c = np.linspace(-4 * sem, 4 * sem, _COARSE_ST[1]) if use_err else np.zeros(1)
    sgc, logl_c, lwt_c, lkc, lkc_s = evaluate(kc, _COARSE_ST[0], offs_c)
    mc = joint_mass(kc, sgc, logl_c, lwt_c)
    lo, hi = mass_range(kc, mc.sum(axis=(1, 2)))
    # ... and the profile likelihood's maximum with a margin, wherever the mass is
    j = int(np.argmax(lkc))
    lo, hi = min(lo, kc[max(j - 2, 0)]), max(hi, kc[min(j + 2, len(kc) - 1)])
    nk, ns, nt = grid
    # theta_m's grid must resolve the likelihood's width in theta_m at fixed k, about
    # s / (dm/dtheta_m) (dm/dtheta_m = g sin(theta) / sin(theta_m)^2 per radian): a sharp
    # campaign pins theta_m far below its measurement's error, and a grid coarser than that
    # puts the interval where a grid node happens to lie. Zoom on the mass until the step is
    # under THETA_M_STEP_OF_WIDTH of that width (at most THETA_M_MAX_NODES nodes a pass).
    offs = offs_c
    narrowed = False
    if use_err:
        dmdt = (g * float(np.median(np.sin(np.radians(th))))
                / math.sin(math.radians(float(theta_m_deg))) ** 2 * math.pi / 180.0)
        center, half = 0.0, 4.0 * sem
        s_mass, sg_cur = mc.sum(axis=(0, 2)), sgc
        for _ in range(6):
            s_med = float(np.interp(0.5, np.cumsum(s_mass) / s_mass.sum(), sg_cur))
            step = THETA_M_STEP_OF_WIDTH * s_med / max(dmdt, 1e-300)
            n_need = int(math.ceil(2 * half / step)) + 1
            if n_need <= THETA_M_MAX_NODES:
                offs = np.linspace(center - half, center + half, max(n_need, nt))
                break
            offs = np.linspace(center - half, center + half, THETA_M_MAX_NODES)
            kz = np.geomspace(lo, hi, max(nk // 3, 24))
            sg_cur, logl_z, lwt_z, _, _ = evaluate(kz, ns, offs)
            mz = joint_mass(kz, sg_cur, logl_z, lwt_z)
            t_lo, t_hi = mass_range(offs, mz.sum(axis=(0, 1)))
            lo2, hi2 = mass_range(kz, mz.sum(axis=(1, 2)))
            lo, hi = min(lo, lo2), max(hi, hi2)
            center, half = 0.5 * (t_lo + t_hi), max(0.5 * (t_hi - t_lo), 1e-9)
            s_mass = mz.sum(axis=(0, 2))
            narrowed = True
    kf = np.geomspace(lo, hi, nk)
    sg, logl, log_wt, lkf, lkf_s = evaluate(kf, ns, offs)
    # the two passes' marginal likelihoods agree to the quadrature's accuracy (where the
    # coarse pass resolves theta_m; outside the fine range it holds < 1e-7 of the mass)
    keep = (kc < lo * (1 - 1e-12)) | (kc > hi * (1 + 1e-12))
    k = np.concatenate([kc[keep], kf])
    lk = np.concatenate([lkc[keep], lkf])
    lk_s = np.concatenate([lkc_s[keep], lkf_s])
    order = np.argsort(k)
    k, lk, lk_s = k[order], lk[order], lk_s[order]
    # the ends (k -> 0: the inclination alone; the prior's top) on the fine pass's
    # quadrature, so that the one-sided rule compares like with like
    _, _, _, l_end, _ = evaluate(np.array([k_flat, k_top]), ns, offs)
    top_l = max(float(lk.max()), float(l_end.max()))
    lk, lk_s = lk - top_l, lk_s - float(lk_s.max())
    prof = (logl + log_wt[None, None, :]).max(axis=(1, 2))
    joint = np.exp(logl - float(logl.max()) + log_wt[None, None, :])
    ws = (joint * kf[:, None, None] * np.exp(_s_log_weights(sg, "uniform"))[None, :, None]
          ).sum(axis=(0, 2))
    out = {"k": k, "loglike_k": lk, "loglike_k_logs": lk_s, "s": sg,
           "s_weight": ws / ws.sum(), "loglike_max": float(logl.max()), "s_max": s_max,
           "k_top": float(k_top), "k_flat": float(k_flat),
           "flat_ratio": float(np.exp(l_end[0] - top_l)),
           "top_ratio": float(np.exp(l_end[1] - top_l)), "profile_loglike": prof,
           "k_profile": kf, "theta_m_offsets_deg": offs, "theta_m_narrowed": narrowed}
    out["weight"] = k_posterior(out)["mass"]
    return out


def k_posterior(post: dict, prior: str = "uniform", k_lo: float | None = None,
                k_hi: float | None = None, s_prior: str = "uniform") -> dict:
    """The posterior of k on :func:`shot_likelihood_k`'s grid under a prior on k.

    ``prior`` 'uniform' on (0, ``k_hi``] (default the grid's ``k_top``) or 'log-uniform' on
    [``k_lo``, ``k_hi``]; ``s_prior`` 'uniform' (on (0, s_max]) or 'log-uniform'. Returns
    ``mass`` (per grid point, sums to 1; the segment below the grid, where L is flat, is
    added to the first point's cell), ``edges`` (the cells' edges in k) and ``words``."""
    k = post["k"]
    lk = post["loglike_k"] if s_prior == "uniform" else post["loglike_k_logs"]
    hi = post["k_top"] if k_hi is None else float(k_hi)
    _, e = _cell_widths(k)
    e[0] = 0.0  # the first cell reaches down to k = 0: L is flat below k_flat
    like = np.exp(lk)
    if prior == "uniform":  # the cells cut at the prior's top
        w = np.clip(np.minimum(e[1:], hi) - e[:-1], 0.0, None)
        mass = like * w
        words = f"k uniform on (0, {hi:g}]"
    elif prior == "log-uniform":
        lo = float(k_lo)
        a, b = np.maximum(e[:-1], lo), np.minimum(e[1:], hi)
        mass = like * np.log(np.where(b > a, b / a, 1.0))
        words = f"k log-uniform on [{lo:g}, {hi:g}]"
    else:
        raise ValueError(f"prior: expected 'uniform' or 'log-uniform', got {prior!r}")
    if s_prior != "uniform":
        words += ", s log-uniform"
    tot = mass.sum()
    return {"mass": mass / tot, "edges": e, "words": words}


def _edge_quantile(edges, mass, p):
    """Quantile p of the distribution with ``mass`` in the cells between ``edges`` (linear in
    k within a cell)."""
    c = np.concatenate([[0.0], np.cumsum(mass)])
    c /= c[-1]
    return float(np.interp(p, c, edges))


def k_interval(post: dict, level: float = ONE_SIGMA, **prior) -> dict:
    """The interval of k at ``level`` from :func:`shot_likelihood_k`'s grid, one-sided where the
    data bound k from one side only.

    k is bounded below by the shots when L(k -> 0), the inclination alone, falls below the
    likelihood-ratio cut at the level (exp(-chi2_1(level) / 2): 0.61 at 68 %), bounded above
    when L(k_top) does. Two-sided: the central interval of the posterior; bounded above only:
    ``k_low`` = 0, ``k_high`` its ``level`` quantile ("k < k_high"); bounded below only:
    ``k_high`` = inf ("k > k_low", the prior's top the only upper end); neither: 'none'.

    Returns
    -------
    dict
        ``bound`` ('two-sided', 'upper', 'lower', 'none'), ``k_low``, ``k_high``,
        ``k_median``, ``k95`` (the same rule at 95 %), ``prior`` (words).
    """
    cut = math.exp(-0.5 * stats.chi2.ppf(level, 1))
    free_low = post["flat_ratio"] > cut
    free_high = post["top_ratio"] > cut
    pst = k_posterior(post, **prior)
    q = lambda p: _edge_quantile(pst["edges"], pst["mass"], p)  # noqa: E731

    def ends(lv):
        if free_low and free_high:
            return 0.0, math.inf
        if free_low:
            return 0.0, q(lv)
        if free_high:
            return q(1 - lv), math.inf
        return q(0.5 - lv / 2), q(0.5 + lv / 2)

    bound = ("none" if free_low and free_high else "upper" if free_low else
             "lower" if free_high else "two-sided")
    lo, hi = ends(level)
    return {"bound": bound, "k_low": lo, "k_high": hi, "k_median": q(0.5),
            "k95": ends(0.95), "prior": pst["words"]}


#: The priors the interval is recomputed under (:func:`k_prior_sensitivity`): the default's
#: top halved and doubled, log-uniform over four and over six decades below the top, and the
#: scatter log-uniform instead of uniform.
PRIOR_ALTERNATIVES = (
    {"prior": "uniform", "k_hi": 0.5},
    {"prior": "uniform", "k_hi": 2.0},
    {"prior": "log-uniform", "k_lo": 1e-4, "k_hi": 1.0},
    {"prior": "log-uniform", "k_lo": 1e-6, "k_hi": 1.0},
    {"prior": "uniform", "s_prior": "log-uniform"},
)


def k_prior_sensitivity(post: dict, level: float = ONE_SIGMA,
                        alternatives=PRIOR_ALTERNATIVES) -> dict:
    """How far the interval moves when the prior or its range changes.

    Each alternative's interval (:func:`k_interval`, the same one- or two-sided rule), and
    ``largest_shift``: the largest move of either end in units of the default interval's
    width (a one-sided interval's width is its upper end). Tops above the default's are cut at
    the grid's end (2 k_top)."""
    base = k_interval(post, level)
    width = (base["k_high"] - base["k_low"]) if math.isfinite(base["k_high"]) else math.nan
    rows = []
    shift = 0.0
    for alt in alternatives:
        alt = {kk: (min(v, 2.0 * post["k_top"]) if kk == "k_hi" else v)
               for kk, v in alt.items()}
        r = k_interval(post, level, **alt)
        d = max(abs(r["k_low"] - base["k_low"]),
                abs(r["k_high"] - base["k_high"]) if math.isfinite(r["k_high"] + base["k_high"])
                else 0.0)
        r["shift"] = d / width if width > 0 else math.nan
        shift = max(shift, r["shift"]) if math.isfinite(r["shift"]) else shift
        rows.append(r)
    return {"default": base, "alternatives": rows, "largest_shift": shift}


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
    sens = k_prior_sensitivity(post, level)
    iv = sens["default"]
    method = ("likelihood integrated over s (uniform on (0, "
              f"{post['s_max']:.3g}] m/s2)" + (" and theta_m" if theta_m_err_deg else "")
              + f", {iv['prior']}, " + {"two-sided": f"central {level:.1%}",
                                        "upper": f"one-sided {level:.1%} (k -> 0 allowed)",
                                        "lower": f"one-sided {level:.1%} (the prior's top "
                                                 "allowed)",
                                        "none": "not bounded"}[iv["bound"]])
    common = dict(k_low=iv["k_low"], k_high=iv["k_high"], k_median=iv["k_median"],
                  level=level, interval_method=method, theta_m_deg=tm_report,
                  theta_m_per_shot=per_shot, bound=iv["bound"], prior=iv["prior"],
                  prior_sensitivity=sens)
    k95 = tuple(iv["k95"])
    if nc == 0 or nc == n:
        word = "crater" if nc == 0 else "collapse"
        text = (f"k < {k95[1]:.3g}" if iv["bound"] == "upper" else
                f"k > {k95[0]:.3g}" if iv["bound"] == "lower" else
                f"{k95[0]:.3g} < k < {k95[1]:.3g}")
        return ShotFit("one_class", f"every shot is a {word}: k is bounded on one side only, "
                       f"{text} (95 %)", n, nc, k_separating=(lo, hi), k95=k95, **common)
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
