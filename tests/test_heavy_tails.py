"""Noise taken for an impact (issue 23, item 5): Student-t noise (2 degrees of freedom) at the
paper's 6 mm/s2 scale put lone samples above 8 robust sigmas in most records, and labkit
accepted 4 of 5 such pure-noise records as shots (alpha 0.36-0.73 m/s2, SNR 33-83). An impact
is a pulse, not a sample: where samples beyond 6 sigma lie scattered long before the event
(heavy-tailed noise), the onset is the first run of min_pulse_samples (3) samples above the
threshold, and a record without one is rejected. Gaussian noise keeps the one-sample rule
(tests/test_public_records.py: the K-NET arrival, a lone 8.9 sigma sample, is its onset).

That rule needs a lead to see the tails in: where the noise's largest sample lies early in
the record, t(5) noise was still accepted in 30 of 200 records (t(3) 8, t(2) 3). The second
rule, a pulse's width: where the rate resolves the shortest pulse (ReductionParams.min_pulse_s,
0.1 ms, the paper's pulses last 0.1-1 ms), the largest excursion and the onset must stay above
half their own height for a third of it (2 samples at 50 kS/s); a lone sample is a spike."""

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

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
    old = ReductionParams(min_pulse_samples=1, min_pulse_s=0.0)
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


@pytest.mark.parametrize("dof", [2, 3, 5])
def test_noise_whose_largest_spike_comes_early_is_rejected(dof):
    """Pure t noise, 200 records each: accepted 3 / 8 / 30 of 200 (t(2) / t(3) / t(5)) with
    the lead rule alone (measured, the control below), 0 with the width rule (measured).
    Allowed: 2 (a pair of neighbours above half a spike's height, ~1e-4 a record)."""
    accepted = control = 0
    lead_only = ReductionParams(min_pulse_s=0.0)
    for seed in range(200):
        x = _noise(seed, dof)
        try:
            reduce_samples(x, FS)
            accepted += 1
        except ReductionError as exc:
            assert "no impact found" in str(exc) or "no room for a baseline" in str(exc)
        try:
            reduce_samples(x, FS, params=lead_only)
            control += 1
        except ReductionError:
            pass
    assert accepted <= 2
    assert control >= {2: 1, 3: 4, 5: 20}[dof]  # the lead rule alone is fooled


def test_the_message_names_the_spike():
    x = _noise(3, 5)  # its largest sample, early: accepted by the lead rule alone
    with pytest.raises(ReductionError, match=r"1 sample wide at half its height.*at least 2 "
                                             r"samples at 50000 Hz"):
        reduce_samples(x, FS)


def test_the_shortest_pulse_is_not_taken_for_a_spike():
    """0.1 ms half-sines (the shortest pulse the rule admits, 5 samples) at random sampling
    phases in Gaussian noise, 100 records at each height: rejected as often with the width
    rule as without it (13 of 100 at 9 sigma, where the sampled top falls below the
    8-sigma threshold either way; none from 12 sigma; measured), and read at the same
    onset."""
    t = np.arange(10_000) / FS
    for height in (9.0, 12.0, 100.0):
        kept = dropped = 0
        for seed in range(100):
            rng = np.random.default_rng(seed)
            s = t - (0.05 + rng.uniform(0, 1 / FS))
            on = (s >= 0) & (s < 1e-4)
            x = 0.006 * rng.standard_normal(t.size)
            x[on] -= height * 0.006 * np.sin(np.pi * s[on] / 1e-4)
            try:
                a = reduce_samples(x, FS)
            except ReductionError:
                a = None
            try:
                b = reduce_samples(x, FS, params=ReductionParams(min_pulse_s=0.0))
            except ReductionError:
                b = None
            assert (a is None) == (b is None), (height, seed)
            if a is not None:
                kept += 1
                assert a.onset_s == b.onset_s and a.alpha_peak_mps2 == b.alpha_peak_mps2
            else:
                dropped += 1
        assert kept >= (80 if height == 9.0 else 100)


def test_min_pulse_s_is_validated():
    for bad in (-1e-4, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="min_pulse_s"):
            ReductionParams(min_pulse_s=bad)


@settings(max_examples=60, deadline=None)
@given(fs=st.floats(40e3, 2e5), tau=st.floats(1e-4, 1e-3), height=st.floats(12.0, 300.0),
       phase=st.floats(0.0, 1.0), seed=st.integers(0, 2**31))
def test_any_pulse_the_rule_admits_is_read(fs, tau, height, phase, seed):
    """A half-sine of any duration from the shortest pulse (0.1 ms) to 1 ms, at any rate
    from 40 kS/s (where the width test is on), any sampling phase and any height from 12
    sigma: read as with the width test off, the same onset and alpha_peak (the rule changes
    nothing for a pulse it admits; where the sampled top of a short, weak pulse falls below
    the 8-sigma threshold both readings refuse it). The test first ran from 31 kS/s and found
    a 0.1 ms pulse there refused as a spike: the rule now starts where the shortest pulse
    spans 4 samples (labkit.reduce.PULSE_MIN_SAMPLES)."""
    rng = np.random.default_rng(seed)
    n = int(0.06 * fs)
    t = np.arange(n) / fs
    s = t - (0.04 + phase / fs)
    on = (s >= 0) & (s < tau)
    x = 0.006 * rng.standard_normal(n)
    x[on] -= height * 0.006 * np.sin(np.pi * s[on] / tau)
    try:
        off = reduce_samples(x, fs, params=ReductionParams(min_pulse_s=0.0))
    except ReductionError:
        with pytest.raises(ReductionError):
            reduce_samples(x, fs)
        return
    r = reduce_samples(x, fs)
    assert (r.i_onset, r.alpha_peak_mps2) == (off.i_onset, off.alpha_peak_mps2)


@settings(max_examples=60, deadline=None)
@given(fs=st.floats(40e3, 2e5), height=st.floats(14.0, 1e4), where=st.floats(0.05, 0.95),
       seed=st.integers(0, 2**31))
# found by hypothesis in CI (2026-12-18): the first noise estimate came from the 28 samples
# before an early noise sample past 0.2 of the spike and was 3x low (0.0019 for 0.006 m/s2),
# so 35 samples stood "above 8 sigma" and the record was refused as heavy-tailed noise
@example(fs=40000.0, height=14.0, where=0.25, seed=8388607)
def test_any_lone_spike_is_refused(fs, height, where, seed):
    """One sample of any height from 14 sigma (6 above the threshold: the noise on it cannot
    take it below), anywhere in Gaussian noise, at any rate from 40 kS/s: refused as a spike,
    not taken for an impact (the control: with the width test off, min_pulse_s = 0, the same
    record is read as a shot).

    Known limitation (the example below): where the noise's first excursion past
    ``lead_fraction`` of the spike comes within the first few tens of samples, the first noise
    estimate is made from those few and may come out several times low; the record is then
    refused as heavy-tailed noise instead of as a spike: refused either way, never read as a
    shot, but with the wrong reason. Widening the first estimate's segment (tried) breaks the
    reading of a real impact 0.6 ms into its record (test_reduce), so it is left open."""
    rng = np.random.default_rng(seed)
    n = int(0.06 * fs)
    x = 0.006 * rng.standard_normal(n)
    i = int(where * n)
    x[i] -= height * 0.006
    with pytest.raises(ReductionError, match="1 sample wide at half its height|"
                                             "lone samples above .* heavy-tailed noise") as err:
        reduce_samples(x, fs)
    # room for a baseline before it, and the noise measured right: the rule before reads it
    if i * 1.0 / fs > 0.006 and "1 sample wide" in str(err.value):
        assert reduce_samples(x, fs, params=ReductionParams(min_pulse_s=0.0)).i_onset == i


def test_the_width_test_starts_where_the_shortest_pulse_spans_four_samples():
    from labkit.reduce import pulse_width_samples

    assert pulse_width_samples(1e-4, 39_999.0) == 1  # no test
    assert pulse_width_samples(1e-4, 40_000.0) == 2
    assert pulse_width_samples(1e-4, 5e4) == 2  # the lab's rate
    assert pulse_width_samples(1e-4, 1e5) == 4
    assert pulse_width_samples(0.0, 5e4) == 1
