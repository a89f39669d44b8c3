"""theta_m(W): the tilt tests' maximum stable angle per water content, its interpolation in W,
the plateau mean and its consistency test (paper, Sec. 3)."""

from __future__ import annotations

import math

import numpy as np
import pandas as pd

#: The paper's plateau range of water content, where theta_m is nearly constant (68.4 deg).
PAPER_PLATEAU_W = (0.0069, 0.020)


# ----------------------------------------------------------------------------------------
# theta_m(W)
# ----------------------------------------------------------------------------------------
def theta_m_table(measurements: pd.DataFrame) -> pd.DataFrame:
    """Per water content: mean, sample standard deviation, standard error and n.

    Parameters
    ----------
    measurements : DataFrame
        Columns ``W`` [-] and ``theta_m_deg`` [deg], one row per measurement.

    Returns
    -------
    DataFrame
        Columns W, theta_m_mean_deg, theta_m_std_deg, theta_m_sem_deg, n (sem = std / sqrt(n);
        NaN for n = 1).
    """
    g = measurements.groupby("W")["theta_m_deg"]
    out = pd.DataFrame({"theta_m_mean_deg": g.mean(), "theta_m_std_deg": g.std(ddof=1),
                        "n": g.size()}).reset_index()
    out["theta_m_sem_deg"] = out["theta_m_std_deg"] / np.sqrt(out["n"])
    return out[["W", "theta_m_mean_deg", "theta_m_std_deg", "theta_m_sem_deg", "n"]]


def theta_m_at(W, table: pd.DataFrame):
    """theta_m at water content W [deg], with its standard error.

    Rule: piecewise linear between the measured W (means), constant beyond the first and the
    last. The standard error is propagated from the two neighbouring means, taken as
    independent: sqrt((1 - w)^2 s_i^2 + w^2 s_j^2).

    Returns
    -------
    (value, err) : ndarrays [deg]
    """
    t = table.sort_values("W")
    ws = t["W"].to_numpy(float)
    ms = t["theta_m_mean_deg"].to_numpy(float)
    ss = np.nan_to_num(t["theta_m_sem_deg"].to_numpy(float))
    W = np.atleast_1d(np.asarray(W, dtype=float))
    if len(ws) == 0:
        raise ValueError("theta_m table is empty")
    value = np.interp(W, ws, ms)
    j = np.clip(np.searchsorted(ws, W, side="right"), 1, max(1, len(ws) - 1))
    i = j - 1
    if len(ws) == 1:
        err = np.full_like(W, ss[0])
    else:
        w = np.clip((W - ws[i]) / (ws[j] - ws[i]), 0.0, 1.0)
        err = np.sqrt((1 - w) ** 2 * ss[i] ** 2 + w**2 * ss[j] ** 2)
    return value, err


def theta_m_plateau(measurements: pd.DataFrame, w_min: float = PAPER_PLATEAU_W[0],
                    w_max: float = PAPER_PLATEAU_W[1]) -> dict:
    """Plateau value of theta_m over w_min <= W <= w_max (the paper: 68.4 deg).

    The mean of all measurements in the range, with its standard error std / sqrt(N). Any
    trend of theta_m inside the range widens std, so the error stays conservative.

    Returns
    -------
    dict
        ``mean_deg``, ``sem_deg``, ``n`` (measurements), ``n_W`` (water contents), ``w_min``,
        ``w_max``.
    """
    sel = measurements[(measurements["W"] >= w_min - 1e-12) & (measurements["W"] <= w_max + 1e-12)]
    x = sel["theta_m_deg"].to_numpy(float)
    if len(x) == 0:
        raise ValueError(f"no theta_m measurement with {w_min} <= W <= {w_max}")
    sem = float(np.std(x, ddof=1) / math.sqrt(len(x))) if len(x) > 1 else float("nan")
    return {"mean_deg": float(np.mean(x)), "sem_deg": sem, "n": int(len(x)),
            "n_W": int(sel["W"].nunique()), "w_min": w_min, "w_max": w_max}


#: A plateau whose per-W means are this improbable under a common value is warned about.
PLATEAU_P_WARN = 0.01


def plateau_consistency(measurements: pd.DataFrame, w_min: float = PAPER_PLATEAU_W[0],
                        w_max: float = PAPER_PLATEAU_W[1]) -> dict:
    """Is theta_m flat over w_min <= W <= w_max? A chi-square test of the per-W means.

    chi2 = sum_i ((m_i - m_w) / se_i)^2 over the water contents in the range, m_i the mean and
    se_i the standard error of the measurements at W_i, m_w their inverse-variance weighted
    mean; dof = (number of W) - 1; p = P(chi2_dof > chi2). A W with a single measurement
    has no standard error and is left out of the test (and counted).

    Returns
    -------
    dict
        ``chi2``, ``dof``, ``p``, ``max_dev_se`` (largest abs(m_i - m_w) / se_i), ``W_max_dev``,
        ``n_W_tested``, ``n_W_single``, ``n_W_no_spread`` (repeated but all equal: no standard
        error), ``consistent`` (p >= :data:`PLATEAU_P_WARN`; True when there is nothing to
        test).
    """
    from scipy import stats

    sel = measurements[(measurements["W"] >= w_min - 1e-12) & (measurements["W"] <= w_max + 1e-12)]
    tbl = theta_m_table(sel) if len(sel) else theta_m_table(measurements.iloc[:0])
    ok = tbl["n"] >= 2
    ok &= tbl["theta_m_sem_deg"] > 0
    t = tbl[ok]
    out = {"chi2": float("nan"), "dof": 0, "p": float("nan"), "max_dev_se": float("nan"),
           "W_max_dev": float("nan"), "n_W_tested": int(len(t)),
           "n_W_single": int((tbl["n"] < 2).sum()),
           # repeated at a W, but all equal: no standard error to test against
           "n_W_no_spread": int(((tbl["n"] >= 2) & ~(tbl["theta_m_sem_deg"] > 0)).sum()),
           "consistent": True}
    if len(t) < 2:
        return out
    m = t["theta_m_mean_deg"].to_numpy(float)
    se = t["theta_m_sem_deg"].to_numpy(float)
    w = 1.0 / se**2
    mw = float(np.sum(w * m) / np.sum(w))
    dev = (m - mw) / se
    chi2 = float(np.sum(dev**2))
    dof = len(t) - 1
    p = float(stats.chi2.sf(chi2, dof))
    i = int(np.argmax(np.abs(dev)))
    out.update(chi2=chi2, dof=dof, p=p, max_dev_se=float(abs(dev[i])),
               W_max_dev=float(t["W"].iloc[i]), consistent=bool(p >= PLATEAU_P_WARN))
    return out
