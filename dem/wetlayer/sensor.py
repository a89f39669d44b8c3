"""The simulated accelerometer: what a lab's sensor and recorder make of the base's motion.

The DEM gives the base's contact acceleration at every step, free of noise and of any band
limit (:func:`dem.wetlayer.layer.impact_shot` records it). A lab record is neither: it is the motion
seen through a sensor of finite bandwidth (its mount's resonance, the recorder's anti-alias
filter) and sampled with electronic noise. :class:`SensorModel` declares those three things
and :func:`sensor_record` applies them, so that a simulated record carries noise, a band limit
and a sampling rate as a lab's does and labkit's flags and SNR mean on it what they mean on a
lab record.

The chain, on the lab's clock (t_lab = t_dem sqrt(D_lab / D_dem), dem.wetlayer.layer.lab_time_scale):

1. the DEM's record at its own rate (one sample a step), through a causal Butterworth
   low-pass of ``order`` poles at ``cutoff_hz`` (a real sensor responds after the motion,
   never before it: ``scipy.signal.sosfilt``, started at rest on the record's first value,
   so the filter adds no start-up transient), sampled at ``rate_hz`` (linear interpolation of
   the filtered record);
2. the recorder's electronic noise: white Gaussian noise at ``rate_hz``, through the same
   low-pass (it enters before the anti-alias filter, as an amplifier's does), scaled so that
   its rms in the record is ``noise_rms_mps2``, added (seeded). So a control record shows
   both the declared noise and the declared band limit (tests/test_sensor.py measures them).

The paper's numbers: 5e4 samples/s, pre-impact noise ~6 mm/s2 against peaks of 8.2 +/- 3.0
m/s2 (Sec. 2). The band limit is not given; ``cutoff_hz = 10e3`` (a common anti-alias corner
below the 25 kHz Nyquist frequency of a 50 kS/s recorder) is the presets' choice, said as a
choice.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

__all__ = ["SensorModel", "sensor_record", "sensor_rng", "band_limited_noise", "noise_gain",
           "PAPER_NOISE_RMS_MPS2"]

#: The lab's pre-impact noise [m/s2] (Takizawa et al., Sec. 2: ~6 mm/s2).
PAPER_NOISE_RMS_MPS2 = 6e-3


@dataclass(frozen=True)
class SensorModel:
    """A sensor and recorder (a preset's ``[sensor]`` table).

    Attributes
    ----------
    noise_rms_mps2 : float
        rms of the white noise added to each sample [m/s2] (>= 0).
    cutoff_hz : float or None
        -3 dB corner of the low-pass [Hz] on the lab's clock; None: no band limit.
    order : int
        Poles of the Butterworth low-pass [-] (1-8).
    rate_hz : float
        Sampling rate of the record [Hz].
    """

    noise_rms_mps2: float = PAPER_NOISE_RMS_MPS2
    cutoff_hz: float | None = 10e3
    order: int = 4
    rate_hz: float = 5e4

    def __post_init__(self):
        if not (math.isfinite(self.noise_rms_mps2) and self.noise_rms_mps2 >= 0):
            raise ValueError(f"sensor.noise_rms_mps2: expected a number >= 0, got "
                             f"{self.noise_rms_mps2!r}")
        if not (math.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise ValueError(f"sensor.rate_hz: expected > 0, got {self.rate_hz!r}")
        if self.cutoff_hz is not None and not (0 < self.cutoff_hz < 0.5 * self.rate_hz):
            raise ValueError(f"sensor.cutoff_hz: expected between 0 and the Nyquist frequency "
                             f"({0.5 * self.rate_hz:g} Hz) or none, got {self.cutoff_hz!r}")
        if isinstance(self.order, bool) or not isinstance(self.order, int) \
                or not 1 <= self.order <= 8:
            raise ValueError(f"sensor.order: expected an integer 1-8, got {self.order!r}")

    @classmethod
    def from_dict(cls, d: dict | None) -> SensorModel | None:
        """From a preset's table (None: no sensor, the DEM's record as it is); unknown keys
        are errors that name them."""
        if d is None:
            return None
        allowed = {"noise_rms_mps2", "cutoff_hz", "order", "rate_hz"}
        bad = set(d) - allowed
        if bad:
            raise ValueError(f"sensor: unknown key(s) {sorted(bad)}; allowed {sorted(allowed)}")
        kw = dict(d)
        if kw.get("cutoff_hz") in (0, "none"):
            kw["cutoff_hz"] = None
        return cls(**kw)

    def to_dict(self) -> dict:
        return asdict(self)

    def describe(self) -> str:
        """One line for a campaign file's comments and a report."""
        band = (f"{self.order}-pole Butterworth low-pass at {self.cutoff_hz:g} Hz"
                if self.cutoff_hz else "no band limit")
        return (f"{band}, white noise {self.noise_rms_mps2 * 1e3:g} mm/s2 rms, "
                f"{self.rate_hz:g} samples/s")


def sensor_rng(*key) -> np.random.Generator:
    """The noise generator of one record: seeded by integers or strings (a campaign's seed and
    a shot's run_id), the same for the same key on every machine."""
    import zlib

    ints = [int(k) if not isinstance(k, str) else zlib.crc32(k.encode()) for k in key]
    return np.random.default_rng(ints)


def sensor_record(t_s, accel_mps2, model: SensorModel, rng: np.random.Generator | None = None):
    """The record a lab's recorder writes of ``accel_mps2`` [m/s2] at times ``t_s`` [s] (the
    lab's clock, increasing, one sample a DEM step): low-passed, sampled at ``model.rate_hz``
    and with noise added (see the module's docstring). Returns (time [s], acceleration [m/s2]).

    ``rng``: the noise's generator (:func:`sensor_rng`); required when the model has noise."""
    from scipy.signal import butter, sosfilt, sosfilt_zi

    t = np.asarray(t_s, dtype=np.float64)
    a = np.asarray(accel_mps2, dtype=np.float64)
    if t.ndim != 1 or t.shape != a.shape or len(t) < 2:
        raise ValueError(f"expected time and acceleration of one length >= 2, got {t.shape} "
                         f"and {a.shape}")
    if model.cutoff_hz is not None:
        fs_in = (len(t) - 1) / (t[-1] - t[0])
        if model.cutoff_hz >= 0.5 * fs_in:
            raise ValueError(f"the record's own rate ({fs_in:.4g} Hz) cannot carry the sensor's "
                             f"cutoff ({model.cutoff_hz:g} Hz): a smaller DEM time step, or a "
                             "lower cutoff")
        sos = butter(model.order, model.cutoff_hz, btype="low", fs=fs_in, output="sos")
        a, _ = sosfilt(sos, a, zi=sosfilt_zi(sos) * a[0])
    grid = np.arange(t[0], t[-1], 1.0 / model.rate_hz)
    out = np.interp(grid, t, a)
    if model.noise_rms_mps2 > 0:
        if rng is None:
            raise ValueError("sensor_record: a model with noise needs its generator (rng)")
        out = out + band_limited_noise(len(out), model, rng)
    return grid, out


def noise_gain(model: SensorModel) -> float:
    """rms of unit white noise at ``rate_hz`` after the low-pass [-]: the root of the sum of
    the squares of the digital filter's impulse response (1 without a band limit). (The
    analog prototype's sqrt(2 B / rate), B = f_c (pi / 2n) / sin(pi / 2n), is 1.2 % higher at
    10 kHz of 50 kS/s: the bilinear transform narrows the band near the Nyquist frequency.)"""
    from scipy.signal import butter, sosfilt

    if model.cutoff_hz is None:
        return 1.0
    sos = butter(model.order, model.cutoff_hz, btype="low", fs=model.rate_hz, output="sos")
    n = int(math.ceil(200 * model.rate_hz / model.cutoff_hz))
    impulse = np.zeros(n)
    impulse[0] = 1.0
    return float(np.sqrt(np.sum(sosfilt(sos, impulse) ** 2)))


def band_limited_noise(n: int, model: SensorModel, rng: np.random.Generator) -> np.ndarray:
    """``n`` samples of the recorder's noise at ``rate_hz``: white, through the sensor's
    low-pass, of rms ``noise_rms_mps2`` [m/s2] (the filter run in from ten of its time
    constants before the first sample, so the noise is stationary from it on)."""
    from scipy.signal import butter, sosfilt

    if model.cutoff_hz is None:
        return rng.normal(0.0, model.noise_rms_mps2, n)
    warm = int(math.ceil(10 * model.rate_hz / model.cutoff_hz))
    sos = butter(model.order, model.cutoff_hz, btype="low", fs=model.rate_hz, output="sos")
    w = sosfilt(sos, rng.standard_normal(n + warm))[warm:]
    return w * (model.noise_rms_mps2 / noise_gain(model))
