"""Which part of the pulse collapses the layer: the paper's peak criterion beside Newmark's
sliding block, the impulse above the critical level and Arias intensity, each fitted to the
labelled shots with one likelihood and compared by AIC (issue 24).

The criteria
------------
A shot's record a(t) [m/s2] is its baseline-removed acceleration on the impact's side (the
declared polarity's, or the peak's), from the detected onset to the end of the search
window; the layer feels k a(t) (paper, Eq. definition_of_k), its base holds up to
a_c = g (cos theta - sin theta / tan theta_m) (paper, Eq. collapse_condition;
:func:`~labkit.model.block.collapse_margin`).

- **peak** (the paper's, pseudo-static): collapse when k alpha_peak > a_c.
- **newmark** (Newmark 1965, Geotechnique 15, 139, rigid block on an incline): while
  k a(t) > a_c the base no longer holds the block, which accelerates downslope at
  mu (k a(t) - a_c), mu = tan theta_m (the paper's block equation written in time); once the
  pulse falls below a_c it decelerates at mu (a_c - k a(t)) until it stops. The displacement
  D [m] builds up over the pulse; collapse when D > D_c. With A = mu k a and a_y = mu a_c
  this is Newmark's block: a rectangular pulse of height A and length t0 slides
  D = A t0^2 (A - a_y) / (2 a_y) (his Eq. for a single pulse; tested).
- **impulse**: collapse when the impulse above the critical level, J = int (k a - a_c)_+ dt
  [m/s], exceeds J_c.
- **arias**: Arias intensity I_a = pi / (2 g) int a^2 dt [m/s] (Arias 1970, in Seismic
  Design for Nuclear Power Plants, MIT Press, 438): collapse when c sqrt(I_a) > a_c, c
  [m^0.5 s^-1.5] fitted in place of k (I_a carries no threshold, so it has no k of its own).

One likelihood
--------------
Every criterion is written as the critical level the shot can overcome, Y* [m/s2]: the
a_c at which its measure just reaches its threshold (peak: Y* = k alpha_peak; newmark: the
yield level at which D = D_c; impulse: J = J_c; arias: c sqrt(I_a)). The threshold scatters
from shot to shot as in :func:`~labkit.model.k_shots.fit_k_from_shots`:
P(collapse) = Phi((Y* - a_c) / s), s [m/s2]. So the scatter has one meaning in every
criterion, the likelihoods are comparable, and the peak criterion is newmark's (and
impulse's) limit D_c -> 0: the models nest.

- Maximum likelihood: k (or c), the threshold D_c or J_c, s, and theta_m as a nuisance
  parameter constrained by its standard error (a scalar theta_m with an error, as k from the
  shots fits it), in every criterion alike; log L; AIC = 2 n_par - 2 log L (theta_m, the same
  in every criterion, is not counted); the misclassified shots.
- Intervals: peak and arias as :func:`~labkit.model.k_shots.shot_likelihood_k` does (the
  likelihood integrated over s, uniform on (0, s_max], and theta_m, normal with its standard
  error; k uniform on (0, k_top]). Newmark and impulse: the likelihood-ratio set of the
  profile likelihood (s, the threshold and theta_m maximised; -2 log ratio <= chi2_1 at the
  level), because k and the threshold trade off along a ridge over which no prior is neutral;
  a bound where the set reaches the end of the search. Their k is searched up to
  :data:`K_MAX` = 1 (the layer takes no more of the pulse than the sensor under it records),
  and a set that reaches it says so: an upper end set by that assumption, not by the shots.

Units in brackets; SI throughout.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np
from numba import njit
from scipy import optimize, special, stats

from ..constants import STANDARD_GRAVITY_MPS2
from .block import collapse_margin
from .k_law import ONE_SIGMA
from .k_shots import K_TOP, k_interval, shot_likelihood_k

__all__ = ["CRITERIA", "PulseFeatures", "CriterionFit", "newmark_displacement",
           "impulse_above", "arias_intensity", "pulse_features", "fit_criterion", "shot_slides",
           "compare_criteria", "peak_or_time_course", "TIME_COURSE", "LEVEL_FRACTIONS",
           "AIC_INDISTINCT", "PULSE_CRITERIA", "select_criterion", "SELECTION_RULE",
           "BOUNDARY_LR_CRITICAL"]

#: The criteria, in the order they are shown: the inclination alone first, the null model
#: every pulse criterion must beat.
CRITERIA = ("angle", "peak", "newmark", "impulse", "arias")

#: The criteria that read the pulse (all but the inclination alone).
PULSE_CRITERIA = ("peak", "newmark", "impulse", "arias")

#: Yield levels at which each shot's displacement and impulse are tabulated, as fractions
#: of its alpha_peak: geometric from 1e-3 to 1 (96 points, 7.5 % apart; the inversion
#: interpolates log D against log level between them).
LEVEL_FRACTIONS = np.geomspace(1e-3, 1.0, 96)

#: AIC differences below this cannot tell two criteria apart (Burnham & Anderson 2002,
#: Model Selection and Multimodel Inference, Sec. 2.6: Delta_i <= 2, "substantial support").
AIC_INDISTINCT = 2.0

#: Number of free parameters of each criterion (k or c, the threshold where it has one, s).
N_PARAMS = {"angle": 2, "peak": 2, "newmark": 3, "impulse": 3, "arias": 2}

#: How much of the pulse each criterion reads, for the selection rule: the inclination alone
#: 0, one number of the pulse with one coefficient (peak, arias) 1, a coefficient and a
#: threshold on its time course (newmark, impulse) 2.
COMPLEXITY = {"angle": 0, "peak": 1, "arias": 1, "newmark": 2, "impulse": 2}

#: Pairs (richer, simpler) where the simpler is the richer at the edge of its parameter
#: space: newmark and impulse with D_c, J_c -> 0 are the peak criterion.
NESTED = {("newmark", "peak"), ("impulse", "peak")}

#: 5 % critical value of the likelihood-ratio statistic for one parameter at the boundary of
#: its range: the statistic's null distribution is 1/2 chi2_0 + 1/2 chi2_1 (Self & Liang 1987,
#: J. Am. Stat. Assoc. 82, 605), so P(LR > c) = P(chi2_1 > c) / 2 = 0.05 at c = 2.71.
BOUNDARY_LR_CRITICAL = float(stats.chi2.ppf(1 - 2 * 0.05, 1))

#: Grid that finds newmark's and impulse's maximum: points in k, the threshold, s, theta_m.
CRITERIA_GRID = (96, 32, 20, 7)

#: The largest k of the time-course criteria (newmark, impulse) [-]: k is the fraction of the
#: sensor's acceleration the layer takes (the paper's attenuation, at most 1), as k from the
#: shots leaves out the shots that no k <= 1 explains. Their search ends there (before: 4x
#: the largest k at which a shot flips, and the maximum up to 10x that: k = 47.6 on a
#: 3-grain layer, a slide fitted with 48 times the recorded pulse).
K_MAX = K_TOP

#: The threshold (D_c, J_c) is searched over nine decades below the largest any shot reaches
#: at the top of k's range: at the bottom the criterion is the peak's (D_c -> 0).
THRESHOLD_DECADES_FACTOR = 1e-9

_SQRT_HALF = math.sqrt(0.5)
_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)


# ----------------------------------------------------------------------------- the kernels
@njit(cache=True)
def _newmark(a, dt, y, mu):
    """Rigid-block displacement [m] and peak velocity [m/s] of the record a [m/s2] sampled at
    dt [s] (each sample held over its interval), yield level y [m/s2], friction mu [-]:
    dv/dt = mu (a - y) while v > 0 or a > y, v >= 0; integrated exactly over each interval."""
    v = 0.0
    d = 0.0
    vmax = 0.0
    for i in range(a.shape[0]):
        acc = mu * (a[i] - y)
        if v > 0.0 or acc > 0.0:
            v_end = v + acc * dt
            if v_end > 0.0:
                d += (v + v_end) * 0.5 * dt
                v = v_end
            else:  # stops inside the interval: after v / |acc|, having moved v^2 / (2 |acc|)
                d += v * v / (-2.0 * acc)
                v = 0.0
            if v > vmax:
                vmax = v
    return d, vmax


@njit(cache=True)
def _newmark_table(a, dt, levels):
    """_newmark's displacement at each yield level (mu = 1)."""
    out = np.empty(levels.shape[0])
    for j in range(levels.shape[0]):
        out[j] = _newmark(a, dt, levels[j], 1.0)[0]
    return out


@njit(cache=True)
def _invert_one(row, frac, t):
    """The level fraction at which the decreasing table ``row`` equals t: log-log
    interpolation between tabulated points, linear in the table between the last positive
    point and the next (0); beyond the first point, the first point scaled by row[0] / t (the
    measure falls as 1 / level there). t <= 0: 1 (the peak)."""
    m = row.shape[0]
    if t <= 0.0:
        return frac[m - 1]
    if t >= row[0]:
        return frac[0] * row[0] / t if row[0] > 0.0 else 0.0
    lo = 0
    hi = m - 1
    while hi - lo > 1:  # row[lo] > t >= row[hi]
        mid = (lo + hi) // 2
        if row[mid] > t:
            lo = mid
        else:
            hi = mid
    a = row[lo]
    b = row[hi]
    if b > 0.0:
        w = math.log(a / t) / math.log(a / b)
        return math.exp(math.log(frac[lo]) + w * (math.log(frac[hi]) - math.log(frac[lo])))
    w = (a - t) / a
    return frac[lo] + w * (frac[hi] - frac[lo])


@njit(cache=True)
def _invert(table, frac, target):
    """:func:`_invert_one` for every row of ``table`` with its own target."""
    out = np.empty(table.shape[0])
    for i in range(table.shape[0]):
        out[i] = _invert_one(table[i], frac, target[i])
    return out


@njit(cache=True)
def _log_ndtr(z):
    """log Phi(z), Phi the standard normal distribution function, to ~1e-15 relative
    (scipy.special.log_ndtr's value; tested against it from z = -1e4 to 40): log1p of the
    upper tail above 0, log of erfc down to -20, below that the asymptotic series of
    Abramowitz & Stegun 26.2.12 (12 terms; the 12th is 3e-22 of the first at z = -20)."""
    if z > 0.0:
        return math.log1p(-0.5 * math.erfc(z * _SQRT_HALF))
    if z > -20.0:
        return math.log(0.5 * math.erfc(-z * _SQRT_HALF))
    z2 = z * z
    term = 1.0
    ser = 1.0
    for n in range(1, 13):
        term *= -(2.0 * n - 1.0) / z2
        ser += term
    return -0.5 * z2 - math.log(-z) - _HALF_LOG_2PI + math.log(ser)


@njit(cache=True)
def _criterion_nll(code, k, s, p, theta_m, theta, sign, meas, peak, table, frac, g):
    """-log L of the shots (without theta_m's Gaussian term) for criterion ``code`` (0 peak
    or arias: Y* = k meas; 1 newmark: mu k D1(Y*/k) = p, mu = tan theta_m; 2 impulse:
    k J1(Y*/k) = p), threshold scatter s [m/s2], theta and theta_m [deg] per shot:
    -sum log Phi(sign (Y* - a_c) / s), a_c = g sin(theta_m - theta) / sin(theta_m)."""
    total = 0.0
    for i in range(theta.shape[0]):
        a_c = g * math.sin(math.radians(theta_m[i] - theta[i])) / math.sin(math.radians(theta_m[i]))
        if code == 0:
            y = k * meas[i]
        else:
            scale = math.tan(math.radians(theta_m[i])) * k if code == 1 else k
            y = k * _invert_one(table[i], frac, p / scale) * peak[i]
        total += _log_ndtr(sign[i] * (y - a_c) / s)
    return -total


@njit(cache=True)
def _criterion_nll_x(x, lo, hi, has_p, use_err, tm0, tm_err, code, theta_m, theta, sign,
                     meas, peak, table, frac, g):
    """fit_criterion's objective: x = log k, log s[, log threshold][, theta_m's offset in
    standard errors], clipped to [lo, hi]; theta_m = tm0 + offset x tm_err [deg] for every
    shot where ``use_err`` (kept within (0, 90)), else ``theta_m`` per shot; -log L plus
    the offset's Gaussian term."""
    n = x.shape[0]
    xc = np.empty(n)
    for j in range(n):
        xc[j] = min(max(x[j], lo[j]), hi[j])
    p = math.exp(xc[2]) if has_p else 1.0
    dz = xc[n - 1] if use_err else 0.0
    if use_err:
        tm = np.full(theta.shape[0], min(max(tm0 + dz * tm_err, 1e-6), 90.0 - 1e-6))
    else:
        tm = theta_m
    return (_criterion_nll(code, math.exp(xc[0]), math.exp(xc[1]), p, tm, theta, sign, meas,
                           peak, table, frac, g) + 0.5 * dz * dz)


# ------------------------------------------------------------------------- public measures
def _record(a, dt):
    a = np.ascontiguousarray(a, dtype=np.float64)
    if a.ndim != 1 or a.size == 0:
        raise ValueError(f"a_mps2: expected a non-empty 1-D record, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError("a_mps2: the record holds non-finite samples")
    if not (dt > 0 and math.isfinite(dt)):
        raise ValueError(f"dt_s: expected > 0, got {dt!r}")
    return a, float(dt)


def newmark_displacement(a_mps2, dt_s: float, yield_mps2: float, mu: float = 1.0):
    """Newmark's rigid sliding block driven by a record (Newmark 1965, Geotechnique 15, 139).

    dv/dt = mu (a(t) - a_y) while the block moves (v > 0) or a(t) > a_y; v never negative
    (the block does not slide upslope). Each sample is held over its interval [t_i, t_i + dt)
    and the motion integrated exactly there, so a rectangular pulse gives Newmark's closed
    form D = A t0^2 (A - a_y) / (2 a_y) to rounding.

    Parameters
    ----------
    a_mps2 : array_like
        Driving acceleration [m/s2] (for the paper's block: k a(t), the impact's side
        positive).
    dt_s : float
        Sampling interval [s].
    yield_mps2 : float
        Critical (yield) acceleration a_c [m/s2].
    mu : float
        Friction coefficient tan theta_m [-] multiplying the excess (1: Newmark's form, where
        a and a_y are already the block's accelerations).

    Returns
    -------
    (float, float)
        Displacement D [m] and the largest velocity reached [m/s].
    """
    a, dt = _record(a_mps2, dt_s)
    if not math.isfinite(yield_mps2) or not (mu > 0 and math.isfinite(mu)):
        raise ValueError(f"yield_mps2 finite and mu > 0 expected, got {yield_mps2!r}, {mu!r}")
    d, v = _newmark(a, dt, float(yield_mps2), float(mu))
    return float(d), float(v)


def impulse_above(a_mps2, dt_s: float, level_mps2: float) -> float:
    """int (a(t) - level)_+ dt [m/s]: the impulse above the critical level (samples held over
    their intervals, as in :func:`newmark_displacement`)."""
    a, dt = _record(a_mps2, dt_s)
    return float(np.sum(np.clip(a - level_mps2, 0.0, None)) * dt)


def _impulse_table(a: np.ndarray, dt: float, levels: np.ndarray) -> np.ndarray:
    """:func:`impulse_above` at every level at once [m/s]: with the samples sorted once, the
    impulse above u is (sum of the samples above u - u x their number) dt (the same sum to
    rounding: 2e-15 relative on a shot; 96 levels in 0.09 ms instead of 1.3 ms a record)."""
    s = np.sort(a)[::-1]
    cs = np.cumsum(s)
    n = np.searchsorted(-s, -levels, side="left")  # samples strictly above each level
    above = np.where(n > 0, cs[np.maximum(n - 1, 0)], 0.0)
    return np.maximum(above - levels * n, 0.0) * dt


def arias_intensity(a_mps2, dt_s: float, g: float = STANDARD_GRAVITY_MPS2) -> float:
    """Arias intensity I_a = pi / (2 g) int a(t)^2 dt [m/s] (Arias 1970)."""
    a, dt = _record(a_mps2, dt_s)
    return float(math.pi / (2.0 * g) * np.sum(a * a) * dt)


@dataclass
class PulseFeatures:
    """What the criteria need of one shot's record (the impact's side positive).

    ``newmark_m`` and ``impulse_mps``: the displacement (mu = 1) [m] and the impulse above
    the level [m/s] at the levels ``LEVEL_FRACTIONS`` x ``peak_mps2`` (the largest sample).
    ``alpha_peak_mps2``: the peak criterion's alpha_peak, between samples (a parabola through
    the largest sample and its neighbours, as labkit.reduce refines it; the ingest puts the
    reduction's own value here, so that the peak criterion reads what k from the shots does).
    """

    peak_mps2: float
    arias_mps: float
    duration_s: float  # full width of the main lobe at half its peak [s]
    newmark_m: np.ndarray = field(repr=False)
    impulse_mps: np.ndarray = field(repr=False)
    alpha_peak_mps2: float | None = None

    @property
    def alpha(self) -> float:
        return self.peak_mps2 if self.alpha_peak_mps2 is None else self.alpha_peak_mps2


def pulse_features(a_mps2, fs_hz: float, g: float = STANDARD_GRAVITY_MPS2) -> PulseFeatures:
    """Tabulate one shot's record for every criterion.

    Parameters
    ----------
    a_mps2 : array_like
        Baseline-removed acceleration from the onset on, the impact's side positive [m/s2].
    fs_hz : float
        Sampling rate [Hz].
    g : float
        Gravitational acceleration [m/s2] (Arias intensity).
    """
    dt = 1.0 / float(fs_hz)
    a, dt = _record(a_mps2, dt)
    i_pk = int(np.argmax(a))
    peak = float(max(a[i_pk], 0.0))
    levels = LEVEL_FRACTIONS * peak
    if peak > 0:
        above = a >= 0.5 * peak
        lo = i_pk
        while lo > 0 and above[lo - 1]:
            lo -= 1
        hi = i_pk
        while hi + 1 < a.size and above[hi + 1]:
            hi += 1
        width = (hi - lo + 1) * dt
        nm = _newmark_table(a, dt, levels)
        imp = _impulse_table(a, dt, levels)
    else:
        width = 0.0
        nm = np.zeros_like(levels)
        imp = np.zeros_like(levels)
    alpha = peak
    if 0 < i_pk < a.size - 1 and peak > 0:  # the vertex of the parabola through 3 samples
        y0, y1, y2 = a[i_pk - 1], a[i_pk], a[i_pk + 1]
        den = y0 - 2.0 * y1 + y2
        if den < 0:
            alpha = float(y1 - 0.125 * (y2 - y0) ** 2 / den)
    return PulseFeatures(peak, arias_intensity(a, dt, g), width, nm, imp, alpha)


def shot_slides(features, k: float, theta_deg, theta_m_deg,
                g: float = STANDARD_GRAVITY_MPS2) -> np.ndarray:
    """Each shot's Newmark slide D [m] at k [-]: the block of friction mu = tan theta_m
    driven by k a(t) against a_c = g (cos theta - sin theta / tan theta_m), read from the
    shot's table (log-log between tabulated levels; 0 where k alpha_peak <= a_c; inf where
    a_c <= 0, a layer that slides with no impact; below the lowest tabulated level, growing
    as 1 / level, the rule :func:`fit_criterion` inverts)."""
    th = np.asarray(theta_deg, float)
    tm = np.broadcast_to(np.asarray(theta_m_deg, float), th.shape)
    a_c = collapse_margin(th, tm, g)
    mu = np.tan(np.deg2rad(tm))
    out = np.zeros(len(th))
    lf = np.log(LEVEL_FRACTIONS)
    for i, f in enumerate(features):
        if a_c[i] <= 0:
            out[i] = math.inf
            continue
        if not (f.peak_mps2 > 0 and a_c[i] < k * f.peak_mps2):
            continue
        frac = a_c[i] / (k * f.peak_mps2)
        row = np.asarray(f.newmark_m, float)
        if frac <= LEVEL_FRACTIONS[0]:
            d1 = row[0] * LEVEL_FRACTIONS[0] / frac
        else:
            j = int(np.searchsorted(LEVEL_FRACTIONS, frac)) - 1
            a, b = row[j], row[j + 1]
            w = (math.log(frac) - lf[j]) / (lf[j + 1] - lf[j])
            d1 = math.exp((1 - w) * math.log(a) + w * math.log(b)) if b > 0 else a * (1 - w)
        out[i] = mu[i] * k * d1
    return out


# ------------------------------------------------------------------------------ likelihood
def _stack(features):
    """(the tables' reference peaks, arias, the tables, the peak criterion's alpha_peak)"""
    peak = np.array([f.peak_mps2 for f in features], float)
    arias = np.array([f.arias_mps for f in features], float)
    nm = np.array([f.newmark_m for f in features], float).reshape(len(features), -1)
    imp = np.array([f.impulse_mps for f in features], float).reshape(len(features), -1)
    alpha = np.array([f.alpha for f in features], float)
    return peak, arias, nm, imp, alpha


def _demand(name, k, p, peak, arias, nm, imp, mu, alpha=None):
    """Y* [m/s2] of every shot for criterion ``name`` at k (or c) and threshold p."""
    if name == "peak":
        return k * (peak if alpha is None else alpha)
    if name == "arias":
        return k * np.sqrt(arias)
    if name == "newmark":  # mu k D1(Y/k) = D_c
        f = _invert(nm, LEVEL_FRACTIONS, p / (mu * k))
    else:  # k J1(Y/k) = J_c
        f = _invert(imp, LEVEL_FRACTIONS, np.full(peak.shape, p / k))
    return k * f * peak


def _profile_ends(nll, x_ml, f_ml, index, limits, cut, step0=0.02, max_steps=120):
    """Ends of the likelihood-ratio set along parameter ``index`` of ``nll`` (a negative
    log-likelihood of a log-scale parameter vector): from the maximum ``x_ml`` (value
    ``f_ml``) step outward, the other parameters re-maximised from the previous step's
    solution (Nelder-Mead), growing the step while far below the cut, until nll - f_ml
    exceeds ``cut``; the crossing refined by bisection. Returns (low, high) in the parameter's
    log scale, None at an end where ``limits`` were reached first."""
    others = [i for i in range(len(x_ml)) if i != index]

    def at(v, start):
        def g(z):
            xx = np.array(x_ml, float)
            xx[others] = z
            xx[index] = v
            return nll(xx)
        r = optimize.minimize(g, start, method="Nelder-Mead",
                              options={"xatol": 1e-7, "fatol": 1e-9, "maxiter": 6000})
        return float(r.fun), r.x

    ends = []
    for sgn in (-1.0, 1.0):
        v0, z0 = float(x_ml[index]), np.asarray(x_ml, float)[others]
        step, end = step0, None
        for _ in range(max_steps):
            v = v0 + sgn * step
            if not limits[0] <= v <= limits[1]:
                break
            f, z = at(v, z0)
            if f - f_ml > cut:  # crossed: bisect between v0 (inside) and v (outside)
                a, b = v0, v
                for _ in range(6):
                    mid = 0.5 * (a + b)
                    fm, zm = at(mid, z0)
                    if fm - f_ml > cut:
                        b = mid
                    else:
                        a, z0 = mid, zm
                end = 0.5 * (a + b)
                break
            v0, z0 = v, z
            if f - f_ml < 0.25 * cut:
                step = min(step * 1.6, 0.7)
        ends.append(end)
    return ends[0], ends[1]


@dataclass
class CriterionFit:
    """One criterion fitted to the labelled shots (see the module docstring).

    ``k`` is the maximum-likelihood value ([-]; for 'arias' the coefficient c
    [m^0.5 s^-1.5]), ``k_low``..``k_high`` the central ``level`` interval of the integrated
    likelihood; ``threshold`` D_c [m] or J_c [m/s] (NaN for peak and arias) with its
    interval. ``status`` 'fit', 'separated' (the maximum sits at s -> 0: the values are
    where the search stopped and only the interval means anything) or 'too_few'.
    """

    name: str
    status: str
    n: int
    n_params: int
    k: float = float("nan")
    k_low: float = float("nan")
    k_high: float = float("nan")
    k_high_assumed: bool = False  # k_high is K_MAX, the largest k assumed, not the shots'
    #: 'two-sided', 'upper' (k < k_high), 'lower' (k > k_low), 'none' (peak and arias; the
    #: profile's set of newmark and impulse says the same through k_low = 0 and k_high_assumed)
    bound: str = ""
    k_unit: str = "-"
    threshold: float = float("nan")
    threshold_low: float = float("nan")
    threshold_high: float = float("nan")
    threshold_unit: str = ""
    s_mps2: float = float("nan")
    loglik: float = float("nan")
    aic: float = float("nan")
    misclassified: list = field(default_factory=list)
    level: float = ONE_SIGMA
    interval_method: str = ""
    theta_m_deg: float = float("nan")  # at the maximum (fitted where it is a nuisance)
    message: str = ""
    s_deg: float = float("nan")  # the inclination alone: its scatter in inclination [deg]

    def to_dict(self) -> dict:
        return asdict(self)


_UNITS = {"angle": ("", "deg"), "peak": ("-", ""), "newmark": ("-", "m"), "impulse": ("-", "m/s"),
          "arias": ("m^0.5 s^-1.5", "")}


def _angle_nll(x, d, y):
    """-log L of the inclination alone: P(collapse) = Phi((d + delta) / s), x = (delta [deg],
    log s [deg]), d = theta - theta_m [deg] per shot."""
    z = (d + x[0]) / math.exp(x[1])
    return -float(np.where(y, special.log_ndtr(z), special.log_ndtr(-z)).sum())


def _fit_angle(out: CriterionFit, th, y, theta_m_deg, ids, level) -> CriterionFit:
    """The inclination alone, the null model: P(collapse) = Phi((theta - (theta_m - delta)) / s)
    with delta [deg] (how far below theta_m the layer gives way) and s [deg] fitted by
    maximum likelihood, theta_m each shot's own (scalar or per shot; a scalar theta_m's
    error is absorbed by delta, so it is not a nuisance here); delta's interval the
    likelihood-ratio set of the profile likelihood (s maximised), chi2_1 at the level."""
    tm = np.broadcast_to(np.asarray(theta_m_deg, float), th.shape)
    d = th - tm
    span = float(np.ptp(d)) + 1.0
    lims = (-float(d.max()) - span, -float(d.min()) + span)  # delta's search [deg]
    ls_lims = (math.log(1e-6 * span), math.log(10.0 * span))
    lo_b, hi_b = np.array([lims[0], ls_lims[0]]), np.array([lims[1], ls_lims[1]])

    def nll(x):
        return _angle_nll(np.clip(x, lo_b, hi_b), d, y)

    # start: the threshold that misclassifies least (the midpoint of the best gap), s from
    # the shots' spread
    cand = -np.unique(d)
    errs = [np.mean((d + c > 0) != y) for c in cand]
    c0 = float(cand[int(np.argmin(errs))])
    starts = [[c0, math.log(max(0.3 * float(np.std(d)), 1e-3))], [c0, math.log(0.05)]]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        best = None
        for s0 in starts:
            r = optimize.minimize(nll, s0, method="Nelder-Mead",
                                  options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000})
            r = optimize.minimize(nll, r.x, method="Nelder-Mead",
                                  options={"xatol": 1e-10, "fatol": 1e-12, "maxiter": 20000})
            if best is None or r.fun < best.fun:
                best = r
    xb = np.clip(best.x, lo_b, hi_b)
    out.threshold, out.s_deg = float(xb[0]), math.exp(float(xb[1]))
    out.loglik = -float(best.fun)
    out.aic = 2.0 * out.n_params - 2.0 * out.loglik
    out.theta_m_deg = float(np.mean(tm))
    pred = d + out.threshold > 0
    out.misclassified = [ids[i] for i in np.flatnonzero(pred != y)]
    cut = 0.5 * stats.chi2.ppf(level, 1)
    lo, hi = _profile_ends(nll, xb, float(best.fun), 0, lims, cut, step0=0.01 * span)
    out.threshold_low = lims[0] if lo is None else lo
    out.threshold_high = lims[1] if hi is None else hi
    out.interval_method = ("likelihood-ratio set of the profile likelihood (s maximised), "
                           "chi2_1 at the level; theta_m each shot's own, not a nuisance "
                           "(delta absorbs a shift of a scalar theta_m)")
    said = []
    nc = int(y.sum())
    if nc in (0, len(y)):
        out.status = "separated"
        said.append(f"every shot is a {'collapse' if nc else 'crater'}: delta is bounded on "
                    "one side only")
    elif not out.misclassified and (out.s_deg < 1e-3 * span or out.loglik > -1e-3):
        out.status = "separated"
        ok_c, ok_r = d[y], d[~y]
        said.append(f"the inclination alone separates every shot: collapses at "
                    f"{-ok_c.min():.3g} deg or less below theta_m, craters at "
                    f"{-ok_r.max():.3g} deg or more (scatter -> 0: delta is where the search "
                    "stopped; quote the interval)")
    else:
        out.status = "fit"
        said.append(f"maximum likelihood: collapse within {out.threshold:.3g} deg of theta_m, "
                    f"scatter {out.s_deg:.3g} deg")
    if lo is None or hi is None:
        said.append("delta's set reaches the end of its search (the shots' range of theta - "
                    "theta_m, widened by its span)")
    out.message = "; ".join(said)
    return out


def fit_criterion(name: str, features, theta_deg, collapse, theta_m_deg,
                  g: float = STANDARD_GRAVITY_MPS2, theta_m_err_deg: float | None = None,
                  run_ids=None, level: float = ONE_SIGMA,
                  grid: tuple = CRITERIA_GRID) -> CriterionFit:
    """Fit one criterion to labelled shots: maximum likelihood and the integrated interval.

    Parameters
    ----------
    name : {'peak', 'newmark', 'impulse', 'arias'}
        The criterion.
    features : sequence of PulseFeatures
        One per shot (:func:`pulse_features`).
    theta_deg : array_like
        Inclination of each shot [deg].
    collapse : array_like of bool
        True for a collapse.
    theta_m_deg : float or array_like
        Maximum stable angle [deg], one or one per shot.
    g : float
        Gravitational acceleration [m/s2].
    theta_m_err_deg : float, optional
        Standard error of a scalar theta_m [deg], integrated over in the interval.
    run_ids : sequence of str, optional
        Names of the shots for ``misclassified``.
    level : float
        Probability of the intervals.
    grid : tuple
        Points in k, threshold, s, theta_m of the grid that finds the maximum of newmark
        and impulse (peak and arias use k from the shots' own grid).
    """
    if name not in CRITERIA:
        raise ValueError(f"criterion: expected one of {CRITERIA}, got {name!r}")
    features = list(features)
    th = np.asarray(theta_deg, float)
    y = np.asarray(collapse, bool)
    n = len(features)
    if not (len(th) == len(y) == n):
        raise ValueError(f"features, theta_deg, collapse: expected equal lengths, got {n}, "
                         f"{len(th)}, {len(y)}")
    ids = list(run_ids) if run_ids is not None else [str(i) for i in range(n)]
    npar = N_PARAMS[name]
    ku, tu = _UNITS[name]
    out = CriterionFit(name, "too_few", n, npar, k_unit=ku, threshold_unit=tu, level=level)
    if n < 3:
        out.message = f"{n} shots: at least 3 are needed"
        return out
    if name == "angle":
        return _fit_angle(out, th, y, theta_m_deg, ids, level)
    peak, arias, nm, imp, alpha = _stack(features)
    tm = np.broadcast_to(np.asarray(theta_m_deg, float), th.shape).astype(float)
    per_shot = np.ndim(theta_m_deg) > 0
    use_err = (not per_shot and theta_m_err_deg is not None and np.isfinite(theta_m_err_deg)
               and theta_m_err_deg > 0)
    m0 = collapse_margin(th, tm, g)
    mu0 = np.tan(np.deg2rad(tm))
    sign = np.where(y, 1.0, -1.0)
    has_p = npar == 3
    meas = np.sqrt(arias) if name == "arias" else alpha if name == "peak" else peak
    k_top = K_MAX  # newmark and impulse: k at most K_MAX, the search and the maximum alike
    if name == "arias" and (meas > 0).any():  # c's top (see below)
        k_top = K_MAX * float(np.max(alpha[meas > 0] / meas[meas > 0]))
    s_max = max(float(np.max(np.abs(m0))), 1e-6)
    if has_p:  # the largest threshold any shot reaches at k_top, at the lowest level
        tab = nm if name == "newmark" else imp
        scale = (mu0 if name == "newmark" else 1.0) * k_top
        p_top = float(np.max(scale * tab[:, 0]))
        if not p_top > 0:
            out.message = "no shot has a pulse above its critical level"
            return out
        p_lo = p_top * THRESHOLD_DECADES_FACTOR
    else:
        p_top = p_lo = 1.0

    nk, np_, ns, nt = grid
    if use_err:
        offs = np.linspace(-3.5, 3.5, nt) * theta_m_err_deg
    else:
        offs = np.zeros(1)

    def grid_loglike(lk_lo, lk_hi, nk, np_, ns):
        """log L on a grid of k, the threshold and s, at each theta_m offset."""
        kk = np.exp(np.linspace(lk_lo, lk_hi, nk))
        pp = np.exp(np.linspace(math.log(p_lo), math.log(p_top), np_))
        sg = np.exp(np.linspace(math.log(s_max * 1e-4), math.log(s_max), ns))
        logl = np.empty((nk, np_, ns, len(offs)))
        for it, o in enumerate(offs):
            m, mu = collapse_margin(th, tm + o, g), np.tan(np.deg2rad(tm + o))
            for ik, kv in enumerate(kk):
                for ip, pv in enumerate(pp):
                    d = _demand(name, kv, pv, peak, arias, nm, imp, mu, alpha) - m
                    z = sign[None, :] * d[None, :] / sg[:, None]
                    logl[ik, ip, :, it] = special.log_ndtr(z).sum(-1)
        return kk, pp, sg, logl

    profiled = False
    if not has_p:
        # Y* = k x (alpha_peak or sqrt(I_a)): k from the shots' own integrated likelihood
        # (shot_likelihood_k: s and theta_m integrated out, k uniform on (0, k_top], one-
        # sided where the shots allow an end), the same computation, so the peak row's
        # interval is k from the shots'. Arias' c has no bound of its own: its top is the c
        # at which some shot's c sqrt(I_a) reaches K_TOP x its alpha_peak (k_top, above).
        post = shot_likelihood_k(meas, th, y, theta_m_deg, g,
                                 theta_m_err_deg if use_err else None, k_top=k_top)
        iv = k_interval(post, level)
        out.k_low, out.k_high, out.bound = iv["k_low"], iv["k_high"], iv["bound"]
        out.interval_method = ("likelihood integrated over s and theta_m, "
                               + iv["prior"].replace("k ", "c " if name == "arias" else "k ")
                               + ("" if iv["bound"] == "two-sided" else
                                  f", one-sided ({iv['bound']} bound)"))
        x0 = [math.log(float(post["k_profile"][int(np.argmax(post["profile_loglike"]))])),
              math.log(float(post["s"][int(np.argmax(post["s_weight"]))]))]
    else:
        # k and the threshold trade off (at yields far below the peak the block's slide
        # depends on the impulse alone, D ~ mu k^2 I^2 / (2 a_c)): no prior on the threshold
        # is neutral along that ridge, and integrating over one moved the interval off the
        # truth (measured: benchmarks/criteria_coverage.py), so k's interval is the
        # likelihood-ratio set of the profile likelihood (s, the threshold and theta_m, with
        # its Gaussian term, maximised; Wilks: -2 log ratio <= chi2_1 at the level), a bound
        # where it reaches the end of the search. The grid here only finds where the maximum
        # lies (at the nominal theta_m); the set is traced below.
        kk, pp, sg, logl = grid_loglike(math.log(k_top * 1e-3), math.log(k_top), nk, np_, ns)
        profiled = True
        out.interval_method = ("likelihood-ratio set of the profile likelihood (s, the "
                               "threshold and theta_m maximised); k searched in "
                               f"({k_top * 1e-3:.3g}, {k_top:.3g}]")
        it0 = len(offs) // 2
        ib = np.unravel_index(int(np.argmax(logl[..., it0])), logl[..., it0].shape)
        x0 = [math.log(kk[ib[0]]), math.log(sg[ib[2]]), math.log(pp[ib[1]])]

    # maximum likelihood from the grid's best point; theta_m (scalar, with an error) a
    # nuisance parameter constrained by its Gaussian term, as in k from the shots
    bounds = [(math.log(k_top * 1e-9), math.log(k_top * (1 if has_p else 10))),
              (math.log(s_max * 1e-9), math.log(s_max * 10))]
    if has_p:
        bounds.append((math.log(p_lo * 1e-3), math.log(p_top * 10)))
    tm0 = float(tm[0])
    if use_err:
        x0.append(0.0)  # theta_m's offset in standard errors
        bounds.append((-10.0, 10.0))
    lo_b, hi_b = np.array([b[0] for b in bounds]), np.array([b[1] for b in bounds])

    def unpack(x):
        x = np.clip(x, lo_b, hi_b)
        kv, sv = math.exp(x[0]), math.exp(x[1])
        pv = math.exp(x[2]) if has_p else 1.0
        dz = float(x[-1]) if use_err else 0.0
        if use_err:
            tmv = np.minimum(np.maximum(tm0 + dz * theta_m_err_deg, 1e-6), 90 - 1e-6)
            m, mu = collapse_margin(th, tmv, g), np.tan(np.deg2rad(np.full(th.shape, tmv)))
        else:
            m, mu = m0, mu0
        return kv, sv, pv, dz, m, mu

    code = {"peak": 0, "arias": 0, "newmark": 1, "impulse": 2}[name]
    table = imp if name == "impulse" else nm
    tm_shots = np.ascontiguousarray(tm)
    err = float(theta_m_err_deg) if use_err else 0.0

    def nll(x):  # the likelihood of unpack(x), in one compiled pass over the shots
        return _criterion_nll_x(np.asarray(x, float), lo_b, hi_b, has_p, use_err, tm0, err,
                                code, tm_shots, th, sign, meas, peak, table, LEVEL_FRACTIONS,
                                g)

    starts = [x0, [x0[0], x0[1] - 1.0] + x0[2:]]
    if has_p:  # the nested limit (threshold -> 0: the peak criterion) as a start of its own
        j0 = np.unravel_index(int(np.argmax(logl[:, 0, :, it0])), logl[:, 0, :, it0].shape)
        starts.append([math.log(kk[j0[0]]), math.log(sg[j0[1]]), math.log(p_lo)]
                      + ([0.0] if use_err else []))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        best = None
        for start in starts:
            r = optimize.minimize(nll, start, method="Nelder-Mead",
                                  options={"xatol": 1e-9, "fatol": 1e-11, "maxiter": 40000,
                                           "maxfev": 80000})
            r = optimize.minimize(nll, r.x, method="Nelder-Mead",  # restart: NM stalls
                                  options={"xatol": 1e-9, "fatol": 1e-11, "maxiter": 40000,
                                           "maxfev": 80000})
            if best is None or r.fun < best.fun:
                best = r
    out.k, out.s_mps2, pv, dz, m, mu = unpack(best.x)
    if has_p:
        out.threshold = pv
    out.theta_m_deg = float(np.mean(tm0 + dz * theta_m_err_deg)) if use_err else float(np.mean(tm))
    out.loglik = -float(best.fun)
    out.aic = 2.0 * npar - 2.0 * out.loglik
    if profiled:
        # the set's ends from the profile itself, each parameter stepped out from the
        # maximum with the others re-maximised (the grid's coarse steps in the threshold
        # lose the narrow ridge of a large campaign: its set shrank onto the maximum's grid
        # cell and held the true k in 5 % of 240-shot campaigns)
        cut_nll = 0.5 * stats.chi2.ppf(level, 1)
        xb = np.clip(best.x, lo_b, hi_b)
        lims_k = (math.log(k_top * 1e-3), math.log(k_top))
        lims_p = (math.log(p_lo), math.log(p_top))
        ends_k = _profile_ends(nll, xb, float(best.fun), 0, lims_k, cut_nll)
        ends_p = _profile_ends(nll, xb, float(best.fun), 2, lims_p, cut_nll)
        out.k_low = 0.0 if ends_k[0] is None else math.exp(ends_k[0])
        out.k_high = k_top if ends_k[1] is None else math.exp(ends_k[1])  # K_MAX: said below
        out.threshold_low = 0.0 if ends_p[0] is None else math.exp(ends_p[0])
        out.threshold_high = math.inf if ends_p[1] is None else math.exp(ends_p[1])
    pred = _demand(name, out.k, pv, peak, arias, nm, imp, mu, alpha) > m
    out.misclassified = [ids[i] for i in np.flatnonzero(pred != y)]
    said = []
    if out.s_mps2 < s_max * 1e-6 or (not out.misclassified and out.loglik > -1e-3):
        out.status = "separated"
        said.append("the outcomes are separated (scatter -> 0): the maximum-likelihood "
                    "values are where the search stopped, not estimates; quote the interval")
    else:
        out.status = "fit"
        said.append("maximum likelihood")
    if math.isfinite(out.k_low) and not out.k_low <= out.k <= out.k_high:
        said.append(f"the maximum-likelihood {'c' if name == 'arias' else 'k'} lies outside "
                    f"its own {level:.0%} interval (the likelihood integrated over the scatter "
                    "and the maximum disagree, as they do where the criterion's threshold "
                    "describes the shots poorly): quote the interval")
    at_top = profiled and ends_k[1] is None
    out.k_high_assumed = at_top
    if at_top and out.k_low > 0.0:
        said.append(f"k is bounded below only by the shots (k > {out.k_low:.3g} at "
                    f"{level:.0%}; the set reaches k = {K_MAX:g}, the largest k assumed: the "
                    "layer takes no more of the pulse than the sensor records): the likelihood "
                    "stays high to there, where k and the threshold trade off")
    if out.k_low == 0.0 and not at_top:
        said.append(f"k is bounded above only (k < {out.k_high:.3g} at {level:.0%})")
    if out.k_low == 0.0 and at_top:
        said.append(f"k is not determined: the likelihood stays high over the whole search "
                    f"range (up to k = {K_MAX:g})")
    if has_p and out.k >= k_top * 0.999:
        said.append(f"the maximum-likelihood k is at the largest k assumed ({K_MAX:g}): at "
                    "yields far below the peak the slide depends on the impulse alone, so "
                    "these shots determine only k^2 / threshold, and the fit would take more of "
                    "the pulse than the sensor records")
    if has_p and out.threshold_low == 0.0:
        said.append(f"the shots allow {'D_c' if name == 'newmark' else 'J_c'} -> 0, where "
                    "this criterion is the peak's")
    out.message = "; ".join(said)
    return out


#: The criteria that read the pulse's time course (the peak reads one sample of it).
TIME_COURSE = ("newmark", "impulse", "arias")


def peak_or_time_course(fits: dict) -> dict:
    """The question the paper's block model poses, one level above which criterion: does the
    pulse's peak decide the outcome, or its time course?

    The rule of :func:`select_criterion` on the peak and the time-course criteria: newmark
    and impulse nest the peak (D_c, J_c -> 0) and reject it by the boundary likelihood-ratio
    test (LR > :data:`BOUNDARY_LR_CRITICAL`: under the peak, in 5 % of campaigns for each);
    arias, not nested, by an AIC more than :data:`AIC_INDISTINCT` lower. The time course is
    preferred where one rejects the peak; the peak where none does and arias' AIC is more
    than :data:`AIC_INDISTINCT` above it (a nested criterion that does not reject the peak
    buys nothing with its threshold); otherwise the shots cannot tell. ``delta_aic`` is the
    peak's AIC minus the lowest of the time-course criteria'.

    Parameters
    ----------
    fits : dict
        name -> :class:`CriterionFit` (or its dict), as :func:`compare_criteria` fits them.
    """
    f = {c: (v if isinstance(v, dict) else v.to_dict()) for c, v in fits.items()}
    ok = {c: v for c, v in f.items() if np.isfinite(v["aic"])}
    tc = [c for c in TIME_COURSE if c in ok]
    if "peak" not in ok or not tc:
        return {"preferred": None, "delta_aic": float("nan"), "best_time_course": None,
                "verdict": "not compared: the peak or every time-course criterion unfitted"}
    best = min(tc, key=lambda c: ok[c]["aic"])
    d = ok["peak"]["aic"] - ok[best]["aic"]
    tests = {c: _rejects(c, ok[c], "peak", ok["peak"]) for c in tc}

    def said_of(c):
        t = tests[c]
        return (f"{c} LR {t['statistic']:.2f}" if t["test"] != "AIC"
                else f"{c} AIC {-t['statistic']:+.1f}")

    rej = [c for c in tc if tests[c]["rejects"]]
    if rej:
        pref = "time course"
        said = ("the pulse's time course is preferred over its peak: "
                + ", ".join(said_of(c) for c in rej) + " against the peak ("
                + f"LR critical {BOUNDARY_LR_CRITICAL:.2f}, AIC {AIC_INDISTINCT:g})")
    elif all(tests[c]["test"] != "AIC" or -tests[c]["statistic"] > AIC_INDISTINCT + 1e-3
             for c in tc):
        pref = "peak"
        said = ("the peak is preferred over the pulse's time course: "
                + ", ".join(said_of(c) for c in tc)
                + f" (none rejects it: LR critical {BOUNDARY_LR_CRITICAL:.2f}, AIC "
                f"{AIC_INDISTINCT:g})")
    else:
        pref = None
        close = [c for c in tc if tests[c]["test"] == "AIC"]
        said = ("the shots cannot tell the peak from the pulse's time course: "
                + ", ".join(f"{c}'s AIC {-tests[c]['statistic']:+.1f} from the peak's, within "
                            f"{AIC_INDISTINCT:g}" for c in close))
    return {"preferred": pref, "delta_aic": float(d), "best_time_course": best,
            "verdict": said}


def _rejects(rname: str, richer: dict, sname: str, simpler: dict) -> dict:
    """Whether criterion ``rname`` (its fit ``richer``: ``loglik``, ``aic``) rejects
    ``sname``: the boundary likelihood-ratio test where ``sname`` is ``rname`` at the edge of
    its parameter space (:data:`NESTED`: LR = 2 (log L_richer - log L_simpler) >
    :data:`BOUNDARY_LR_CRITICAL`), else AIC (lower by more than :data:`AIC_INDISTINCT`)."""
    pair = (rname, sname)
    if pair in NESTED:
        lr = max(2.0 * (richer["loglik"] - simpler["loglik"]), 0.0)
        return {"richer": pair[0], "simpler": pair[1], "test": "boundary LR",
                "statistic": lr, "critical": BOUNDARY_LR_CRITICAL,
                "rejects": bool(lr > BOUNDARY_LR_CRITICAL)}
    d = simpler["aic"] - richer["aic"]
    return {"richer": pair[0], "simpler": pair[1], "test": "AIC", "statistic": d,
            "critical": AIC_INDISTINCT, "rejects": bool(d > AIC_INDISTINCT + 1e-3)}


#: The selection rule in words (on the page and in the criteria guide).
SELECTION_RULE = (
    "the preferred criterion is the simplest one that no richer one rejects. Simplest first: "
    "the inclination alone (angle), then one number of the pulse (peak, arias), then its time "
    "course with a threshold (newmark, impulse). A richer criterion that nests a simpler one "
    "(newmark and impulse with D_c, J_c -> 0 are the peak) rejects it by the boundary "
    "likelihood-ratio test (2 x the log-likelihood gain above 2.71, the 5 % point of "
    "1/2 chi2_0 + 1/2 chi2_1; Self & Liang 1987); any other richer criterion rejects it by "
    "an AIC more than 2 lower (Burnham & Anderson 2002); a criterion whose AIC is no lower than "
    "that of an equally simple one so rejected falls with it. Among the equally simple criteria "
    "that survive, the lowest AIC (equal to 0.01: the one listed first, the paper's peak before "
    "arias); those within 2 of it are named as not told apart.")


def select_criterion(fits: dict) -> dict:
    """:data:`SELECTION_RULE` applied to fitted criteria (name -> CriterionFit or its dict).

    Returns
    -------
    dict
        ``preferred`` (a name, or None where none was fitted), ``tied`` (equally simple
        survivors within :data:`AIC_INDISTINCT` of it), ``tests`` (every richer-simpler pair:
        :func:`_rejects`), ``pulse_matters`` (False where the inclination alone is preferred,
        None where it was not fitted), ``verdict`` (words).
    """
    f = {c: (v if isinstance(v, dict) else v.to_dict()) for c, v in fits.items()}
    ok = {c: v for c, v in f.items() if np.isfinite(v.get("aic", np.nan))}
    if not ok:
        return {"preferred": None, "tied": [], "tests": [], "pulse_matters": None,
                "verdict": "no criterion could be fitted", "rule": SELECTION_RULE}
    tests = [_rejects(r, ok[r], s, ok[s]) for s in ok for r in ok
             if COMPLEXITY[r] > COMPLEXITY[s]]
    rejected = {t["simpler"] for t in tests if t["rejects"]}
    # a criterion that fits no better (AIC) than an equally simple one a richer criterion
    # rejects falls with it (arias ranks the shots as the peak does at one pulse shape: the
    # nested test rejects the peak where AIC alone would keep arias)
    rejected |= {c for c in ok for r in rejected if COMPLEXITY[c] == COMPLEXITY[r]
                 and ok[c]["aic"] >= ok[r]["aic"] - 1e-9}
    pref, tied = None, []
    for level in sorted({COMPLEXITY[c] for c in ok}):
        alive = [c for c in ok if COMPLEXITY[c] == level and c not in rejected]
        if alive:
            low = min(ok[c]["aic"] for c in alive)
            # AIC equal to 0.01 (peak and arias at one pulse shape): the one listed first
            pref = next(c for c in CRITERIA if c in alive and ok[c]["aic"] <= low + 0.01)
            tied = [c for c in alive if c != pref
                    and ok[c]["aic"] - ok[pref]["aic"] <= AIC_INDISTINCT + 1e-3]
            break
    if pref is None:  # every level rejected by a richer one: the richest's lowest AIC
        pref = min(ok, key=lambda c: (-COMPLEXITY[c], ok[c]["aic"]))
    by = {t["richer"]: t for t in tests if t["simpler"] == pref}

    def against(c):
        t = by[c]
        return (f"{c} LR {t['statistic']:.2f} <= {t['critical']:.2f}" if t["test"] != "AIC"
                else f"{c} AIC {-t['statistic']:+.1f}")

    if pref == "angle":
        said = ("the outcomes are explained by the inclination alone: no pulse criterion beats "
                "it (" + ", ".join(against(c) for c in by) + ")")
    else:
        beat = [t for t in tests if t["simpler"] == "angle" and t["richer"] == pref]
        why = (f"it beats the inclination alone (AIC {-beat[0]['statistic']:+.1f})"
               if beat else "the inclination alone was not fitted")
        richer = [c for c in by]
        said = (f"{pref} is preferred: {why}"
                + (f"; no richer criterion rejects it ({', '.join(against(c) for c in richer)})"
                   if richer else ""))
    if tied:
        said += f"; {', '.join(tied)} within {AIC_INDISTINCT:g} of its AIC (not told apart)"
    pm = None if "angle" not in ok else pref != "angle"
    return {"preferred": pref, "tied": tied, "tests": tests, "pulse_matters": pm,
            "verdict": said, "rule": SELECTION_RULE}


def compare_criteria(features, theta_deg, collapse, theta_m_deg,
                     g: float = STANDARD_GRAVITY_MPS2, theta_m_err_deg: float | None = None,
                     run_ids=None, level: float = ONE_SIGMA, criteria=CRITERIA) -> dict:
    """Fit every criterion and say which the shots prefer (:func:`select_criterion`).

    Returns
    -------
    dict
        ``{"criteria": {name: CriterionFit.to_dict()}, "preferred": name, "delta_aic": {name:
        AIC - min AIC}, "distinguishable": bool, "verdict": str, "selection": {...},
        "durations_s": [min, max], "peak_or_time_course": {...}}``; ``preferred`` by
        :data:`SELECTION_RULE`; ``distinguishable`` is False when another criterion is not
        told apart from the preferred one (equally simple and within
        :data:`AIC_INDISTINCT`); ``peak_or_time_course``: :func:`peak_or_time_course`.
    """
    features = list(features)
    fits = {c: fit_criterion(c, features, theta_deg, collapse, theta_m_deg, g,
                             theta_m_err_deg, run_ids, level) for c in criteria}
    ok = {c: f for c, f in fits.items() if np.isfinite(f.aic)}
    out = {"criteria": {c: f.to_dict() for c, f in fits.items()}, "preferred": None,
           "delta_aic": {}, "distinguishable": False, "level": level}
    durs = [f.duration_s for f in features if f.duration_s > 0]
    out["durations_s"] = [min(durs), max(durs)] if durs else [float("nan")] * 2
    out["peak_or_time_course"] = peak_or_time_course(fits)
    sel = select_criterion(fits)
    out["selection"] = sel
    if not ok:
        out["verdict"] = "no criterion could be fitted"
        return out
    low = min(f.aic for f in ok.values())
    out["preferred"] = sel["preferred"]
    out["delta_aic"] = {c: f.aic - low for c, f in ok.items()}
    out["distinguishable"] = not sel["tied"]
    out["verdict"] = sel["verdict"]
    return out
