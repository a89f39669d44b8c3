"""Noise taken for an impact (issue 23, item 5): Student-t noise (2 degrees of freedom) at the
paper's 6 mm/s2 scale put lone samples above 8 robust sigmas in most records, and labkit
accepted 4 of 5 such pure-noise records as shots (alpha 0.36-0.73 m/s2, SNR 33-83). An impact
is a pulse, not a sample: where samples beyond 6 sigma lie scattered long before the event
(heavy-tailed noise), the onset is the first run of min_pulse_samples (3) samples above the
threshold, and a record without one is rejected. Gaussian noise keeps the one-sample rule
(tests/test_public_records.py: the K-NET arrival, a lone 8.9 sigma sample, is its onset)."""

import numpy as np
import pytest

from labkit.errors import ReductionError
from labkit.reduce import ReductionParams, reduce_samples

FS = 5e4


def _noise(seed, dof, n=10_000):
    return 4.5 + 0.006 * np.random.default_rng(seed).standard_t(dof, n)


def test_heavy_tailed_noise_alone_is_rejected():
    """200 pure-noise records of 0.2 s: t(2) accepted 3 (measured; binomial sd of 200 draws
    at 2 %: 2), where the one-sample rule accepts most."""
    accepted = 0
    for seed in range(200):
        try:
            reduce_samples(_noise(seed, 2), FS)
            accepted += 1
        except ReductionError as exc:
            assert "no impact found" in str(exc) or "no room for a baseline" in str(exc)
    assert accepted <= 8
    old = ReductionParams(min_pulse_samples=1)
    fooled = 0
    for seed in range(20):
        try:
            reduce_samples(_noise(seed, 2), FS, params=old)
            fooled += 1
        except ReductionError:
            pass
    assert fooled >= 10  # the negative control: the rule before takes most for impacts


def test_an_impact_in_heavy_tailed_noise_is_read_right():
    """The paper's mean pulse (8.2 m/s2 half-sine over 1 ms at 50 ms) in t(2) and t(5) noise:
    alpha_peak within 0.5 % and the onset within 0.22 ms of the pulse's start in 50 of 50
    records each (measured), where a lone noise spike before it set the onset with the
    one-sample rule."""
    t = np.arange(10_000) / FS
    s = t - 0.05
    on = (s >= 0) & (s < 1e-3)
    for dof in (2, 5):
        for seed in range(50):
            x = _noise(seed, dof)
            x[on] -= 8.2 * np.sin(np.pi * s[on] / 1e-3)
            r = reduce_samples(x, FS)
            assert r.alpha_peak_mps2 == pytest.approx(8.2, rel=5e-3)
            assert abs(r.onset_s - 0.05) < 2.2e-4, (dof, seed, r.onset_s)


def test_gaussian_noise_keeps_the_one_sample_onset():
    """A short impact at a low rate: a single sample above 8 sigma of Gaussian noise is the
    onset, as before."""
    rng = np.random.default_rng(3)
    x = rng.normal(0, 0.006, 2000)
    x[1000] -= 0.3  # 50 sigma, one sample
    x[1001] -= 0.1
    r = reduce_samples(x, 1e3)
    assert r.onset_s == pytest.approx(1.0) and r.alpha_peak_mps2 == pytest.approx(0.3, rel=0.1)
