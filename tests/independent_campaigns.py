"""A campaign generator independent of labkit.synth, for coverage tests of k from shots.

Written separately from labkit/synth.py (tables only, its own block-model formula, its own
draws) so that an error shared by the generator and the fit cannot hide: the collapse rule is
coded here from the paper's Eq. collapse_condition, g sin(theta) > tan(theta_m) (g cos(theta)
- k alpha_peak - eps), not with labkit.model.collapse_margin.
"""

from __future__ import annotations

import math

import numpy as np

G = 9.80665  # m/s2, standard gravity (CODATA; scipy.constants.g)


def _plateau_draws(rng, theta_m, theta_m_sd, n_theta_m, below_deg, alpha_mean, alpha_sd,
                   n_shots):
    """theta_m measured n_theta_m times (mean, s.e.), the shots' inclinations below the true
    theta_m and their alpha_peak (gamma), in this order of draws."""
    meas = theta_m + theta_m_sd * rng.standard_normal(n_theta_m)
    tm_mean = float(meas.mean())
    tm_sem = float(meas.std(ddof=1) / math.sqrt(n_theta_m))
    theta = theta_m - rng.uniform(below_deg[0], below_deg[1], n_shots)
    shape = (alpha_mean / alpha_sd) ** 2
    alpha = rng.gamma(shape, alpha_mean / shape, n_shots)
    return tm_mean, tm_sem, theta, alpha


def plateau_campaign(rng: np.random.Generator, k: float = 0.034, s: float = 0.035,
                     theta_m: float = 68.4, n_shots: int = 50, n_theta_m: int = 15,
                     theta_m_sd: float = 0.8, below_deg: tuple = (0.2, 6.0),
                     alpha_mean: float = 8.2, alpha_sd: float = 3.0):
    """50 plateau shots at inclinations uniform in ``below_deg`` degrees below the true
    theta_m, alpha_peak from a gamma distribution (the paper's mean 8.2, sd 3.0 m/s2), the
    collapse threshold scattered by s [m/s2]; theta_m measured ``n_theta_m`` times.

    Returns (alpha [m/s2], theta [deg], collapse (bool), theta_m mean [deg], its s.e. [deg]).
    """
    tm_mean, tm_sem, theta, alpha = _plateau_draws(rng, theta_m, theta_m_sd, n_theta_m,
                                                   below_deg, alpha_mean, alpha_sd, n_shots)
    eps = s * rng.standard_normal(n_shots)
    t, tm = np.radians(theta), math.radians(theta_m)
    collapse = G * np.sin(t) > math.tan(tm) * (G * np.cos(t) - k * alpha - eps)
    return alpha, theta, collapse, tm_mean, tm_sem


def half_sine_newmark(A: float, y: float, T: float) -> float:
    """Newmark's rigid block under a half-sine pulse A sin(pi t / T), 0 <= t <= T, yield y
    (accelerations of the block [m/s2]; pulse length T [s]), in closed form: the block
    starts at t1 = (T / pi) asin(y / A), moves with
    v(t) = (A T / pi) (cos(pi t1 / T) - cos(pi t / T)) - y (t - t1)
    while in the pulse, and decelerates at y after it. Where v returns to zero inside the
    pulse (brentq on the closed-form v) the slide ends there. Returns D [m]."""
    from scipy.optimize import brentq

    if not A > y:
        return 0.0
    w = math.pi / T
    t1 = math.asin(y / A) / w

    def v(t):
        return (A / w) * (math.cos(w * t1) - math.cos(w * t)) - y * (t - t1)

    def x(t):  # displacement since t1, integral of v
        return ((A / w) * (math.cos(w * t1) * (t - t1) - (math.sin(w * t) - math.sin(w * t1))
                           / w) - 0.5 * y * (t - t1) ** 2)

    # v rises while A sin > y (to t2 = T - t1), then falls; it may reach 0 before T
    t2 = T - t1
    if v(T) <= 0.0:
        return x(brentq(v, t2, T, xtol=1e-15 * T, rtol=1e-14))
    return x(T) + v(T) ** 2 / (2.0 * y)


#: Campaign designs for the criteria (issue 24): name -> (generating criterion, pulse
#: durations [s], inclinations below theta_m [deg]). A lab shoots where the outcome changes:
#: under the sliding block at D_c = 10 nm that boundary lies nearer theta_m than under the
#: peak (a slide of 10 nm needs k alpha_peak 1.2-3.2 times a_c for pulses of 1-0.25 ms and
#: 7-13 times for 0.1 ms, at alpha_peak 5-11 m/s2),
#: so the design that straddles it is 0.05-2 deg below theta_m, the peak's 0.2-4 deg;
#: 0.1-1 ms is the lab's range of durations, 0.25-1 ms the issue's smallest spread (4x).
CRITERION_DESIGNS = {
    "peak": ("peak", (0.1e-3, 1e-3), (0.2, 4.0)),
    "newmark": ("newmark", (0.1e-3, 1e-3), (0.05, 2.0)),
    "newmark-4x": ("newmark", (0.25e-3, 1e-3), (0.05, 2.0)),
    "newmark-0.2deg": ("newmark", (0.25e-3, 1e-3), (0.2, 4.0)),
    "newmark-1ms": ("newmark", (1e-3, 1e-3), (0.05, 2.0)),
    # the inclination alone (issue 35): the layer gives way within ANGLE_DELTA_DEG of theta_m
    # whatever the pulse; the design straddles that, 0.05-3 deg below
    "angle": ("angle", (0.1e-3, 1e-3), (0.05, 3.0)),
}

#: The inclination alone's generator: collapse when theta > theta_m - delta + eps, eps
#: normal with sd ANGLE_S_DEG [deg].
ANGLE_DELTA_DEG = 1.5
ANGLE_S_DEG = 0.2

#: Adaptive campaigns (labkit.model.design): name -> (generating criterion, durations [s],
#: the first shots' inclinations below theta_m [deg], how many shots first, rounds of
#: designed shots). The first shots follow the design of the same criterion above; each round
#: refits the criteria and shoots (n_shots - first) / rounds more where they disagree, each a
#: repeat of a recorded shot's projectile (its pulse duration) with a fresh amplitude.
ADAPTIVE_DESIGNS = {
    "newmark-adaptive": ("newmark", (0.1e-3, 1e-3), (0.05, 2.0), 20, 4),
    "peak-adaptive": ("peak", (0.1e-3, 1e-3), (0.2, 4.0), 20, 4),
    "angle-adaptive": ("angle", (0.1e-3, 1e-3), (0.05, 3.0), 20, 4),
}


def alpha_draws(rng: np.random.Generator, n: int, alpha_mean: float = 8.2,
                alpha_sd: float = 3.0) -> np.ndarray:
    """alpha_peak [m/s2] of n shots, gamma distributed as in the campaigns."""
    shape = (alpha_mean / alpha_sd) ** 2
    return rng.gamma(shape, alpha_mean / shape, n)


def criterion_outcomes(rng: np.random.Generator, criterion: str, alpha, tau, theta,
                       k: float = 0.034, s: float = 0.02, d_c: float = 1e-8,
                       theta_m: float = 68.4) -> np.ndarray:
    """Outcomes (True: collapse) of shots of alpha_peak ``alpha`` [m/s2], half-sine pulses of
    length ``tau`` [s] at inclinations ``theta`` [deg], the threshold scattered by s [m/s2]
    (one normal draw per shot), decided by ``criterion`` as :func:`criterion_campaign`
    says ('angle': by the inclination alone, :data:`ANGLE_DELTA_DEG`); theta_m the true one
    [deg]."""
    alpha, tau, theta = (np.asarray(v, float) for v in (alpha, tau, theta))
    if criterion == "angle":  # the pulse plays no part
        return theta > theta_m - ANGLE_DELTA_DEG + ANGLE_S_DEG * rng.standard_normal(alpha.size)
    eps = s * rng.standard_normal(alpha.size)
    t, tm = np.radians(theta), math.radians(theta_m)
    a_c = G * np.cos(t) - G * np.sin(t) / math.tan(tm)  # the paper's critical acceleration
    if criterion == "peak":
        return k * alpha > a_c + eps
    if criterion == "newmark":
        mu = math.tan(tm)
        d = np.array([half_sine_newmark(mu * k * a, mu * (c + e), T) if c + e > 0 else math.inf
                      for a, c, e, T in zip(alpha, a_c, eps, tau, strict=True)])
        return d > d_c
    raise ValueError(criterion)


def criterion_campaign(rng: np.random.Generator, criterion: str = "peak", k: float = 0.034,
                       s: float = 0.02, d_c: float = 1e-8, theta_m: float = 68.4,
                       n_shots: int = 60, durations: tuple = (0.25e-3, 1e-3),
                       n_theta_m: int = 15, theta_m_sd: float = 0.8,
                       below_deg: tuple = (0.2, 4.0), alpha_mean: float = 8.2,
                       alpha_sd: float = 3.0):
    """Plateau shots with half-sine pulses of durations log-uniform in ``durations`` [s],
    the outcome decided by ``criterion``: 'peak' (the paper's Eq. collapse_condition with
    the threshold scattered by s [m/s2]) or 'newmark' (:func:`half_sine_newmark` with
    A = tan(theta_m) k alpha, y = tan(theta_m) (a_c + eps), collapse when D > d_c [m]).

    Returns (alpha [m/s2], tau [s], theta [deg], collapse (bool), theta_m mean [deg], its
    s.e. [deg]).
    """
    tm_mean, tm_sem, theta, alpha = _plateau_draws(rng, theta_m, theta_m_sd, n_theta_m,
                                                   below_deg, alpha_mean, alpha_sd, n_shots)
    tau = np.exp(rng.uniform(math.log(durations[0]), math.log(durations[1]), n_shots))
    collapse = criterion_outcomes(rng, criterion, alpha, tau, theta, k, s, d_c, theta_m)
    return alpha, tau, theta, collapse, tm_mean, tm_sem
