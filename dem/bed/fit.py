"""Attenuation fits with lmfit: the paper's alpha_peak(Z), beta(Z) and alpha_peak(Z, r).

From an ensemble of impacts: per speed, the mean and standard error over the impacts of
alpha~(r~, z~) = alpha_peak(r, z) / (V / T), T = sqrt(D / g) (paper, Eq.
dimensionless_alpha_peak), where alpha_peak is the downward peak of the particle-averaged
vertical contact acceleration in each bin (r bins of width d, z bins of width 2 d measured down
from the bed surface; bin centres r~ = j + 1/2, z~ = 2k + 1).

- axis: ln alpha~(0, z~) = ln alpha0 - gamma1 ln z~ over the z~ range, weighted by the
  standard errors (in log space: well conditioned, alpha0 and gamma1 with their covariance);
- radial: alpha~(r~, z~) = A exp(-beta r~^2) at each depth for r~ <= r_max;
- beta: ln beta = ln beta0 - gamma2 ln z~ over the z~ range, weighted by the errors of beta.

The two groups (alpha0, gamma1) and (beta0, gamma2) come from separate fits: their cross
covariance is set to zero.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import lmfit
import numpy as np
from scipy.constants import g as STANDARD_GRAVITY_MPS2

__all__ = ["EnsembleProfiles", "load_impacts", "ensemble_profiles", "fit_power_law",
           "fit_gaussian", "beta_profile", "fit_attenuation", "AttenuationFit"]


def load_impacts(run_dir) -> list[dict]:
    """Every impact_*.npz of a run folder, as dicts of arrays."""
    out = []
    for p in sorted(Path(run_dir).glob("impact_*.npz")):
        with np.load(p) as z:
            out.append({k: z[k] for k in z.files} | {"file": p.name})
    return out


@dataclass
class EnsembleProfiles:
    """alpha~ per speed: mean and standard error over impacts, shape (r bins, z bins)."""

    speed_mps: float
    n_impacts: int
    r_tilde: np.ndarray
    z_tilde: np.ndarray
    mean: np.ndarray
    sem: np.ndarray
    axis_t_tilde: np.ndarray = field(default_factory=lambda: np.zeros(0))
    axis_mean: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))


def ensemble_profiles(impacts: list[dict], diameter_m: float, projectile_diameter_m: float,
                      g: float = STANDARD_GRAVITY_MPS2,
                      z_offset: float = 0.0) -> dict[float, EnsembleProfiles]:
    """Normalise and average the impacts of each speed (paper, Eqs. dimensionless_r_and_Z and
    dimensionless_alpha_peak). ``z_offset`` [d] moves the surface up (> 0): every depth grows by
    it, the way a different surface definition would move them."""
    T = math.sqrt(projectile_diameter_m / g)
    out = {}
    for v in sorted({float(i["speed_mps"]) for i in impacts}, reverse=True):
        sel = [i for i in impacts if float(i["speed_mps"]) == v]
        a = np.stack([np.where(np.isfinite(i["max_down"]), i["max_down"], np.nan) for i in sel])
        a = a / (v / T)
        rw = float(sel[0]["r_width_m"]) / diameter_m
        zw = float(sel[0]["z_width_m"]) / diameter_m
        nr, nz = a.shape[1:]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            mean = np.nanmean(a, 0)
            n = np.sum(np.isfinite(a), 0)
            sem = np.nanstd(a, 0, ddof=1) / np.sqrt(np.maximum(n, 1)) if len(sel) > 1 \
                else np.full_like(mean, np.nan)
        ax_t = np.asarray(sel[0].get("axis_t", np.zeros(0)), float) / T
        series = [np.asarray(i["axis_series"], float) for i in sel
                  if np.asarray(i.get("axis_series", [])).size]
        m = min((len(s) for s in series), default=0)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # empty bins stay NaN
            ax = np.nanmean(np.stack([s[:m] for s in series]), 0) / (v / T) if m \
                else np.zeros((0, nz))
        out[v] = EnsembleProfiles(v, len(sel), (np.arange(nr) + 0.5) * rw,
                                  (np.arange(nz) + 0.5) * zw + z_offset, mean, sem, ax_t[:m], ax)
    return out


def _bound_warnings(res) -> list[str]:
    return [f"{p.name} at a bound ({p.value:.4g})" for p in res.params.values()
            if p.vary and (np.isclose(p.value, p.min) or np.isclose(p.value, p.max))]


def fit_power_law(z, y, y_err, z_range=(10.0, 20.0)):
    """y = c z^-gamma fitted as ln y = ln c - gamma ln z, weights y / y_err.

    Returns (c, gamma, cov (2 x 2) of (c, gamma), lmfit result, mask used)."""
    z, y, e = (np.asarray(a, float) for a in (z, y, y_err))
    m = (z > z_range[0]) & (z < z_range[1]) & np.isfinite(y) & (y > 0)
    if m.sum() < 3:
        raise ValueError(f"fewer than 3 points with {z_range[0]} < z~ < {z_range[1]}")
    e = np.where(np.isfinite(e) & (e > 0), e, np.nan)
    w = np.where(np.isfinite(e[m]), y[m] / e[m], np.nan)
    if np.all(np.isnan(w)):
        w = np.ones(m.sum())
    w = np.where(np.isnan(w), np.nanmedian(w), w)
    lz, ly = np.log(z[m]), np.log(y[m])
    p = lmfit.Parameters()
    slope, icpt = np.polyfit(lz, ly, 1)
    p.add("ln_c", value=icpt)
    p.add("gamma", value=-slope)
    res = lmfit.minimize(lambda q: (ly - (q["ln_c"] - q["gamma"] * lz)) * w, p,
                         scale_covar=True)
    lnc, gam = res.params["ln_c"].value, res.params["gamma"].value
    c = math.exp(lnc)
    if res.covar is None:
        cov = np.full((2, 2), np.nan)
    else:
        J = np.array([[c, 0.0], [0.0, 1.0]])  # d(c, gamma) / d(ln c, gamma)
        cov = J @ res.covar @ J.T
    return c, gam, cov, res, m


def fit_gaussian(r, y, y_err, r_max=17.0):
    """y = A exp(-beta r^2) for r <= r_max; returns (A, beta, beta_err, lmfit result)."""
    r, y, e = (np.asarray(a, float) for a in (r, y, y_err))
    m = (r <= r_max) & np.isfinite(y) & (y > 0)
    if m.sum() < 3:
        raise ValueError("fewer than 3 radial points")
    w = np.where(np.isfinite(e[m]) & (e[m] > 0), 1 / e[m], np.nan)
    w = np.where(np.isnan(w), np.nanmedian(w) if np.any(np.isfinite(w)) else 1.0, w)
    # start from a log-linear fit
    slope, icpt = np.polyfit(r[m] ** 2, np.log(y[m]), 1)
    p = lmfit.Parameters()
    p.add("A", value=math.exp(icpt), min=0)
    p.add("beta", value=max(-slope, 1e-6), min=0)
    res = lmfit.minimize(lambda q: (y[m] - q["A"] * np.exp(-q["beta"] * r[m] ** 2)) * w, p,
                         scale_covar=True)
    b = res.params["beta"]
    return res.params["A"].value, b.value, (b.stderr if b.stderr is not None else np.nan), res


def beta_profile(profile: EnsembleProfiles, r_max: float = 17.0):
    """beta(z~) from a Gaussian fit at each depth: (z~, beta, beta_err, warnings); depths with
    fewer than 3 usable radial points are left out."""
    betas, berrs, zs, warn = [], [], [], []
    for k, z in enumerate(profile.z_tilde):
        try:
            _, b, be, res = fit_gaussian(profile.r_tilde, profile.mean[:, k], profile.sem[:, k],
                                         r_max)
        except (ValueError, TypeError):
            continue
        betas.append(b)
        berrs.append(be)
        zs.append(z)
        warn += [f"z~ = {z:g}: {w}" for w in _bound_warnings(res)]
    return np.array(zs), np.array(betas), np.array(berrs), warn


@dataclass
class AttenuationFit:
    """Everything a fit produced: the law, the per-depth betas, warnings."""

    law: object
    profiles: dict
    beta_z: np.ndarray
    beta: np.ndarray
    beta_err: np.ndarray
    warnings: list
    speed_mps: float
    z_range: tuple
    r_max: float


def fit_attenuation(impacts: list[dict], diameter_m: float, projectile_diameter_m: float,
                    speed_mps: float = 40.0, z_range=(10.0, 20.0), r_max: float = 17.0,
                    meta: dict | None = None, z_offset: float = 0.0) -> AttenuationFit:
    """Fit alpha0, gamma1, beta0, gamma2 (with covariance) to an impact ensemble.

    ``z_offset`` [d]: the surface moved up by that much (a sensitivity check)."""
    from labkit.attenuation import AttenuationLaw

    prof = ensemble_profiles(impacts, diameter_m, projectile_diameter_m, z_offset=z_offset)
    if speed_mps not in prof:
        raise ValueError(f"no impact at {speed_mps} m/s; speeds: {sorted(prof)}")
    p = prof[speed_mps]
    warn = []
    a0, g1, cov_a, res_a, _ = fit_power_law(p.z_tilde, p.mean[0], p.sem[0], z_range)
    warn += _bound_warnings(res_a)
    zs, betas, berrs, bw = beta_profile(p, r_max)
    warn += bw
    b0, g2, cov_b, res_b, _ = fit_power_law(zs, betas, berrs, z_range)
    warn += _bound_warnings(res_b)
    cov = np.zeros((4, 4))
    cov[:2, :2] = cov_a
    cov[2:, 2:] = cov_b
    info = {"fit_ranges": {"z_tilde": list(z_range), "r_tilde_max": r_max},
            "fit_speed_mps": speed_mps, "speeds_mps": sorted(prof),
            "n_impacts": {f"{v:g}": q.n_impacts for v, q in prof.items()},
            "surface": "z = 0 where the packing fraction within the averaging cylinder falls to "
                       "half its bulk value (dem.geometry.bed_surface)",
            "observable": "downward peak of the particle-averaged vertical contact acceleration",
            "warnings": warn, **(meta or {})}
    law = AttenuationLaw(a0, g1, b0, g2, cov, source="dem fit (this project)", meta=info)
    return AttenuationFit(law, prof, zs, betas, berrs, warn, speed_mps, tuple(z_range), r_max)


# ---------------------------------------------------------------------------- validity
#: The fitted Gaussian at the deepest fitted depth may keep at most this fraction of its axis
#: value at the wall. The paper preset's four beds (R = 20 d, impacts within 1 d of the axis)
#: keep 12-15 % at z~ = 19; with beta = 0.0052 there, the beds of 8, 12, 16 d (k 4-10x too
#: large, reports/accuracy_cost, bed size) keep 78, 53, 31 %.
WALL_AMPLITUDE_MAX = 0.20
#: The paper's law holds below z~ = 10 only approximately (its fits use 10 < z~ < 20).
LAW_Z_MIN = 10.0
#: Fewest impacts per speed for a k whose impact-to-impact scatter is ~10 % or less
#: (reports/accuracy_cost, number of impacts: 43 % with 1, 13 % with 3, 7 % with 5).
MIN_IMPACTS = 5
#: Gap between the deepest fitted bin's centre and the floor, in diameters: the floor's
#: reflection shows in bins closer than that (docs/lammps_reference.md: 1.5-3.5 d).
FLOOR_GAP_MIN_D = 1.5


def validity_checks(fit: AttenuationFit, impacts: list[dict], scene_doc: dict) -> list[dict]:
    """What an attenuation fit can check about itself, each as {check, ok, message}.

    - ``wall``: the Gaussian width at the deepest fitted depth against the distance from the
      impact axis to the nearest side wall (:data:`WALL_AMPLITUDE_MAX`);
    - ``depth_range``: the fit range against the law's range of validity (z~ > 10) and the
      bed's thickness (the deepest bin at least :data:`FLOOR_GAP_MIN_D` above the floor);
    - ``bounds``: parameters at a bound of their fit;
    - ``impacts``: impacts at the fit speed (:data:`MIN_IMPACTS`).

    A failed check's message says, in words, what is biased and what to change.
    """
    d = float(scene_doc["particles"]["diameter_m"])
    out = []
    # -- the side wall
    walls = scene_doc.get("walls", [])
    radii = [w["radius_m"] for w in walls if w.get("type") == "cylinder"]
    boxes = [w for w in walls if w.get("type") == "box"]
    offsets = [float(np.hypot(*np.asarray(i["impact_xy_m"], float))) for i in impacts
               if "impact_xy_m" in i] or [0.0]
    if radii:
        wall_d = (min(radii) - max(offsets)) / d
    elif boxes:
        lo, hi = np.asarray(boxes[0]["lower_m"]), np.asarray(boxes[0]["upper_m"])
        wall_d = (min(hi[0] - lo[0], hi[1] - lo[1]) / 2 - max(offsets)) / d
    else:
        wall_d = math.inf
    z_deep = float(np.max(fit.beta_z[(fit.beta_z > fit.z_range[0]) & (fit.beta_z < fit.z_range[1])])) \
        if len(fit.beta_z) else float(fit.z_range[1])
    beta = float(fit.law.beta(z_deep))
    if np.isfinite(wall_d) and beta > 0:
        amp = math.exp(-beta * wall_d**2)
        sigma = 1.0 / math.sqrt(2.0 * beta)
        need = math.sqrt(math.log(1 / WALL_AMPLITUDE_MAX) / beta)
        ok = amp <= WALL_AMPLITUDE_MAX
        msg = (f"the profile at z~ = {z_deep:g} is {sigma:.1f} d wide (sigma of the fitted "
               f"Gaussian), the wall is {wall_d:.1f} d away, where it still has {amp:.0%} of its "
               "axis value")
        msg += (": the wall is far enough" if ok else
                f": beta and gamma2 are biased (beta too small, k too large); use a bed of "
                f"radius >= {need + max(offsets) / d:.0f} d")
        out.append({"check": "wall", "ok": ok, "message": msg, "amplitude_at_wall": amp,
                    "wall_distance_d": wall_d, "sigma_d": sigma, "z_tilde": z_deep})
    # -- the depth range
    surf = [float(i["surface_z_m"]) for i in impacts if "surface_z_m" in i]
    floor = [w["point_m"][2] for w in walls if w.get("type") == "plane"
             and abs(w.get("normal", [0, 0, 1])[2]) > 0.99] + \
        [b["lower_m"][2] for b in boxes]
    thick = (np.median(surf) - max(floor)) / d if surf and floor else math.nan
    zb = fit.beta_z
    used = zb[(zb > fit.z_range[0]) & (zb < fit.z_range[1])] if len(zb) else np.array([])
    deepest = float(used.max()) if len(used) else float(fit.z_range[1])
    probs = []
    if fit.z_range[1] <= LAW_Z_MIN:
        probs.append(f"the fit range {fit.z_range[0]:g} < z~ < {fit.z_range[1]:g} lies above "
                     f"z~ = {LAW_Z_MIN:g}, where the paper's law (fitted over 10 < z~ < 20) "
                     "begins: the exponents describe the near-surface region, and k for the "
                     "lab (Z~ = 70) extrapolates beta from there")
    elif fit.z_range[0] < LAW_Z_MIN:
        probs.append(f"the fit range starts at z~ = {fit.z_range[0]:g}, above z~ = "
                     f"{LAW_Z_MIN:g} where the paper's law begins")
    if np.isfinite(thick) and deepest > thick - FLOOR_GAP_MIN_D:
        probs.append(f"the deepest fitted bin (z~ = {deepest:g}) is {thick - deepest:.1f} d "
                     f"above the floor of a {thick:.1f} d thick bed: its peak carries the "
                     f"floor's reflection; use a bed >= {deepest + 3.5:.0f} d thick or a "
                     "shallower fit range")
    out.append({"check": "depth_range", "ok": not probs, "bed_thickness_d": thick,
                "message": "; ".join(probs) if probs else
                (f"fit range {fit.z_range[0]:g} < z~ < {fit.z_range[1]:g} inside the law's range "
                 f"and {thick - deepest:.1f} d above the floor of a {thick:.1f} d bed")})
    # -- parameters at bounds
    out.append({"check": "bounds", "ok": not fit.warnings,
                "message": "; ".join(fit.warnings) if fit.warnings else
                "no parameter at a bound of its fit"})
    # -- impacts
    n = fit.profiles[fit.speed_mps].n_impacts
    ok = n >= MIN_IMPACTS
    out.append({"check": "impacts", "ok": ok, "n_impacts": n,
                "message": f"{n} impact(s) at {fit.speed_mps:g} m/s" + (
                    "" if ok else f": k scatters by ~13 % with 3 impacts and ~43 % with 1 "
                    f"(reports/accuracy_cost); use >= {MIN_IMPACTS} for ~7 %")})
    return out


# ---------------------------------------------------------------------------- several beds
def combine_beds(laws, names=None):
    """One attenuation law from the fits of several independent beds.

    The parameters are the mean of the per-bed fits (equal weights: the beds are exchangeable
    realisations of one preparation). Their covariance has two parts:

    - ``fit``: C_fit = (1/N^2) sum_b C_b, what the mean's covariance would be if the beds did
      not differ (each fit's own error);
    - ``beds``: C_beds = S/N - C_fit, projected onto the positive semi-definite matrices, S the
      sample covariance of the per-bed parameters (ddof = 1): the extra scatter between beds
      that a single bed's fit error leaves out (a moment estimator, as DerSimonian & Laird's
      with equal weights).

    The law's covariance is C_fit + C_beds (at least S/N where the beds scatter more than their
    fits say); both parts are kept in ``meta['covariance_components']`` so that k's error budget
    can name the bed term. With N beds, S has N - 1 degrees of freedom: an interval from it is a
    t(N - 1) interval, wider than the normal one (the report says so).

    Parameters
    ----------
    laws : list of labkit.attenuation.AttenuationLaw
        One per bed (at least 2).
    names : list of str, optional
        The beds' names, kept in the law's provenance.
    """
    from labkit.attenuation import PARAM_NAMES, AttenuationLaw

    if len(laws) < 2:
        raise ValueError("combine_beds needs at least 2 beds")
    vals = np.array([law.values for law in laws], float)
    n = len(laws)
    mean = vals.mean(0)
    c_fit = sum(law.cov for law in laws) / n**2
    s = np.cov(vals, rowvar=False, ddof=1)
    w, v = np.linalg.eigh(s / n - c_fit)
    c_beds = (v * np.clip(w, 0.0, None)) @ v.T
    c_beds = 0.5 * (c_beds + c_beds.T)
    cov = c_fit + c_beds
    names = list(names or [f"bed_{k:02d}" for k in range(n)])
    meta = dict(laws[0].meta)
    meta.update({
        "n_beds": n, "combination": "mean of per-bed fits; covariance = fit errors + scatter "
        "between beds (dem.bed.fit.combine_beds)",
        "covariance_components": {"order": list(PARAM_NAMES), "fit": c_fit.tolist(),
                                  "beds": c_beds.tolist()},
        "per_bed": [{"bed": nm, **{p: {"value": float(law.values[i]),
                                       "stderr": float(np.sqrt(law.cov[i, i]))}
                                   for i, p in enumerate(PARAM_NAMES)},
                     "valid": law.meta.get("valid", True)}
                    for nm, law in zip(names, laws, strict=True)],
        "between_bed_sd": dict(zip(PARAM_NAMES, np.sqrt(np.diag(s)).tolist(), strict=True)),
        "valid": all(law.meta.get("valid", True) for law in laws),
        "validity": [{"bed": nm, **c} for nm, law in zip(names, laws, strict=True)
                     for c in law.meta.get("validity", [])],
    })
    n_imp = [law.meta.get("n_impacts", {}) for law in laws]
    meta["n_impacts"] = {k: sum(int(d.get(k, 0)) for d in n_imp) for k in n_imp[0]}
    return AttenuationLaw(*mean, cov=cov, source=f"dem fit (this project), {n} beds combined",
                          meta=meta)
