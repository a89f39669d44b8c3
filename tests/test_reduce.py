"""Reduction of single shots against synthetic records with known onset, peak and noise."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from obspy import Trace

from labkit.errors import ReductionError
from labkit.reduce import (
    ReductionParams,
    clipped_samples,
    detect_onset,
    fit_baseline,
    pick_peak,
    reduce_samples,
    reduce_trace,
)
from labkit.synth import SynthConfig, synth_waveform

FS = 5e4


def shot(rng, A=8.0, onset=7e-3, noise=6e-3, **kw):
    cfg = SynthConfig(noise_mps2=noise, duration_s=0.05, **kw)
    t, x = synth_waveform(A, onset, cfg, rng)
    return t, x, cfg


@pytest.mark.parametrize("A,noise", [(8.0, 6e-3), (0.6, 6e-3), (2.0, 0.02), (15.0, 0.05)])
def test_alpha_peak_within_half_percent_and_onset_within_0p1_ms(rng, A, noise):
    """SNR = A / noise >= 100 in every case.

    At SNR = 100 one sample's noise is 1 % of the peak, so no single-shot estimate is always
    within 0.5 %: the rms error over the shots must be (the least-squares top fit averages
    about 15 samples), and every shot must be within 0.5 % at the lab's SNR (~1300, the first
    case) and within 4 noise sigmas of the truth at any SNR.
    """
    errs = []
    for _ in range(40):
        onset = rng.uniform(5e-3, 10e-3)
        t, x, cfg = shot(rng, A, onset, noise)
        res = reduce_samples(x, FS)
        errs.append((res.alpha_peak_mps2 - A) / A)
        assert abs(res.alpha_peak_mps2 - A) < 4 * noise
        assert abs(res.onset_s - onset) < 1e-4
        assert abs(res.t_peak_s - (onset + cfg.pulse_s / 2)) < 1e-4
        assert res.polarity == -1
        assert res.flags == ()
        assert res.noise_rms_mps2 == pytest.approx(noise, rel=0.25)
    errs = np.array(errs)
    assert np.sqrt(np.mean(errs**2)) < 5e-3
    if A / noise > 1000:
        assert np.max(np.abs(errs)) < 5e-3


def test_stalta_onset_is_found_and_not_early(rng):
    t, x, _ = shot(rng, 8.0, 7e-3)
    i = detect_onset(x, FS, ReductionParams(onset_method="stalta"))
    assert 7e-3 <= i / FS < 7e-3 + 0.3e-3


def test_linear_baseline_removes_drift(rng):
    # a drift of 20 m/s3 moves the mean of a 5 ms window by 0.05 m/s2 from its value at onset
    t, x, _ = shot(rng, 5.0, 8e-3, drift_mps3=20.0)
    mean = reduce_samples(x, FS, params=ReductionParams(baseline_mode="mean"))
    lin = reduce_samples(x, FS, params=ReductionParams(baseline_mode="linear"))
    assert abs(lin.alpha_peak_mps2 - 5.0) < abs(mean.alpha_peak_mps2 - 5.0)
    assert abs(lin.alpha_peak_mps2 - 5.0) < 0.02
    assert lin.baseline_slope_mps3 == pytest.approx(20.0, rel=0.2)


def test_parabolic_refinement_beats_the_raw_sample():
    # noiseless half-sine sampled off its peak
    fs, tau, A = FS, 1e-3, 8.0
    t = np.arange(2000) / fs
    t0 = 10.013e-3
    x = np.where((t >= t0) & (t < t0 + tau), -A * np.sin(np.pi * (t - t0) / tau), 0.0)
    x = x + 1e-6 * np.sin(t * 1e4)  # keep a non-zero noise estimate
    raw = reduce_samples(x, fs, params=ReductionParams(refine_peak=False))
    ref = reduce_samples(x, fs, params=ReductionParams(refine_peak=True))
    assert abs(ref.alpha_peak_mps2 - A) < abs(raw.alpha_peak_mps2 - A)
    assert abs(ref.t_peak_s - (t0 + tau / 2)) < 2e-6


@pytest.mark.parametrize("n", [3, 11, 41])
def test_pick_peak_recovers_a_parabola_exactly(n):
    # n = 3: the three-point fallback; more: the least-squares fit over the top
    c = (n - 1) / 2 + 0.3
    y = -(1.0 - (np.arange(n) - c) ** 2 / (c * c * 2))
    i, off, v = pick_peak(y, 0, n, refine=True, min_top_samples=3)
    assert i + off == pytest.approx(c) and v == pytest.approx(-1.0)


@settings(max_examples=40, deadline=None)
@given(offset=st.floats(-50, 50), gain=st.floats(0.01, 100), seed=st.integers(0, 2**31))
def test_offset_invariance_and_gain_linearity(offset, gain, seed):
    rng = np.random.default_rng(seed)
    t, x, _ = shot(rng, 8.0, rng.uniform(5e-3, 10e-3))
    base = reduce_samples(x, FS)
    shifted = reduce_samples(x + offset, FS)
    scaled = reduce_samples(gain * x, FS)
    assert shifted.alpha_peak_mps2 == pytest.approx(base.alpha_peak_mps2, rel=1e-9, abs=1e-9)
    assert shifted.onset_s == base.onset_s
    assert shifted.baseline_mps2 == pytest.approx(base.baseline_mps2 + offset, abs=1e-9)
    assert scaled.alpha_peak_mps2 == pytest.approx(gain * base.alpha_peak_mps2, rel=1e-9)
    assert scaled.onset_s == base.onset_s
    assert scaled.snr == pytest.approx(base.snr, rel=1e-9)


def test_flags_clipped_polarity_low_snr_and_no_baseline_room(rng):
    cfg = SynthConfig(duration_s=0.05)
    _, x = synth_waveform(8.0, 7e-3, cfg, rng, clip=True)
    assert "clipped" in reduce_samples(x, FS).flags
    assert clipped_samples(x) >= 3
    _, x = synth_waveform(8.0, 7e-3, cfg, rng)
    assert "polarity" in reduce_samples(-x, FS).flags
    assert "polarity" not in reduce_samples(-x, FS, params=ReductionParams(expected_polarity=1)).flags
    _, x = synth_waveform(0.06, 7e-3, cfg, rng)  # SNR ~ 10
    assert "low_snr" in reduce_samples(x, FS, params=ReductionParams(min_snr=20,
                                                                     onset_threshold_sigma=5)).flags
    _, x = synth_waveform(8.0, 0.6e-3, cfg, rng)  # onset 0.6 ms into the record
    assert "no_baseline_room" in reduce_samples(x, FS).flags


def test_clip_level_from_the_campaign(rng):
    _, x = synth_waveform(8.0, 7e-3, SynthConfig(duration_s=0.05), rng)
    assert "clipped" in reduce_samples(x, FS, params=ReductionParams(clip_level_mps2=7.0)).flags
    assert "clipped" not in reduce_samples(x, FS, params=ReductionParams(clip_level_mps2=9.0)).flags


def test_nonfinite_and_flat_records_are_errors(rng):
    _, x, _ = shot(rng)
    x[100] = np.nan
    with pytest.raises(ReductionError, match="non-finite.*sample 100"):
        reduce_samples(x, FS)
    with pytest.raises(ReductionError, match="no impact"):
        reduce_samples(rng.normal(0, 1e-3, 5000), FS)
    _, x, _ = shot(rng, onset=0.0)
    with pytest.raises(ReductionError):
        reduce_samples(x, FS)
    with pytest.raises(ReductionError, match="no room for a baseline"):
        fit_baseline(x, FS, 1)


def test_lowpass_keeps_a_slow_pulse_and_suppresses_noise(rng):
    t, x, _ = shot(rng, 8.0, 7e-3, noise=0.05)
    res = reduce_samples(x, FS, params=ReductionParams(lowpass_hz=5000))
    assert res.alpha_peak_mps2 == pytest.approx(8.0, rel=5e-3)


def test_reduce_trace_records_provenance(rng):
    _, x, _ = shot(rng)
    tr = Trace(data=x)
    tr.stats.sampling_rate = FS
    res = reduce_trace(tr)
    proc = tr.stats.processing
    assert len(proc) == 3 and "detect_onset" in proc[0] and "pick_peak" in proc[2]
    assert f"{res.alpha_peak_mps2:.6g}" in proc[2]


def test_params_are_validated():
    with pytest.raises(ValueError, match="onset_method"):
        ReductionParams(onset_method="magic")
    with pytest.raises(ValueError, match="baseline_window_s"):
        ReductionParams(baseline_window_s=0)
