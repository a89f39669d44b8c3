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


def plateau_campaign(rng: np.random.Generator, k: float = 0.034, s: float = 0.035,
                     theta_m: float = 68.4, n_shots: int = 50, n_theta_m: int = 15,
                     theta_m_sd: float = 0.8, below_deg: tuple = (0.2, 6.0),
                     alpha_mean: float = 8.2, alpha_sd: float = 3.0):
    """50 plateau shots at inclinations uniform in ``below_deg`` degrees below the true
    theta_m, alpha_peak from a gamma distribution (the paper's mean 8.2, sd 3.0 m/s2), the
    collapse threshold scattered by s [m/s2]; theta_m measured ``n_theta_m`` times.

    Returns (alpha [m/s2], theta [deg], collapse (bool), theta_m mean [deg], its s.e. [deg]).
    """
    meas = theta_m + theta_m_sd * rng.standard_normal(n_theta_m)
    tm_mean = float(meas.mean())
    tm_sem = float(meas.std(ddof=1) / math.sqrt(n_theta_m))
    theta = theta_m - rng.uniform(below_deg[0], below_deg[1], n_shots)
    shape = (alpha_mean / alpha_sd) ** 2
    alpha = rng.gamma(shape, alpha_mean / shape, n_shots)
    eps = s * rng.standard_normal(n_shots)
    t, tm = np.radians(theta), math.radians(theta_m)
    collapse = G * np.sin(t) > math.tan(tm) * (G * np.cos(t) - k * alpha - eps)
    return alpha, theta, collapse, tm_mean, tm_sem
