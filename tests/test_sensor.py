"""The simulated accelerometer (dem.wetlayer.sensor; issue 21, item 2): the noise and the band limit a
preset declares are what a control record shows, measured as a lab would measure them.

References: a Butterworth low-pass of n poles has |H(f)|^2 = 1 / (1 + (f / f_c)^(2n)), so the
power is half at f_c (Butterworth 1930; scipy.signal.butter pre-warps the digital filter so that
this holds at f_c); white noise's rms from N samples has a relative standard error of
1 / sqrt(2 N_eff).
"""

import math

import numpy as np
import pytest
from scipy.signal import welch

from dem.wetlayer.sensor import SensorModel, band_limited_noise, sensor_record, sensor_rng

DEM_RATE = 5.2e4  # a DEM step on the lab's clock at the wet presets' dt: ~52 kS/s


def _control(model, seconds=2.0, level=4.5, key=("control",)):
    t = np.arange(int(seconds * DEM_RATE)) / DEM_RATE
    return sensor_record(t, np.full(len(t), level), model, sensor_rng(*key))


def test_a_control_record_shows_the_declared_noise_and_band_limit():
    model = SensorModel(noise_rms_mps2=6e-3, cutoff_hz=10e3, order=4, rate_hz=5e4)
    t, a = _control(model, seconds=4.0)
    assert np.diff(t) == pytest.approx(np.full(len(t) - 1, 2e-5))
    # rms within 5 % (its sampling error here: 1 / sqrt(2 x 2e5 x 0.4) ~ 0.2 %)
    assert np.std(a) == pytest.approx(6e-3, rel=0.05)
    assert np.mean(a) == pytest.approx(4.5, abs=5 * 6e-3 / math.sqrt(len(a) / 5))
    assert _corner(a) == pytest.approx(10e3, rel=0.05)
    # a band limit at 5 kHz moves it there
    assert _corner(_control(SensorModel(cutoff_hz=5e3), seconds=4.0)[1]) == pytest.approx(
        5e3, rel=0.05)


def _corner(a, fs=5e4):
    """The -3 dB frequency of a noise record, as a lab finds it: Welch's power spectrum (390
    segments of 1024 samples: +/- 5 % per bin), its level well below the corner, and the first
    frequency where it falls to half of that."""
    f, p = welch(a - a.mean(), fs=fs, nperseg=1024)
    flat = p[(f > 200) & (f < 1500)].mean()
    k = np.flatnonzero((f > 200) & (p < 0.5 * flat))[0]
    return float(np.interp(0.5 * flat, [p[k], p[k - 1]], [f[k], f[k - 1]]))


def _amplitude(t, a, f):
    """Least-squares amplitude of a sine of frequency f in (t, a)."""
    m = np.column_stack([np.sin(2 * np.pi * f * t), np.cos(2 * np.pi * f * t), np.ones_like(t)])
    c = np.linalg.lstsq(m, a, rcond=None)[0]
    return math.hypot(c[0], c[1])


@pytest.mark.parametrize("f, want", [(1e3, 1.0), (10e3, 1 / math.sqrt(2)),
                                     (20e3, 1 / math.sqrt(1 + 2.0**8))])
def test_the_band_limit_passes_a_sine_as_butterworth_says(f, want):
    """A DEM record at 1 MHz (no noise) through the sensor: the gain at f against
    1 / sqrt(1 + (f / f_c)^8) (4 poles), measured after the filter has settled."""
    model = SensorModel(noise_rms_mps2=0.0, cutoff_hz=10e3, order=4)
    t = np.arange(0, 0.02, 1e-6)
    ts, a = sensor_record(t, np.sin(2 * np.pi * f * t), model)
    late = ts > 0.005
    assert _amplitude(ts[late], a[late], f) == pytest.approx(want, rel=0.02)


def test_the_sensor_is_causal_and_starts_at_rest():
    """A step at 5 ms: nothing of it before (a real sensor never answers before the motion),
    and no start-up transient from the record's first value."""
    model = SensorModel(noise_rms_mps2=0.0)
    t = np.arange(0, 0.01, 1e-6)
    x = np.where(t < 5e-3, 3.0, 5.0)
    ts, a = sensor_record(t, x, model)
    np.testing.assert_allclose(a[ts < 5e-3], 3.0, rtol=0, atol=1e-12)
    assert a[-1] == pytest.approx(5.0, abs=1e-3)


def test_noise_is_seeded_per_record():
    model = SensorModel()
    a1 = _control(model, 0.05, key=(2026, "DEM-W0069-s1-01"))[1]
    a2 = _control(model, 0.05, key=(2026, "DEM-W0069-s1-01"))[1]
    a3 = _control(model, 0.05, key=(2026, "DEM-W0069-s1-02"))[1]
    np.testing.assert_array_equal(a1, a2)
    assert not np.allclose(a1, a3)
    # the noise alone, without a band limit: white at its rms
    w = band_limited_noise(100000, SensorModel(cutoff_hz=None), sensor_rng(1))
    assert np.std(w) == pytest.approx(6e-3, rel=0.02)


def test_bad_sensor_settings_name_the_key():
    with pytest.raises(ValueError, match="sensor.cutoff_hz: expected between 0 and the Nyquist"):
        SensorModel(cutoff_hz=30e3)
    with pytest.raises(ValueError, match="sensor.noise_rms_mps2"):
        SensorModel(noise_rms_mps2=-1.0)
    with pytest.raises(ValueError, match="sensor.order"):
        SensorModel(order=0)
    with pytest.raises(ValueError, match=r"unknown key\(s\) \['noise'\]"):
        SensorModel.from_dict({"noise": 1.0})
    t = np.arange(0, 0.01, 1e-4)  # a record at 10 kHz cannot carry a 10 kHz corner
    with pytest.raises(ValueError, match="cannot carry the sensor's cutoff"):
        sensor_record(t, np.zeros_like(t), SensorModel(), sensor_rng(0))
