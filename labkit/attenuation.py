"""The attenuation law of peak acceleration in a granular layer, with its covariance.

This is the one type that ``labkit`` and ``dem`` share: the DEM fits write it as
``attenuation.json`` and labkit reads it to compute k. The law (paper, Eqs. alpha_peak(Z),
beta(Z) and alpha_peak(Z,r)), in dimensionless form r~ = r / d_g, z~ = z / d_g,
alpha~ = alpha_peak / (V / T), T = sqrt(D / g):

.. math::

    \\tilde\\alpha(\\tilde r, \\tilde z) = \\alpha_0 \\tilde z^{-\\gamma_1}
        \\exp\\left[-\\beta_0 \\tilde z^{-\\gamma_2} \\tilde r^2\\right] \\quad (\\tilde z > 10)

``attenuation.json`` (format ``labkit-attenuation``, version 1)::

    {"format": "labkit-attenuation", "version": 1,
     "parameters": {"alpha0": {"value": .., "stderr": ..}, "gamma1": {..}, "beta0": {..},
                    "gamma2": {..}},
     "covariance": {"order": ["alpha0", "gamma1", "beta0", "gamma2"], "matrix": [[..] x4]},
     "source": "...", "fit_ranges": {...}, "speeds_mps": [...], "n_impacts": ..,
     "scene_hash": "...", "versions": {...}}

Only ``parameters`` and ``covariance`` are required; the rest is provenance, kept as ``meta``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import atomic_write_text
from .errors import InputError

__all__ = ["AttenuationLaw", "PAPER_ATTENUATION", "PARAM_NAMES", "FORMAT", "FORMAT_VERSION"]

PARAM_NAMES = ("alpha0", "gamma1", "beta0", "gamma2")
FORMAT = "labkit-attenuation"
FORMAT_VERSION = 1


@dataclass(frozen=True)
class AttenuationLaw:
    """alpha~(r~, z~) = alpha0 z~^-gamma1 exp(-beta0 z~^-gamma2 r~^2), with covariance.

    Attributes
    ----------
    alpha0 : float
        Amplitude at z~ = 1 [-].
    gamma1 : float
        Exponent of the decay along the axis [-].
    beta0 : float
        Radial Gaussian coefficient at z~ = 1 [-].
    gamma2 : float
        Exponent of beta's decay with depth [-].
    cov : ndarray, shape (4, 4)
        Covariance of (alpha0, gamma1, beta0, gamma2).
    source : str
        Where the numbers come from.
    meta : dict
        Provenance read from / written to attenuation.json.
    """

    alpha0: float
    gamma1: float
    beta0: float
    gamma2: float
    cov: np.ndarray = field(default_factory=lambda: np.zeros((4, 4)))
    source: str = ""
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        cov = np.asarray(self.cov, dtype=float)
        if cov.shape != (4, 4):
            raise ValueError(f"cov: expected shape (4, 4), got {cov.shape}")
        if not np.allclose(cov, cov.T, rtol=1e-10, atol=1e-300):
            raise ValueError("cov: expected a symmetric matrix")
        if np.any(np.diag(cov) < 0):
            raise ValueError("cov: negative variance")
        object.__setattr__(self, "cov", cov)

    @property
    def values(self) -> np.ndarray:
        return np.array([self.alpha0, self.gamma1, self.beta0, self.gamma2])

    @property
    def stderr(self) -> dict:
        return dict(zip(PARAM_NAMES, np.sqrt(np.diag(self.cov)), strict=True))

    @classmethod
    def from_errors(cls, beta0: float, beta0_err: float, gamma2: float, gamma2_err: float,
                    alpha0: float = np.nan, alpha0_err: float = 0.0, gamma1: float = np.nan,
                    gamma1_err: float = 0.0, source: str = "command line",
                    meta: dict | None = None) -> AttenuationLaw:
        """A law with independent 1-sigma errors (no correlations)."""
        for name, v in (("beta0_err", beta0_err), ("gamma2_err", gamma2_err),
                        ("alpha0_err", alpha0_err), ("gamma1_err", gamma1_err)):
            if not v >= 0:
                raise ValueError(f"{name}: expected >= 0, got {v}")
        cov = np.diag(np.array([alpha0_err, gamma1_err, beta0_err, gamma2_err]) ** 2)
        return cls(alpha0, gamma1, beta0, gamma2, cov, source, dict(meta or {}))

    def z_fit_range(self) -> tuple[float, float] | None:
        """The depths z~ = z / d_g the law was fitted over, when its provenance says."""
        zr = (self.meta.get("fit_ranges") or {}).get("z_tilde")
        return (float(zr[0]), float(zr[1])) if zr else None

    def extrapolation_note(self, z_tilde: float) -> str | None:
        """A sentence when ``z_tilde`` lies outside the depths the law was fitted over."""
        zr = self.z_fit_range()
        if zr is None or zr[0] <= z_tilde <= zr[1]:
            return None
        paper = ("as the paper does for its lab layer" if abs(z_tilde - 70.0) < 1.0 else
                 "the paper applies it at its lab layer's Z/d_g = 70, beyond that range too")
        return (f"k from the attenuation law extrapolates it: the law was fitted over "
                f"{zr[0]:g} < z~ < {zr[1]:g} and this layer has Z/d_g = {z_tilde:.3g} ({paper})")

    def beta(self, z_tilde):
        """beta(z~) = beta0 z~^-gamma2 [-] (paper, Eq. beta(Z))."""
        return self.beta0 * np.asarray(z_tilde, dtype=float) ** (-self.gamma2)

    def alpha_tilde(self, r_tilde, z_tilde):
        """alpha~(r~, z~) [-] (paper, Eq. alpha_peak(Z,r))."""
        z = np.asarray(z_tilde, dtype=float)
        r = np.asarray(r_tilde, dtype=float)
        return self.alpha0 * z ** (-self.gamma1) * np.exp(-self.beta(z) * r**2)

    def beta_gamma_cov(self) -> np.ndarray:
        """Covariance of (beta0, gamma2), the only parameters k depends on."""
        return self.cov[2:, 2:]

    # ---- file form -------------------------------------------------------------------
    def to_dict(self) -> dict:
        err = self.stderr
        return {
            "format": FORMAT, "version": FORMAT_VERSION,
            "parameters": {n: {"value": _num(v), "stderr": _num(err[n])}
                           for n, v in zip(PARAM_NAMES, self.values, strict=True)},
            "covariance": {"order": list(PARAM_NAMES),
                           "matrix": [[_num(x) for x in row] for row in self.cov]},
            "source": self.source, **self.meta,
        }

    def write_json(self, path) -> Path:
        """Write attenuation.json atomically."""
        path = Path(path)
        atomic_write_text(path, json.dumps(self.to_dict(), indent=2, allow_nan=False) + "\n")
        return path

    @classmethod
    def from_dict(cls, doc: dict, path="attenuation.json") -> AttenuationLaw:
        if not isinstance(doc, dict):
            raise InputError(path, "expected a JSON object")
        if doc.get("format") != FORMAT:
            raise InputError(path, f"expected format {FORMAT!r}, found {doc.get('format')!r}",
                             field="format")
        if doc.get("version") != FORMAT_VERSION:
            raise InputError(path, f"expected version {FORMAT_VERSION}, found "
                             f"{doc.get('version')!r}", field="version")
        params = doc.get("parameters")
        if not isinstance(params, dict):
            raise InputError(path, "missing object", field="parameters")
        vals = []
        for n in PARAM_NAMES:
            p = params.get(n)
            if not isinstance(p, dict) or "value" not in p:
                raise InputError(path, "expected {\"value\": number, \"stderr\": number}",
                                 field=f"parameters.{n}")
            v = p["value"]
            vals.append(np.nan if v is None else float(v))
        covd = doc.get("covariance")
        if covd is None:
            errs = [float(params[n].get("stderr") or 0.0) for n in PARAM_NAMES]
            cov = np.diag(np.square(errs))
        else:
            order = covd.get("order", list(PARAM_NAMES))
            if sorted(order) != sorted(PARAM_NAMES):
                raise InputError(path, f"expected the order {list(PARAM_NAMES)}",
                                 field="covariance.order")
            m = np.array(covd.get("matrix"), dtype=float)
            if m.shape != (4, 4):
                raise InputError(path, f"expected a 4 x 4 matrix, found shape {m.shape}",
                                 field="covariance.matrix")
            idx = [order.index(n) for n in PARAM_NAMES]
            cov = m[np.ix_(idx, idx)]
        meta = {k: v for k, v in doc.items()
                if k not in ("format", "version", "parameters", "covariance", "source")}
        try:
            return cls(*vals, cov=cov, source=doc.get("source", str(path)), meta=meta)
        except ValueError as exc:
            raise InputError(path, str(exc), field="covariance") from None

    @classmethod
    def read_json(cls, path) -> AttenuationLaw:
        path = Path(path)
        try:
            doc = json.loads(path.read_text("utf-8"))
        except FileNotFoundError:
            raise InputError(path, "file not found") from None
        except json.JSONDecodeError as exc:
            raise InputError(path, f"not valid JSON: {exc.msg}", row=exc.lineno) from None
        return cls.from_dict(doc, path)


def _num(x):
    x = float(x)
    return None if not np.isfinite(x) else x


#: The paper's fit (Sec. 4.2): alpha0 = 4.2e2 +/- 2.3e2, gamma1 = 2.73 +/- 0.20,
#: beta0 = 0.33 +/- 0.05, gamma2 = 1.36 +/- 0.05; the paper gives no correlations.
PAPER_ATTENUATION = AttenuationLaw.from_errors(
    beta0=0.33, beta0_err=0.05, gamma2=1.36, gamma2_err=0.05, alpha0=4.2e2, alpha0_err=2.3e2,
    gamma1=2.73, gamma1_err=0.20, source="Takizawa et al., DEM fit (V = 40 m/s, 10 < z~ < 20)",
    meta={"fit_ranges": {"z_tilde": [10.0, 20.0]}})
