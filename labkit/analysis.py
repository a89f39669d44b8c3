"""Workflows: a campaign folder -> tables, theta_m, k from the attenuation law and from shots.

These are the functions the CLI calls and a notebook user calls; they hold no plotting.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from .attenuation import PAPER_ATTENUATION, AttenuationLaw
from .campaign import IngestResult, fit_mask, ingest_campaign
from .model import (
    PAPER_PLATEAU_W,
    Base,
    KEstimate,
    ShotFit,
    fit_k_from_shots,
    k_from_attenuation,
    theta_m_at,
    theta_m_plateau,
    theta_m_table,
)

__all__ = ["Analysis", "conditions_table", "analyse_campaign", "analyse_ingest"]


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


def analyse_ingest(ing: IngestResult, *, law: AttenuationLaw | None = None,
                   w_range: tuple = PAPER_PLATEAU_W, n_draws: int = 100_000,
                   seed: int = 0, theta_m_mode: str = "plateau") -> Analysis:
    """From an ingested campaign to theta_m, conditions and both estimates of k.

    Parameters
    ----------
    ing : IngestResult
        From :func:`labkit.campaign.ingest_campaign`.
    law : AttenuationLaw, optional
        Default: the paper's (beta0 = 0.33 +/- 0.05, gamma2 = 1.36 +/- 0.05).
    w_range : (float, float)
        Water contents of the plateau used for the alpha_peak-theta diagram and the fit.
    n_draws : int
        Monte Carlo draws for k.
    seed : int
        Monte Carlo seed.
    theta_m_mode : {'plateau', 'interpolated'}
        theta_m in the shot fit: the plateau mean (the paper), fitted as a nuisance parameter
        constrained by its standard error, or theta_m(W) interpolated (taken as exact).
    """
    law = law or PAPER_ATTENUATION
    setup = ing.campaign.setup
    tm_tbl = theta_m_table(ing.theta_m)
    notes = []
    plateau = theta_m_plateau(ing.theta_m, *w_range)
    base = Base.rectangle(setup.container_width_m, setup.container_length_m)
    kw = dict(thickness_m=setup.layer_thickness_m, grain_m=setup.grain_diameter_m, base=base,
              thickness_err_m=setup.layer_thickness_err_m,
              grain_err_m=setup.grain_diameter_err_m)
    k_lin = k_from_attenuation(law, method="linear", **kw)
    k_mc = k_from_attenuation(law, method="montecarlo", n_draws=n_draws, seed=seed, **kw)
    shots = ing.shots
    sel = shots[(shots["W"] >= w_range[0] - 1e-12) & (shots["W"] <= w_range[1] + 1e-12)]
    usable = sel[fit_mask(sel)]
    if len(usable) < len(sel):
        notes.append(f"{len(sel) - len(usable)} clipped shot(s) left out of the k fit "
                     "(their alpha_peak is a lower bound)")
    tm_err = None
    if theta_m_mode == "plateau":
        tm = plateau["mean_deg"]
        tm_err = plateau["sem_deg"]
    elif theta_m_mode == "interpolated":
        tm = theta_m_at(usable["W"].to_numpy(), tm_tbl)[0]
    else:
        raise ValueError("theta_m_mode: expected 'plateau' or 'interpolated'")
    fit = fit_k_from_shots(usable["alpha_peak_mps2"].to_numpy(), usable["theta_deg"].to_numpy(),
                           (usable["outcome"] == "collapse").to_numpy(), tm,
                           setup.gravity_mps2, theta_m_err_deg=tm_err)
    if (ing.theta_m["W"] == 0).any() or (shots["W"] == 0).any():
        notes.append("W = 0 (dry): a dry pile flows at its surface when tilted past its "
                     "angle of repose instead of slipping as a block, so the block model and "
                     "theta_m(0) describe a different failure there (paper, Sec. 3).")
    return Analysis(ing, tm_tbl, plateau, conditions_table(shots), law, base, k_lin, k_mc,
                    fit, tuple(w_range), usable, notes)


def analyse_campaign(root, *, law: AttenuationLaw | None = None, reduction: dict | None = None,
                     progress: bool = True, keep_examples: int = 4, **kw) -> Analysis:
    """:func:`ingest_campaign` then :func:`analyse_ingest`."""
    ing = ingest_campaign(root, reduction=reduction, progress=progress,
                          keep_examples=keep_examples)
    return analyse_ingest(ing, law=law, **kw)
