"""Synthetic campaigns whose truth is known: the generator behind the tests and the demo.

A campaign is drawn in two layers: tables (conditions, alpha_peak, outcomes from the block
model with a scattered threshold, theta_m measurements) by :func:`draw_shots` and
:func:`draw_theta_m`, then waveforms and files by :func:`write_campaign`. Everything is
deterministic for a given seed.

Truth model
-----------
- theta_m(W) = theta_dry + (theta_plateau - theta_dry) min(1, W / W_knee)^(1/2): rises with W,
  then a plateau (the paper: 68.4 deg for W >= 0.0069, ~25 deg dry).
- alpha_peak ~ Gamma with the given mean and standard deviation (paper: 8.2, 3.0 m/s2).
- collapse when k alpha_peak > g (cos theta - sin theta / tan theta_m(W)) + eps,
  eps ~ N(0, s^2): s is the shot-to-shot scatter of the threshold [m/s2] (``criterion =
  'peak'``, the paper's); or (``criterion = 'newmark'``) when the sliding block driven by the
  shot's noise-free record, k a(t) against the level a_c + eps with mu = tan theta_m(W),
  slides farther than ``critical_displacement_m`` (:func:`labkit.model.newmark_displacement`).
- pulse duration tau: one for every shot (``pulse_s``), or drawn log-uniformly in
  ``pulse_s_range`` per shot. In the lab it is set by how long the projectile stays in
  contact with the layer's top and by the layer's own response (Hertz: t_c ~
  (m^2 / (R E*^2 v))^(1/5) for a sphere of mass m, radius R, speed v on a medium of effective
  modulus E*; a soft granular bed lengthens it to ~0.1-1 ms, the paper's records).
- waveform: white noise, optional drift and mains hum, then at the onset t0 an impulse
  -A sin(pi (t - t0) / tau) for tau, followed by a ringdown A r sin(2 pi f (t - t0 - tau))
  exp(-(t - t0 - tau) / t_d) with f = 1 / (2 r tau) (continuous slope), r < 1; so the true
  alpha_peak is A exactly, at t0 + tau / 2.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np
import pandas as pd
from obspy import Trace, UTCDateTime

from . import __version__
from .atomic import atomic_path, atomic_write_text
from .constants import STANDARD_GRAVITY_MPS2
from .model import collapse_margin, newmark_displacement

#: What may decide a synthetic shot's outcome.
CRITERIA = ("peak", "newmark")

__all__ = ["SynthConfig", "theta_m_truth", "draw_theta_m", "draw_shots", "synth_waveform",
           "clean_pulse",
           "write_campaign", "FORMATS"]

#: Waveform formats written by the generator, in rotation.
FORMATS = ("canonical", "picoscope", "daq_tab", "mseed")


@dataclass(frozen=True)
class SynthConfig:
    """What a synthetic campaign looks like. Units in the names; defaults from the paper."""

    k: float = 0.034
    theta_m_plateau_deg: float = 68.4
    theta_m_dry_deg: float = 25.0
    w_knee: float = 0.0069
    theta_m_scatter_deg: float = 0.8
    n_theta_m: int = 5
    W_grid: tuple = (0.0, 0.0025, 0.0037, 0.0049, 0.0069, 0.010, 0.020)
    theta_grid_deg: tuple = (0.0, 20.0, 40.0, 55.0, 60.0)
    theta_offsets_deg: tuple = (5.0, 3.5, 2.5, 2.0, 1.5, 1.0, 0.5)
    shots_min: int = 1
    shots_max: int = 3
    alpha_mean_mps2: float = 8.2
    alpha_sd_mps2: float = 3.0
    threshold_scatter_mps2: float = 0.05
    gravity_mps2: float = STANDARD_GRAVITY_MPS2
    # waveforms
    sampling_rate_hz: float = 5e4
    duration_s: float = 0.1
    onset_min_s: float = 5e-3
    onset_max_s: float = 10e-3
    pulse_s: float = 1e-3
    pulse_s_range: tuple = ()  # (min, max) [s]: each shot's tau log-uniform in it
    criterion: str = "peak"  # what decides the outcome: 'peak' or 'newmark'
    critical_displacement_m: float = 0.0  # D_c of the 'newmark' criterion [m]
    ringdown_ratio: float = 0.5
    ringdown_decay_s: float = 4e-3
    noise_mps2: float = 6e-3
    drift_mps3: float = 0.0
    hum_mps2: float = 0.0
    hum_hz: float = 50.0
    clip_fraction: float = 0.0
    clip_ratio: float = 0.8
    formats: tuple = FORMATS
    sensitivity_mV_per_mps2: float = 10.0

    def __post_init__(self):
        if not self.k > 0:
            raise ValueError("k: expected > 0")
        if not 1 <= self.shots_min <= self.shots_max:
            raise ValueError("shots per condition: expected 1 <= shots_min <= shots_max")
        if not 0 < self.theta_m_dry_deg <= self.theta_m_plateau_deg < 90:
            raise ValueError("theta_m: expected 0 < dry <= plateau < 90 deg")
        bad = set(self.formats) - set(FORMATS)
        if bad:
            raise ValueError(f"formats: unknown {sorted(bad)}; expected some of {FORMATS}")
        if not 0 <= self.clip_fraction <= 1:
            raise ValueError("clip_fraction: expected in [0, 1]")
        if self.criterion not in CRITERIA:
            raise ValueError(f"criterion: expected one of {CRITERIA}, got {self.criterion!r}")
        if self.criterion == "newmark" and not self.critical_displacement_m > 0:
            raise ValueError("critical_displacement_m: expected > 0 with criterion 'newmark'")
        if self.pulse_s_range and not (len(self.pulse_s_range) == 2
                                       and 0 < self.pulse_s_range[0] <= self.pulse_s_range[1]):
            raise ValueError("pulse_s_range: expected (min, max) with 0 < min <= max [s]")
        if self.onset_max_s + self.longest_pulse_s >= self.duration_s:
            raise ValueError("duration_s: the record must hold the onset and the pulse")

    def replace(self, **kw) -> SynthConfig:
        return replace(self, **kw)

    @property
    def longest_pulse_s(self) -> float:
        return float(self.pulse_s_range[1]) if self.pulse_s_range else self.pulse_s


def theta_m_truth(W, cfg: SynthConfig = SynthConfig()):
    """True theta_m(W) [deg] of the synthetic layer (see the module docstring)."""
    W = np.asarray(W, dtype=float)
    frac = np.sqrt(np.clip(W / cfg.w_knee, 0.0, 1.0))
    return cfg.theta_m_dry_deg + (cfg.theta_m_plateau_deg - cfg.theta_m_dry_deg) * frac


def draw_theta_m(cfg: SynthConfig, rng: np.random.Generator) -> pd.DataFrame:
    """n_theta_m measurements of theta_m at each W of the grid, with Gaussian scatter."""
    rows = []
    for W in cfg.W_grid:
        mu = float(theta_m_truth(W, cfg))
        for x in rng.normal(mu, cfg.theta_m_scatter_deg, cfg.n_theta_m):
            rows.append({"W": W, "theta_m_deg": round(float(np.clip(x, 0.1, 89.9)), 2)})
    return pd.DataFrame(rows)


def _gamma_draw(rng, mean, sd, n):
    shape = (mean / sd) ** 2
    return rng.gamma(shape, sd**2 / mean, n)


def draw_shots(cfg: SynthConfig, rng: np.random.Generator) -> pd.DataFrame:
    """Conditions, true alpha_peak and outcomes of every shot.

    theta values per W: the absolute grid below theta_m(W), plus ``theta_offsets_deg`` below
    theta_m(W) (rounded to 0.1 deg as a jack is read); each condition gets
    shots_min..shots_max shots.
    """
    rows = []
    i = 0
    fs = cfg.sampling_rate_hz
    for W in cfg.W_grid:
        tm = float(theta_m_truth(W, cfg))
        thetas = {round(t, 1) for t in cfg.theta_grid_deg if t < tm - 0.2}
        thetas |= {round(tm - off, 1) for off in cfg.theta_offsets_deg if tm - off >= 0}
        for theta in sorted(thetas):
            n = int(rng.integers(cfg.shots_min, cfg.shots_max + 1))
            alpha = _gamma_draw(rng, cfg.alpha_mean_mps2, cfg.alpha_sd_mps2, n)
            eps = rng.normal(0.0, cfg.threshold_scatter_mps2, n) \
                if cfg.threshold_scatter_mps2 > 0 else np.zeros(n)
            if cfg.pulse_s_range:
                tau = np.exp(rng.uniform(*np.log(cfg.pulse_s_range), n))
            else:
                tau = np.full(n, cfg.pulse_s)
            margin = float(collapse_margin(theta, tm, cfg.gravity_mps2))
            for a, e, ta in zip(alpha, eps, tau, strict=True):
                i += 1
                row = {"run_id": f"S{i:04d}", "W": W, "theta_deg": theta,
                       "theta_m_true_deg": tm, "alpha_peak_true_mps2": float(a),
                       "pulse_s": float(ta)}
                if cfg.criterion == "newmark":
                    pulse = clean_pulse(float(a), float(ta), cfg)
                    d = newmark_displacement(cfg.k * pulse, 1.0 / fs, margin + e,
                                             math.tan(math.radians(tm)))[0]
                    row["newmark_true_m"] = d
                    collapsed = d > cfg.critical_displacement_m
                else:
                    collapsed = cfg.k * a > margin + e
                row["outcome"] = "collapse" if collapsed else "crater"
                rows.append(row)
    return pd.DataFrame(rows)


def _pulse_shape(s, A, tau, cfg):
    """The impact's pulse and ringdown at times s [s] after the onset (0 before it) [m/s2]."""
    r = cfg.ringdown_ratio
    x = np.zeros_like(s)
    pulse = (s >= 0) & (s < tau)
    x[pulse] = -A * np.sin(np.pi * s[pulse] / tau)
    after = s >= tau
    f = 1.0 / (2.0 * r * tau)
    sa = s[after] - tau
    x[after] = A * r * np.sin(2 * np.pi * f * sa) * np.exp(-sa / cfg.ringdown_decay_s)
    return x


def clean_pulse(alpha_peak_mps2: float, pulse_s: float, cfg: SynthConfig) -> np.ndarray:
    """The noise-free record from the onset to the record's end, the impact's side (down)
    positive [m/s2], sampled at the campaign's rate: what the criteria read of a shot."""
    n = int(round((cfg.duration_s - cfg.onset_min_s) * cfg.sampling_rate_hz))
    s = np.arange(n) / cfg.sampling_rate_hz
    return -_pulse_shape(s, alpha_peak_mps2, pulse_s, cfg)


def synth_waveform(alpha_peak_mps2: float, onset_s: float, cfg: SynthConfig,
                   rng: np.random.Generator, clip: bool = False, pulse_s: float | None = None):
    """One shot's record: (t [s] from the start of the record, acceleration [m/s2]).

    The impulse is negative (downwards), of magnitude ``alpha_peak_mps2`` at onset + tau/2,
    tau = ``pulse_s`` (default the campaign's).
    """
    fs = cfg.sampling_rate_hz
    n = int(round(cfg.duration_s * fs))
    t = np.arange(n) / fs
    x = rng.normal(0.0, cfg.noise_mps2, n)
    x += cfg.drift_mps3 * t
    if cfg.hum_mps2:
        x += cfg.hum_mps2 * np.sin(2 * np.pi * cfg.hum_hz * t + rng.uniform(0, 2 * np.pi))
    A = alpha_peak_mps2
    tau = cfg.pulse_s if pulse_s is None else pulse_s
    x += _pulse_shape(t - onset_s, A, tau, cfg)
    if clip:
        lvl = cfg.clip_ratio * A
        x = np.clip(x, -lvl, lvl)
    return t, x


def _campaign_toml(cfg: SynthConfig, name: str) -> str:
    return f"""# Synthetic campaign written by labkit {__version__} (labkit synth); truth in truth.json
[campaign]
name = "{name}"
description = "synthetic campaign with known truth (k = {cfg.k:g})"

[setup]
grain_diameter_mm = 0.4
grain_dispersion = 0.25
grain_density_kgpm3 = 2500
container_width_mm = 98
container_length_mm = 148
container_height_mm = 78
layer_thickness_mm = 28
projectile_diameter_mm = 6
projectile_mass_g = 0.11
impact_speed_mps = 32.0
impact_speed_err_mps = 0.6
gravity_mps2 = {cfg.gravity_mps2!r}

[accelerometer]
sampling_rate_hz = {cfg.sampling_rate_hz!r}
unit = "m/s^2"
time_unit = "s"
sensitivity_mV_per_mps2 = {cfg.sensitivity_mV_per_mps2!r}
polarity = "negative"
"""


def _write_canonical(path, t, x):
    body = np.column_stack([t, x])
    lines = "time_s,accel_mps2\n" + "\n".join(f"{a:.9g},{b:.9g}" for a, b in body) + "\n"
    atomic_write_text(path, lines)


def _write_picoscope(path, t, x, onset_s, cfg):
    # pre-trigger origin (t = 0 at the trigger, 2 ms before the onset), ms and mV,
    # ';' separator and decimal comma, BOM and metadata lines, a units row
    t_ms = (t - (onset_s - 2e-3)) * 1e3
    mv = x * cfg.sensitivity_mV_per_mps2
    out = ["PicoScope 6 export", "Trigger;Channel A falling", "", "Time;Channel A", "(ms);(mV)"]
    out += [f"{a:.6f};{b:.6f}".replace(".", ",") for a, b in zip(t_ms, mv, strict=True)]
    text = "\ufeff" + "\n".join(out) + "\n"
    atomic_write_text(path, text)


def _write_daq_tab(path, t, x, cfg):
    us = t * 1e6
    g = x / STANDARD_GRAVITY_MPS2  # the unit "g" of a file is standard gravity
    out = ["# DAQ export", f"# rate: {cfg.sampling_rate_hz:g} Hz", "Time (us)\tacc_g"]
    out += [f"{a:.3f}\t{b:.9e}" for a, b in zip(us, g, strict=True)]
    atomic_write_text(path, "\n".join(out) + "\n")


def _write_mseed(path, x, cfg, run_id, rng):
    tr = Trace(data=np.asarray(x, dtype=np.float64))
    tr.stats.sampling_rate = cfg.sampling_rate_hz
    tr.stats.network, tr.stats.station, tr.stats.channel = "XX", run_id[-5:], "HNZ"
    tr.stats.starttime = UTCDateTime(2024, 5, 1) + float(rng.uniform(0, 86400))
    with atomic_path(path) as tmp:
        tr.write(str(tmp), format="MSEED", encoding="FLOAT64")


def write_campaign(out_dir, seed: int = 0, cfg: SynthConfig = SynthConfig(),
                   name: str | None = None, progress: bool = False) -> dict:
    """Write a complete synthetic campaign folder and ``truth.json`` beside its files.

    Parameters
    ----------
    out_dir : str or Path
        Folder to create (campaign.toml, runs.csv, theta_m.csv, waveforms/, truth.json).
    seed : int
        Seed of every random draw.
    cfg : SynthConfig
        The truth and the recording conditions.
    name : str, optional
        Campaign name.
    progress : bool
        Progress bar while writing waveforms.

    Returns
    -------
    dict
        The truth (also in truth.json).
    """
    from tqdm.auto import tqdm

    out = Path(out_dir)
    (out / "waveforms").mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    theta_m = draw_theta_m(cfg, rng)
    shots = draw_shots(cfg, rng)
    n = len(shots)
    onsets = rng.uniform(cfg.onset_min_s, cfg.onset_max_s, n)
    clipped = rng.random(n) < cfg.clip_fraction
    fmt_of = [cfg.formats[i % len(cfg.formats)] for i in range(n)]
    wave_rng = np.random.default_rng([seed, 1])
    files, t_on_file = [], []
    for i in tqdm(range(n), desc="synth", unit="shot", disable=not progress, leave=False):
        row = shots.iloc[i]
        t, x = synth_waveform(row.alpha_peak_true_mps2, onsets[i], cfg, wave_rng, clipped[i],
                              pulse_s=row.pulse_s)
        fmt = fmt_of[i]
        rid = row.run_id
        if fmt == "canonical":
            rel = f"waveforms/{rid}.csv"
            _write_canonical(out / rel, t, x)
            t_on_file.append(onsets[i])
        elif fmt == "picoscope":
            rel = f"waveforms/{rid}_pico.csv"
            _write_picoscope(out / rel, t, x, onsets[i], cfg)
            t_on_file.append(2e-3)
        elif fmt == "daq_tab":
            rel = f"waveforms/{rid}_daq.txt"
            _write_daq_tab(out / rel, t, x, cfg)
            t_on_file.append(onsets[i])
        else:
            rel = f"waveforms/{rid}.mseed"
            _write_mseed(out / rel, x, cfg, rid, wave_rng)
            t_on_file.append(onsets[i])
        files.append(rel)
    runs = pd.DataFrame({"run_id": shots.run_id, "W": shots.W, "theta_deg": shots.theta_deg,
                         "outcome": shots.outcome, "waveform": files,
                         "notes": np.where(clipped, "synthetic, clipped", "synthetic")})
    atomic_write_text(out / "runs.csv", runs.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(out / "theta_m.csv", theta_m.to_csv(index=False, float_format="%.6g"))
    atomic_write_text(out / "campaign.toml", _campaign_toml(cfg, name or out.name))
    truth_shots = shots.assign(onset_true_s=np.asarray(t_on_file),
                               t_peak_true_s=np.asarray(t_on_file) + shots.pulse_s.to_numpy() / 2,
                               format=fmt_of, clipped=clipped, waveform=files)
    truth = {
        "generator": f"labkit {__version__} labkit.synth.write_campaign", "seed": seed,
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in asdict(cfg).items()},
        "k": cfg.k, "theta_m_plateau_deg": cfg.theta_m_plateau_deg,
        "threshold_scatter_mps2": cfg.threshold_scatter_mps2,
        "criterion": cfg.criterion, "critical_displacement_m": cfg.critical_displacement_m,
        "theta_m_true": {f"{W:g}": float(theta_m_truth(W, cfg)) for W in cfg.W_grid},
        "shots": json.loads(truth_shots.to_json(orient="records")),
    }
    atomic_write_text(out / "truth.json", json.dumps(truth, indent=1) + "\n")
    return truth


