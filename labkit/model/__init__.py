"""The collapse model: theta_m(W), the block model, k from the attenuation law, k from shots, each
question in its own module (issue 24): :mod:`.block`, :mod:`.theta_m`, :mod:`.k_law`,
:mod:`.k_shots`, and which part of the pulse collapses the layer: :mod:`.criteria`, with
where to shoot next to tell its criteria apart: :mod:`.design`.
Every public name is importable from ``labkit.model`` as before.

Equations cite the paper (Takizawa et al., Sec. 4):

- collapse condition (Eq. collapse_condition): g sin(theta) > mu (g cos(theta) - alpha_eff),
  mu = tan(theta_m) (Eq. Coulomb's_friction_law), alpha_eff = k alpha_peak (Eq. definition_of_k);
- boundary (Eq. boundary): alpha_peak = (g / k) (cos theta - sin theta / tan theta_m)
  = (g / k) sin(theta_m - theta) / sin(theta_m);
- k = <alpha~(r~, Z~)> / alpha~(0, Z~), the mean of exp(-beta r~^2) over the base, beta =
  beta0 Z~^-gamma2 (Eqs. beta(Z), alpha_peak(Z,r)).
"""

from .block import collapse_boundary, collapse_margin, predicts_collapse
from .criteria import (
    AIC_INDISTINCT,
    CRITERIA,
    TIME_COURSE,
    CriterionFit,
    PulseFeatures,
    arias_intensity,
    compare_criteria,
    fit_criterion,
    impulse_above,
    newmark_displacement,
    peak_or_time_course,
    pulse_features,
    shot_slides,
)
from .design import collapse_probabilities, discrimination_scores, suggest_shots
from .k_law import (
    ONE_SIGMA,
    Base,
    KEstimate,
    gaussian_base_mean,
    k_from_attenuation,
    k_from_beta,
)
from .k_shots import SHOT_GRID, ShotFit, fit_k_from_shots, shot_likelihood_k
from .theta_m import (
    PAPER_PLATEAU_W,
    PLATEAU_P_WARN,
    plateau_consistency,
    theta_m_at,
    theta_m_plateau,
    theta_m_table,
)

__all__ = [
    "collapse_boundary", "predicts_collapse", "collapse_margin",
    "theta_m_table", "theta_m_at", "theta_m_plateau", "PAPER_PLATEAU_W",
    "Base", "gaussian_base_mean", "k_from_beta", "KEstimate", "k_from_attenuation",
    "ShotFit", "fit_k_from_shots", "shot_likelihood_k", "plateau_consistency",
    "ONE_SIGMA", "PLATEAU_P_WARN", "SHOT_GRID",
    "CRITERIA", "CriterionFit", "PulseFeatures", "arias_intensity", "compare_criteria",
    "fit_criterion", "impulse_above", "newmark_displacement", "pulse_features",
    "shot_slides", "AIC_INDISTINCT", "peak_or_time_course", "TIME_COURSE",
    "suggest_shots", "discrimination_scores", "collapse_probabilities",
]
