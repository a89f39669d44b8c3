"""Workflows: a campaign folder -> tables, theta_m, k from the attenuation law and from shots.

These are the functions the CLI calls and a notebook user calls; they hold no plotting.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .attenuation import PAPER_ATTENUATION, AttenuationLaw
from .campaign import IngestResult, fit_mask, has_flag, ingest_campaign, late_peak_lines
from .model import (
    AIC_INDISTINCT,
    PAPER_PLATEAU_W,
    Base,
    KEstimate,
    ShotFit,
    collapse_margin,
    fit_k_from_shots,
    k_from_attenuation,
    plateau_consistency,
    theta_m_at,
    theta_m_plateau,
    theta_m_table,
)

__all__ = ["Analysis", "conditions_table", "analyse_campaign", "analyse_ingest",
           "criteria_comparison", "json_safe", "AIC_INDISTINCT",
           "k_shots_text", "THETA_M_MODES"]

#: The rules for theta_m in the shot fit.
THETA_M_MODES = ("plateau", "interpolated", "shot")


def _g(x: float) -> str:
    """A number for reading: 4 significant digits, no exponent for everyday magnitudes."""
    if not np.isfinite(x):
        return "inf" if x > 0 else "-inf" if x < 0 else "n/a"
    return f"{x:.4g}" if 1e-3 <= abs(x) < 1e5 or x == 0 else f"{x:.3g}"


def _interval_words(fit: ShotFit) -> str:
    """The interval in words by its kind: two-sided, or a one-sided bound."""
    lvl = f"{fit.level:.0%}"
    if fit.bound == "upper":
        return (f"k < {_g(fit.k_high)} ({lvl}, one-sided: the shots allow k -> 0, the "
                "inclination alone)")
    if fit.bound == "lower":
        return f"k > {_g(fit.k_low)} ({lvl}, one-sided: the shots allow k up to the prior's top)"
    if fit.bound == "none":
        return "k not bounded by the shots"
    return f"{lvl} interval {_g(fit.k_low)} - {_g(fit.k_high)}"


def k_shots_text(fit: ShotFit) -> str:
    """k from the shots in words: a value with its interval where it was fitted, a bound
    where the shots only bound it (never a point value then); a one-sided interval said as
    one ("k < 0.012")."""
    lvl = f"{fit.level:.0%}"
    if fit.status == "too_few":
        return f"not estimated ({fit.message})"
    if fit.status == "one_class":
        lo, hi = fit.k95
        side = f"k < {_g(hi)}" if np.isfinite(hi) and lo == 0 else f"k > {_g(lo)}"
        return (f"{side} (95 %, one-sided): {fit.message.split(':')[0]}; a bound, not a fit "
                f"(n = {fit.n})")
    if fit.status == "separated":
        # the separating range holds at one theta_m; the interval integrates over its
        # uncertainty where theta_m is a nuisance parameter, so the two may not overlap
        over = " over theta_m's uncertainty too" if fit.interval_over_theta_m else ""
        iv = (f"{_g(fit.k_low)} < k < {_g(fit.k_high)} ({lvl}; 95 %: {_g(fit.k95[0])} - "
              f"{_g(fit.k95[1])}{over})" if fit.bound == "two-sided" else _interval_words(fit))
        return (f"{iv}, a bound: the {fit.n} outcomes are perfectly "
                f"separated (every k in {_g(fit.k_separating[0])} - "
                f"{_g(fit.k_separating[1])} classifies them all {separating_at(fit)}), so "
                "the scatter and k cannot be fitted")
    if fit.bound in ("upper", "lower", "none"):
        return (f"{_interval_words(fit)}; maximum likelihood {_g(fit.k)} (n = {fit.n}; "
                f"threshold scatter s = {_g(fit.s_mps2)} m/s2)")
    return (f"{_g(fit.k)}, {lvl} interval {_g(fit.k_low)} - {_g(fit.k_high)} "
            f"(maximum likelihood, n = {fit.n}; threshold scatter s = {_g(fit.s_mps2)} m/s2)")


def bound_text(r: dict, fmt=_g) -> str:
    """An interval row (k_interval's: ``bound``, ``k_low``, ``k_high``) in words, one-sided
    where it is ("k < 0.012"), each number through ``fmt``."""
    return (f"k < {fmt(r['k_high'])}" if r["bound"] == "upper" else
            f"k > {fmt(r['k_low'])}" if r["bound"] == "lower" else
            f"{fmt(r['k_low'])} - {fmt(r['k_high'])}")


def prior_text(fit: ShotFit, full: bool = True) -> str | None:
    """The prior on k and how far the interval moves under others, in words (None where
    nothing was integrated); ``full``: every alternative's interval too."""
    sens = fit.prior_sensitivity or {}
    alts = sens.get("alternatives") or []
    if not alts:
        return None
    worst = max(alts, key=lambda r: r["shift"] if np.isfinite(r["shift"]) else -1)

    return (f"Prior: {fit.prior} (k is the fraction of the sensor's acceleration the layer "
            "takes, at most 1; uniform so that k -> 0, the inclination alone, needs no cut-off), "
            "s uniform on (0, s_max]. Under other priors the interval moves by at most "
            f"{worst['shift']:.2f} of its width ({worst['prior']}: {bound_text(worst)})"
            + ("; " + "; ".join(f"{r['prior']}: {bound_text(r)}" for r in alts if r is not worst)
               if full else "") + ".")


def separating_at(fit: ShotFit, html: bool = False) -> str:
    """Where the separating range holds, in words: at the one theta_m of the fit, or at each
    shot's own theta_m (interpolated in W), whose mean the fit reports."""
    name = "&theta;<sub>m</sub>" if html else "theta_m"
    if fit.theta_m_per_shot:
        return (f"at each shot's own {name} (interpolated in W, or the run sheet's; their "
                f"mean {fit.theta_m_deg:.4g} deg)")
    return f"at {name} = {fit.theta_m_deg:.4g} deg"


def conditions_table(shots: pd.DataFrame) -> pd.DataFrame:
    """One row per condition (W, theta_deg): n_shots, n_collapse and its class.

    The class is ``crater`` or ``collapse`` when every shot agrees, ``coexistence`` when both
    outcomes occur (paper, Fig. 2a).
    """
    if len(shots) == 0:
        return pd.DataFrame(columns=["W", "theta_deg", "n_shots", "n_collapse", "class"])
    g = shots.assign(_c=(shots["outcome"] == "collapse").astype(int)).groupby(
        ["W", "theta_deg"])["_c"]
    out = pd.DataFrame({"n_shots": g.size(), "n_collapse": g.sum()}).reset_index()
    out["class"] = np.select([out["n_collapse"] == 0, out["n_collapse"] == out["n_shots"]],
                             ["crater", "collapse"], "coexistence")
    return out


@dataclass
class Analysis:
    """Everything the report shows."""

    ingest: IngestResult
    theta_m_tbl: pd.DataFrame
    plateau: dict
    conditions: pd.DataFrame
    law: AttenuationLaw
    base: Base
    k_linear: KEstimate
    k_mc: KEstimate
    shot_fit: ShotFit
    w_range: tuple
    fit_shots: pd.DataFrame
    notes: list = field(default_factory=list)
    theta_m_mode: str = "plateau"
    #: run_id -> why the block model cannot explain the shot (left out of the k fit)
    excluded: dict = field(default_factory=dict)
    #: the reduced shots less those the run sheet excludes: every diagram and fit uses these
    shots: pd.DataFrame | None = None
    #: run_id -> the run sheet's reason for excluding the shot
    sheet_excluded: dict = field(default_factory=dict)


def _in_range(df: pd.DataFrame, w_range) -> pd.Series:
    return (df["W"] >= w_range[0] - 1e-12) & (df["W"] <= w_range[1] + 1e-12)


def analyse_ingest(ing: IngestResult, *, law: AttenuationLaw | None = None,
                   w_range: tuple = PAPER_PLATEAU_W, n_draws: int = 100_000,
                   seed: int = 0, theta_m_mode: str = "plateau") -> Analysis:
    """From an ingested campaign to theta_m, conditions and both estimates of k.

    Every shot left out of a figure or a fit is counted in ``notes`` with the reason, and so
    is a plateau whose per-W theta_m means disagree (:func:`labkit.model.plateau_consistency`).

    Parameters
    ----------
    ing : IngestResult
        From :func:`labkit.campaign.ingest_campaign`.
    law : AttenuationLaw, optional
        Default: the paper's (beta0 = 0.33 +/- 0.05, gamma2 = 1.36 +/- 0.05).
    w_range : (float, float)
        Water contents of the plateau [-]: the shots of the alpha_peak-theta diagram and of the
        k fit, and the measurements averaged into the plateau theta_m.
    n_draws : int
        Monte Carlo draws for k.
    seed : int
        Monte Carlo seed.
    theta_m_mode : {'plateau', 'interpolated', 'shot'}
        theta_m in the shot fit: the plateau mean (the paper), fitted as a nuisance parameter
        constrained by its standard error, or theta_m(W) interpolated linearly between the
        measured W (taken as exact) for each shot's W, or each shot's own from runs.csv's
        ``theta_m_deg`` column (a layer measured per preparation, a simulated layer's slip
        angle; taken as exact; shots without one are left out of the fits and named).
    """
    if theta_m_mode not in THETA_M_MODES:
        raise ValueError(f"theta_m_mode: expected one of {THETA_M_MODES}, got {theta_m_mode!r}")
    w_range = (float(w_range[0]), float(w_range[1]))
    if not w_range[0] <= w_range[1]:
        raise ValueError(f"w_range: expected MIN <= MAX, got {w_range[0]:g},{w_range[1]:g}")
    law = law or PAPER_ATTENUATION
    setup = ing.campaign.setup
    tm_tbl = theta_m_table(ing.theta_m)
    notes = list(ing.notes)
    try:
        plateau = theta_m_plateau(ing.theta_m, *w_range)
    except ValueError:
        raise ValueError(f"no theta_m measurement with {w_range[0]:g} <= W <= {w_range[1]:g} "
                         f"(theta_m.csv has W = "
                         f"{', '.join(f'{w:g}' for w in sorted(set(ing.theta_m['W'])))}); choose "
                         "--w-range to cover the plateau") from None
    cons = plateau_consistency(ing.theta_m, *w_range)
    plateau["consistency"] = cons
    if not cons["consistent"]:
        notes.append(
            f"theta_m is not flat over {w_range[0]:g} <= W <= {w_range[1]:g}: the per-W means "
            f"give chi2 = {cons['chi2']:.1f} for {cons['dof']} degrees of freedom (p = "
            f"{cons['p']:.2g}); the mean at W = {cons['W_max_dev']:g} lies "
            f"{cons['max_dev_se']:.1f} standard errors from the common value. The plateau mean "
            f"{plateau['mean_deg']:.2f} deg is a poor description there: "
            + ("the shot fit uses theta_m(W) interpolated instead." if theta_m_mode == "interpolated"
               else "the shot fit uses each shot's own theta_m instead." if theta_m_mode == "shot"
               else "use --theta-m interpolate, or a narrower --w-range."))
    base = Base.rectangle(setup.container_width_m, setup.container_length_m)
    kw = dict(thickness_m=setup.layer_thickness_m, grain_m=setup.grain_diameter_m, base=base,
              thickness_err_m=setup.layer_thickness_err_m,
              grain_err_m=setup.grain_diameter_err_m)
    k_lin = k_from_attenuation(law, method="linear", **kw)
    k_mc = k_from_attenuation(law, method="montecarlo", n_draws=n_draws, seed=seed, **kw)
    # shots the run sheet excludes, with its reason: on the page, out of every fit and count
    by_sheet = (ing.shots["exclude"].fillna("").astype(str) != "") \
        if "exclude" in ing.shots else pd.Series(False, index=ing.shots.index)
    sheet_excluded = dict(zip(ing.shots.loc[by_sheet, "run_id"],
                              ing.shots.loc[by_sheet, "exclude"], strict=True))
    unread = ing.manifest[(ing.manifest["status"] == "excluded")
                          & ~ing.manifest["run_id"].isin(list(sheet_excluded))]
    if sheet_excluded or len(unread):
        said = [f"{rid} ({why})" for rid, why in sheet_excluded.items()]
        said += [f"{r.run_id} ({r.reason.split(' (its record')[0].removeprefix('excluded: ')})"
                 for r in unread.itertuples()]
        notes.append(f"{len(said)} shot(s) excluded by the run sheet's exclude column, left "
                     "out of every diagram count and fit: " + "; ".join(said) + ".")
    shots = ing.shots[~by_sheet.to_numpy()]
    inside = _in_range(shots, w_range)
    sel = shots[inside]
    n_out = int((~inside).sum())
    if n_out:
        ws = sorted(set(shots.loc[~inside, "W"]))
        notes.append(
            f"{n_out} of {len(shots)} shots (W = {', '.join(f'{w:g}' for w in ws)}) lie outside "
            f"the plateau range {w_range[0]:g} <= W <= {w_range[1]:g}: they are in the "
            "theta-W diagram but left out of the alpha_peak-theta diagram and the k fit "
            "(set --w-range to include them).")
    usable = sel[fit_mask(sel)]
    if theta_m_mode == "shot":  # each shot's own theta_m, from the run sheet
        own = pd.to_numeric(usable.get("theta_m_deg", pd.Series(np.nan, index=usable.index)),
                            errors="coerce")
        lack = usable.loc[~np.isfinite(own.to_numpy(float)), "run_id"].tolist()
        if lack:
            notes.append(f"{len(lack)} shot(s) without their own theta_m_deg in runs.csv, left "
                         "out of the k fit and the criteria (--theta-m shot reads each shot "
                         "against its own): " + ", ".join(map(str, lack[:20]))
                         + (" ..." if len(lack) > 20 else ""))
            usable = usable[np.isfinite(own.to_numpy(float))]
    # each fitted shot's theta_m: the plateau mean, theta_m(W) interpolated, or its own
    tm_shot = (plateau["mean_deg"] if theta_m_mode == "plateau" else
               usable["theta_m_deg"].to_numpy(float) if theta_m_mode == "shot" else
               theta_m_at(usable["W"].to_numpy(), tm_tbl)[0])
    excluded = unexplained_shots(usable, tm_shot, setup.gravity_mps2)
    if excluded:
        notes.append(
            f"{len(excluded)} shot(s) the block model cannot explain for any k <= 1, left out "
            "of the k fit (listed as such in manifest.csv): "
            + "; ".join(f"{rid} ({why})" for rid, why in excluded.items())
            + ". A mislabelled shot is the usual cause.")
        keep = ~usable["run_id"].isin(list(excluded)).to_numpy()
        usable = usable[keep]
        if theta_m_mode != "plateau":
            tm_shot = tm_shot[keep]
    n_clip = int(has_flag(sel, "clipped").sum()) if len(sel) else 0
    if n_clip:
        notes.append(f"{n_clip} clipped shot(s) left out of the k fit "
                     "(their alpha_peak is a lower bound); they are drawn in the diagram")
    notes += late_peak_lines(shots)
    tm_err = None
    if theta_m_mode == "plateau":
        tm = plateau["mean_deg"]
        tm_err = plateau["sem_deg"]
    elif theta_m_mode == "shot":
        tm = tm_shot
        notes.append("theta_m of each shot its own layer's, from runs.csv's theta_m_deg, taken "
                     "as exact in the k fit and the criteria")
    else:
        tm = tm_shot
        notes.append("theta_m of each shot interpolated linearly in W between the measured "
                     "means, taken as exact in the k fit (its standard error is not "
                     "propagated into k in this mode)")
        beyond = sorted({float(w) for w in usable["W"]
                         if not tm_tbl["W"].min() <= w <= tm_tbl["W"].max()})
        if beyond:
            notes.append(f"W = {', '.join(f'{w:g}' for w in beyond)} of the fitted shots lie "
                         f"beyond theta_m.csv's W ({tm_tbl['W'].min():g} to "
                         f"{tm_tbl['W'].max():g}): their theta_m is the nearest measured W's, "
                         "not a measurement")
    fit = fit_k_from_shots(usable["alpha_peak_mps2"].to_numpy(), usable["theta_deg"].to_numpy(),
                           (usable["outcome"] == "collapse").to_numpy(), tm,
                           setup.gravity_mps2, theta_m_err_deg=tm_err)
    notes.append(f"k from the shots uses {len(usable)} of the {len(shots)} shots.")
    if (said := thickness_note(usable, setup, law, base, kw)) is not None:
        notes.append(said)
    if (said := interval_note(fit)) is not None:
        notes.append(said)
    if fit.status == "fit" and "at a bound" in fit.message:
        notes.append(f"The k fit ended at a bound of its search ({fit.message.split('; ')[-1]}"
                     f"; k = {_g(fit.k)}, scatter s = {_g(fit.s_mps2)} m/s2): these shots do "
                     "not determine the maximum-likelihood value; quote the interval.")
    ext = law.extrapolation_note(k_lin.z_tilde)
    if ext:
        notes.append(ext + ".")
    if (ing.theta_m["W"] == 0).any() or (shots["W"] == 0).any():
        notes.append("W = 0 (dry): a dry pile flows at its surface when tilted past its "
                     "angle of repose instead of slipping as a block, so the block model and "
                     "theta_m(0) describe a different failure there (paper, Sec. 3).")
    return Analysis(ing, tm_tbl, plateau, conditions_table(shots), law, base, k_lin, k_mc,
                    fit, tuple(w_range), usable, notes, theta_m_mode, excluded, shots,
                    sheet_excluded)


def json_safe(x):
    """NaN and infinities as null (JSON has neither), recursively through dicts and lists."""
    if isinstance(x, dict):
        return {k: json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, float) and not np.isfinite(x):
        return None
    return x


def criteria_shots(an: Analysis) -> tuple[pd.DataFrame, object, float | None]:
    """The shots the criteria are fitted to (the k fit's, less any whose record the ingest
    could not tabulate), each one's theta_m [deg] by the analysis' rule (the plateau mean, or
    interpolated in W) and theta_m's standard error [deg] (plateau only, else None)."""
    shots = an.fit_shots
    use = shots[shots["run_id"].isin(list(an.ingest.pulses)).to_numpy()]
    if an.theta_m_mode == "plateau":
        return use, an.plateau["mean_deg"], an.plateau["sem_deg"]
    if an.theta_m_mode == "shot":
        return use, use["theta_m_deg"].to_numpy(float), None
    return use, theta_m_at(use["W"].to_numpy(), an.theta_m_tbl)[0], None


def criteria_comparison(an: Analysis, level: float | None = None) -> dict:
    """Fit every collapse criterion (:mod:`labkit.model.criteria`) to the shots of the k fit
    (the same shots, theta_m and rule as :attr:`Analysis.shot_fit`) and compare them.

    Returns :func:`labkit.model.compare_criteria`'s dict, with ``n_without_record`` (fitted
    shots whose record could not be read for the criteria: none in a normal ingest) and the
    theta_m rule.
    """
    from .model import ONE_SIGMA, compare_criteria

    use, tm, tm_err = criteria_shots(an)
    out = compare_criteria([an.ingest.pulses[r] for r in use["run_id"]],
                           use["theta_deg"].to_numpy(),
                           (use["outcome"] == "collapse").to_numpy(), tm,
                           an.ingest.campaign.setup.gravity_mps2, theta_m_err_deg=tm_err,
                           run_ids=list(use["run_id"]), level=level or ONE_SIGMA)
    out["n_without_record"] = int(len(an.fit_shots) - len(use))
    out["theta_m_mode"] = an.theta_m_mode
    return out


def criteria_design(an: Analysis, cmp: dict, n: int, seed: int = 0) -> dict:
    """The next ``n`` shots that best tell the criteria apart
    (:func:`labkit.model.design.suggest_shots` on the shots ``cmp`` was fitted to, seeded):
    each a repeat of a recorded shot (its water content ``W`` and projectile) at a new
    inclination; with the seed."""
    from .model.design import suggest_shots

    use, tm, _ = criteria_shots(an)
    feats = [an.ingest.pulses[r] for r in use["run_id"]]
    out = suggest_shots(cmp, feats, tm, n, np.random.default_rng(seed),
                        run_ids=list(use["run_id"]), g=an.ingest.campaign.setup.gravity_mps2)
    w = use["W"].to_numpy(float)
    for r in out["shots"]:
        r["W"] = float(w[r["index"]])
    out["seed"] = seed
    return out


def interval_note(fit) -> str | None:
    """What to say when a fitted k lies outside its own interval (None when it does not)."""
    if not fit.ml_outside_interval:
        return None
    return (f"The maximum-likelihood k = {fit.k:.4g} (with the scatter s = {fit.s_mps2:.3g} "
            f"m/s2) lies outside its own {fit.level:.0%} interval {fit.k_low:.4g} - "
            f"{fit.k_high:.4g} (the likelihood integrated over s): the two readings of one "
            "likelihood disagree, which they do when the block model's threshold describes "
            f"the shots poorly ({fit.misclassification_rate:.0%} of them misclassified at the "
            "maximum); quote k from these shots with that caveat.")


def unexplained_shots(shots: pd.DataFrame, theta_m_deg, g: float) -> dict:
    """The shots the block model cannot explain for any k in (0, 1] (paper, block model:
    collapse when k alpha_peak > a_c = g (cos theta - sin theta / tan theta_m)), each with the
    reason in words: a crater at or above theta_m (a_c <= 0: the layer slips at any alpha),
    a collapse whose alpha_peak is at most a_c (no k <= 1 lifts it over the boundary, e.g. a
    collapse at theta = 0 below g). ``theta_m_deg``: each shot's theta_m [deg]."""
    out = {}
    if not len(shots):
        return out
    th = shots["theta_deg"].to_numpy(float)
    tm = np.broadcast_to(np.asarray(theta_m_deg, dtype=float), th.shape)
    a = shots["alpha_peak_mps2"].to_numpy(float)
    col = (shots["outcome"] == "collapse").to_numpy()
    with np.errstate(invalid="ignore"):
        margin = collapse_margin(th, tm, g)
    for rid, t, m, ac, alpha, c in zip(shots["run_id"], th, tm, margin, a, col, strict=True):
        if not c and t >= m:
            out[rid] = (f"a crater at {t:g} deg, at or above theta_m = {m:.4g} deg, where the "
                        "model has the layer slip at any alpha_peak")
        elif c and alpha <= ac:
            out[rid] = (f"a collapse at {t:g} deg with alpha_peak {alpha:.4g} m/s2, at most "
                        f"the critical acceleration a_c = {ac:.4g} m/s2 there: no k <= 1 makes "
                        "it one")
    return out


#: Per-shot thicknesses (runs.csv thickness_mm) that differ from campaign.toml's by more than
#: this fraction are said, with the k from the law they would give [-].
THICKNESS_NOTE_FRACTION = 0.005


def thickness_note(usable, setup, law, base, kw) -> str | None:
    """A note when the fitted shots' own thicknesses (runs.csv ``thickness_mm``) differ from
    the campaign's ``layer_thickness_mm``, which k from the law uses: their range and the k
    from the law at its ends (None when they agree within :data:`THICKNESS_NOTE_FRACTION`)."""
    if not len(usable) or "thickness_mm" not in usable:
        return None
    th = pd.to_numeric(usable["thickness_mm"], errors="coerce").dropna().to_numpy() * 1e-3
    z = setup.layer_thickness_m
    if not len(th) or np.max(np.abs(th / z - 1)) <= THICKNESS_NOTE_FRACTION:
        return None
    lo, hi = float(th.min()), float(th.max())
    k_lo = k_from_attenuation(law, method="linear", **{**kw, "thickness_m": lo}).k
    k_hi = k_from_attenuation(law, method="linear", **{**kw, "thickness_m": hi}).k
    return (f"k from the law uses campaign.toml's layer_thickness_mm = {z * 1e3:.4g} mm; the "
            f"fitted shots' own thickness_mm (runs.csv) runs from {lo * 1e3:.4g} to "
            f"{hi * 1e3:.4g} mm, where the law gives k = {k_lo:.4g} to {k_hi:.4g}.")


def analyse_campaign(root, *, law: AttenuationLaw | None = None, reduction: dict | None = None,
                     progress: bool = True, keep_examples: int = 4, data_roots=(),
                     **kw) -> Analysis:
    """:func:`ingest_campaign` then :func:`analyse_ingest`."""
    ing = ingest_campaign(root, reduction=reduction, progress=progress,
                          keep_examples=keep_examples, data_roots=data_roots)
    return analyse_ingest(ing, law=law, **kw)
