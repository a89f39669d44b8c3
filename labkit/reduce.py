"""Reduction of one shot: impact onset, pre-impact baseline, alpha_peak.

Pure functions on arrays first (``detect_onset``, ``fit_baseline``, ``pick_peak``,
``reduce_samples``), then a thin wrapper on ObsPy Traces (``reduce_trace``) that appends each
step to ``stats.processing`` so a trace carries its own provenance.

The paper (Sec. 3, Fig. 2a) characterises each shot by alpha_peak, the magnitude of the
impulsive acceleration of the container bottom; the spike is negative (downwards).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError, ReductionError
from .provenance import record

__all__ = ["ReductionParams", "PeakResult", "robust_noise", "detect_onset", "fit_baseline",
           "pick_peak", "clipped_samples", "reduce_samples", "reduce_trace", "FLAG_DESCRIPTIONS",
           "POLARITY_OPPOSITE_RATIO"]

#: How the onset is found (ReductionParams.onset_method).
ONSET_METHODS = ("threshold", "stalta", "origin")

#: Largest sample magnitude a record may hold [m/s2]: 1e8 g, a hundred times beyond a shock
#: accelerometer's range (1e5 g ~ 1e6 m/s2); a sample past it is a unit or scale slip or an
#: overflow sentinel, and its square overflows the float arithmetic long before 1e300.
SAMPLE_LIMIT_MPS2 = 1e9

#: Scale factor from the median absolute deviation to the standard deviation of a Gaussian.
MAD_TO_SIGMA = 1.482602218505602

#: Flags a result may carry, and what they mean.
FLAG_DESCRIPTIONS = {
    "clipped": "samples at the digitiser's full scale: alpha_peak is a lower bound",
    "no_baseline_room": "the onset is too early for a full pre-impact baseline window",
    "low_snr": "alpha_peak / noise below the threshold",
    "polarity": "the largest excursion has the sign opposite to the campaign's (with "
                "[reduction] peak_sign = 'declared': the opposite side's excursion exceeds the "
                "declared side's, which alpha_peak is, by more than POLARITY_OPPOSITE_RATIO)",
    "nonfinite": "NaN or inf samples",
    "baseline_step": "the record settles at another level after the event (a sensor that "
                     "shifted, a layer that settled; post_event_level_mps2): without a search "
                     "window alpha_peak is read in the first pulse, not at the new level",
    "ringing": "the largest excursion comes after the first pulse (ringing, a second impact, or "
               "motion that builds up): alpha_peak is not the first pulse's (see "
               "first_pulse_mps2)",
    "late_peak": "the largest excursion comes after the first pulse has decayed (a separate, "
                 "later event: a layer sliding over the sensor, a second impact): alpha_peak "
                 "is not the impact's; the first pulse's peak is first_pulse_mps2 (a search "
                 "window, [reduction] search_window_s, reads the impact's)",
}

#: With ``peak_sign = 'declared'``, the opposite side's largest excursion must exceed the
#: declared side's by more than this factor to flag ``polarity`` [-]: a record of two lobes of
#: comparable size (a grain's contact acceleration under an impact: pushed down, then back up)
#: is read on its declared side without a flag; one whose declared side is less than half
#: the other looks like a sensor mounted the other way.
POLARITY_OPPOSITE_RATIO = 2.0

#: The first pulse has decayed once the envelope of the record (its largest |value| over a
#: trailing window of PULSE_ENVELOPE_WINDOWS first-pulse lengths) falls below this fraction
#: of the first pulse's peak [-]; a larger excursion after that is a separate event
#: (``late_peak``), one before it the pulse ringing on (``ringing``).
PULSE_DECAY_FRACTION = 0.5
#: The envelope's window, in lengths of the first pulse [-]: long enough to hold a whole period
#: of ringing at the pulse's own frequency, so that a zero crossing is not taken for a decay.
PULSE_ENVELOPE_WINDOWS = 4
#: A lab file whose whole record is shorter than this [s] cannot hold a quiet lead and an
#: impact's 0.1-1 ms pulse after it: where such a record also leaves no room for a baseline or
#: holds no impact, the message says that its time column may be in another unit than its
#: header says (seconds under 'Time (ms)' make a 70 ms record 0.07 ms long, sampled at 5e7 Hz).
SHORT_RECORD_S = 1e-3


@dataclass(frozen=True)
class ReductionParams:
    """Parameters of the reduction; every time in seconds.

    Windows given in seconds suit one sampling rate; each has a floor in samples so that a
    record at a low rate (a strong-motion record at 100 Hz) still gets a window of enough
    samples: the length used is the larger of the two.

    Attributes
    ----------
    onset_method : {'threshold', 'stalta'}
        ``threshold``: the first sample that departs from the pre-event level by more than
        ``onset_threshold_sigma`` robust standard deviations of the pre-event noise (see
        :func:`leading_noise`). ``stalta``: the first sample where the classic STA/LTA ratio
        of the squared signal exceeds ``stalta_on`` (ObsPy's ``classic_sta_lta``); it
        triggers later than the true onset. ``origin``: the impact begins at the record's time
        0 (a trigger, or a simulated shot that knows when its projectile touches): the onset
        is the first sample at t >= 0 and is not searched, so a pulse too weak to stand above
        the noise is read where it is (flagged ``low_snr``) instead of a later, larger event
        being taken for it.
    onset_threshold_sigma : float
        Threshold in units of the robust pre-event noise [-].
    lead_fraction : float
        The noise is first estimated on the leading segment before the record reaches this
        fraction of its largest excursion, then on the samples before the first departure
        (iterated until the onset no longer moves) [-].
    sta_s, lta_s : float
        STA and LTA window lengths [s].
    stalta_on : float
        STA/LTA trigger ratio [-].
    baseline_window_s : float
        Longest pre-event baseline window [s]; the window is the pre-event segment up to this
        length (or ``baseline_window_samples``, whichever is longer).
    baseline_window_samples : int
        Floor of the longest window in samples [-] (200: at 100 Hz, 2 s).
    baseline_gap_s : float
        Gap between the end of the baseline window and the onset [s] ...
    baseline_gap_samples : int
        ... at least this many samples [-].
    baseline_min_s : float
        A window shorter than this [s] ...
    baseline_min_samples : int
        ... or than this many samples is flagged ``no_baseline_room`` [-].
    baseline_mode : {'mean', 'linear'}
        Remove the window's mean, or its least-squares line extrapolated over the record.
    search_window_s : float or None
        alpha_peak is searched in [onset, onset + search_window_s]; None (the default): to the
        end of the record [s]. A largest excursion after the first pulse is flagged
        ``ringing``, or ``late_peak`` when the first pulse had decayed before it.
    pulse_window_s : float or None
        The impact's pulse lasts this long from the onset [s]: its peak is the first pulse's
        (``first_pulse_mps2``). None (the default): the first pulse ends where the record
        first crosses the baseline against the sign of its departure at the onset.
    pulse_window_samples : int
        Floor of the pulse window in samples [-].
    lowpass_hz : float or None
        Zero-phase 4-pole Butterworth low-pass before picking (ObsPy ``lowpass``) [Hz].
    refine_peak : bool
        Sub-sample refinement of the peak value and time: a least-squares parabola over the
        top of the pulse (see :func:`pick_peak`).
    min_snr : float
        Below this alpha_peak / noise the result is flagged ``low_snr`` [-].
    min_pulse_samples : int
        In heavy-tailed noise an impact is a pulse, not a sample: where samples above the
        noise's 6 sigma lie scattered long before the event (:data:`HEAVY_TAIL_SPIKES` of them
        more than :data:`EVENT_LEAD_SAMPLES` before it), the onset is the first run of this
        many consecutive samples above the threshold, and a record without one is rejected;
        in Gaussian-like noise, and with 1, the first sample above it (the rule before). Heavy-tailed noise
        (Student-t, 2 degrees of freedom, at the paper's 6 mm/s2) put one sample above 8 sigma
        in most records and was taken for an impact.
    min_pulse_s : float
        The shortest impact pulse the sensor records [s] (0.1 ms: the paper's pulses last
        0.1-1 ms, set by the projectile's contact with the layer, see :mod:`labkit.synth`).
        An impact is a pulse, not a sample: where the rate resolves it, the record's largest
        excursion, and the onset, must stay above half their own height for at least
        :data:`PULSE_WIDTH_FRACTION` of it (a half-sine's width at half height is 2/3 of its
        duration; a third leaves room for the noise and the sampling's phase), 2 samples at
        50 kS/s. A lone sample is a spike of the noise or the recorder: a record whose
        largest excursion is one is rejected, and a lone sample is no onset. 0: no such
        test; none either where the shortest pulse spans fewer than
        :data:`PULSE_MIN_SAMPLES` samples (below 40 kS/s at 0.1 ms).
    expected_polarity : int
        -1 (negative spike, the paper), +1, or 0 for no check.
    peak_sign : {'largest', 'declared'}
        ``largest`` (default): alpha_peak is the largest excursion of either sign, flagged
        ``polarity`` when its sign is not the expected one. ``declared``: alpha_peak is the
        largest excursion on the expected polarity's side (a record of two lobes of
        comparable size, as a grain's contact acceleration under an impact is, read on one
        side); the other side's largest excursion is kept (``opposite_peak_mps2``) and
        flagged ``polarity`` only when it exceeds the declared one by more than
        :data:`POLARITY_OPPOSITE_RATIO` (a sensor mounted the other way). Needs an expected
        polarity.
    clip_level_mps2 : float or None
        Full scale of the recorder [m/s2]; None: detect flat runs at the record's extremes.
    min_clip_run : int
        Consecutive samples at an extreme value that count as clipping.
    """

    onset_method: str = "threshold"
    onset_threshold_sigma: float = 8.0
    lead_fraction: float = 0.2
    sta_s: float = 0.2e-3
    lta_s: float = 5e-3
    stalta_on: float = 5.0
    baseline_window_s: float = 5e-3
    baseline_window_samples: int = 200
    baseline_gap_s: float = 0.2e-3
    baseline_gap_samples: int = 2
    baseline_min_s: float = 1e-3
    baseline_min_samples: int = 50
    baseline_mode: str = "mean"
    search_window_s: float | None = None
    pulse_window_s: float | None = None
    pulse_window_samples: int = 3
    lowpass_hz: float | None = None
    refine_peak: bool = True
    min_snr: float = 10.0
    min_pulse_samples: int = 3
    min_pulse_s: float = 1e-4
    expected_polarity: int = -1
    peak_sign: str = "largest"
    clip_level_mps2: float | None = None
    min_clip_run: int = 3

    def __post_init__(self):
        if self.onset_method not in ONSET_METHODS:
            raise ValueError(f"onset_method: expected one of {', '.join(ONSET_METHODS)}, "
                             f"got {self.onset_method!r}")
        if self.baseline_mode not in ("mean", "linear"):
            raise ValueError(f"baseline_mode: expected 'mean' or 'linear', "
                             f"got {self.baseline_mode!r}")
        if self.expected_polarity not in (-1, 0, 1):
            raise ValueError("expected_polarity: expected -1, 0 or 1")
        if self.peak_sign not in ("largest", "declared"):
            raise ValueError(f"peak_sign: expected 'largest' or 'declared', "
                             f"got {self.peak_sign!r}")
        if self.peak_sign == "declared" and not self.expected_polarity:
            raise ValueError("peak_sign = 'declared' needs a polarity (negative or positive) "
                             "to read the peak on")
        for name in ("onset_threshold_sigma", "baseline_window_s", "baseline_min_s", "sta_s",
                     "lta_s", "stalta_on"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}: expected > 0, got {getattr(self, name)!r}")
        if not 0 < self.lead_fraction < 1:
            raise ValueError(f"lead_fraction: expected in (0, 1), got {self.lead_fraction!r}")
        for name in ("baseline_window_samples", "baseline_gap_samples", "baseline_min_samples",
                     "pulse_window_samples", "min_pulse_samples"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 0:
                raise ValueError(f"{name}: expected an integer >= 0, got {v!r}")
        if not (math.isfinite(self.min_pulse_s) and self.min_pulse_s >= 0):
            raise ValueError(f"min_pulse_s: expected a finite number >= 0 [s], "
                             f"got {self.min_pulse_s!r}")
        for name in ("search_window_s", "pulse_window_s"):
            v = getattr(self, name)
            if v is not None and not v > 0:
                raise ValueError(f"{name}: expected > 0 or None, got {v!r}")

    def replace(self, **kw) -> ReductionParams:
        """A copy with some fields changed."""
        return dataclasses.replace(self, **kw)

    def samples(self, seconds: float, floor: int, fs: float) -> int:
        """A window of ``seconds`` [s] at ``fs`` [Hz] in samples, at least ``floor``."""
        return max(int(round(seconds * fs)), int(floor))


@dataclass(frozen=True)
class PeakResult:
    """The reduction of one shot.

    Times are on the file's own axis [s] (``time_origin_s`` + index / sampling rate).
    """

    alpha_peak_mps2: float  # magnitude of the largest excursion from the baseline [m/s2]
    t_peak_s: float  # time of it [s]
    onset_s: float  # detected impact onset [s]
    baseline_mps2: float  # baseline removed (value at the onset for 'linear') [m/s2]
    noise_rms_mps2: float  # rms of the baseline window after removal [m/s2]
    snr: float  # alpha_peak / noise [-]
    polarity: int  # sign of the peak excursion: -1 or +1
    flags: tuple[str, ...] = ()
    i_onset: int = 0
    i_peak: int = 0
    baseline_window_s: tuple[float, float] = (0.0, 0.0)
    baseline_slope_mps3: float = 0.0
    sampling_rate_hz: float = 0.0
    extra: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        """The JSON form printed by ``labkit pick --json``."""
        return {
            "alpha_peak_mps2": self.alpha_peak_mps2, "t_peak_s": self.t_peak_s,
            "onset_s": self.onset_s, "baseline_mps2": self.baseline_mps2,
            "noise_rms_mps2": self.noise_rms_mps2, "snr": self.snr,
            "polarity": "negative" if self.polarity < 0 else "positive",
            "flags": list(self.flags),
            "baseline_window_s": list(self.baseline_window_s),
            "sampling_rate_hz": self.sampling_rate_hz,
            "first_pulse_mps2": self.extra.get("first_pulse_mps2"),
            "late_excursion_mps2": self.extra.get("late_excursion_mps2"),
            "late_excursion_s": self.extra.get("late_excursion_s"),
            "refinement": self.extra.get("refinement"),
        }


def _median(x: np.ndarray) -> float:
    """Median of a finite 1-D array (np.median's dispatch costs ~50 us even on short arrays)."""
    n = len(x)
    lo, hi = (n - 1) // 2, n // 2
    s = np.sort(x) if n <= 4096 else np.partition(x, (lo, hi))
    return 0.5 * (float(s[lo]) + float(s[hi]))


def robust_noise(x: np.ndarray) -> tuple[float, float]:
    """Median and robust standard deviation (1.4826 MAD) of ``x`` [same unit as x]."""
    med = _median(x)
    return med, float(MAD_TO_SIGMA * _median(np.abs(x - med)))


#: Fewest samples a noise estimate is made from.
MIN_NOISE_SAMPLES = 16
#: Iterations of the leading-segment noise estimate (it converges in 1-3 on every record seen).
MAX_NOISE_ITERATIONS = 8


def leading_noise(x: np.ndarray, fs: float, params: ReductionParams = ReductionParams()):
    """Pre-event level and noise of a record, and the first departure from them.

    1. The leading segment: the samples before the record first reaches ``lead_fraction``
       of its largest excursion (from a rough median); its median b0 and robust sigma s0
       (1.4826 MAD) are a first estimate.
    2. The first departure i1: the first sample with |x - b0| > ``onset_threshold_sigma`` s0.
    3. b0, s0 again from the samples before i1 (less the baseline gap), until i1 no longer
       moves. So the noise comes from the quiet part only, even on a record whose motion
       builds up for a long time before its peak.

    Parameters
    ----------
    x : ndarray
        Samples [m/s2], finite.
    fs : float
        Sampling rate [Hz].
    params : ReductionParams

    Returns
    -------
    (b0, s0, i1, i_max) : (float [m/s2], float [m/s2], int, int)
        i_max: index of the largest excursion.

    Raises
    ------
    ReductionError
        No excursion stands above the noise, or no quiet samples before it.
    """
    x = np.asarray(x, dtype=np.float64)
    med = _median(x[:: max(1, len(x) // 1024)])  # rough level, from a subsample
    dev = np.abs(x - med)
    i_max = int(np.argmax(dev))
    i_lead = int(np.argmax(dev > params.lead_fraction * dev[i_max]))
    gap = params.samples(params.baseline_gap_s, params.baseline_gap_samples, fs)
    seg = x[:i_lead] if i_lead >= MIN_NOISE_SAMPLES else x[:max(MIN_NOISE_SAMPLES, len(x) // 10)]
    b0, s0 = robust_noise(seg)
    i1 = -1
    for _ in range(MAX_NOISE_ITERATIONS):
        if s0 == 0.0:
            s0 = float(np.std(seg)) or np.finfo(float).tiny
        # the largest excursion from the pre-event level (the rough median of the whole
        # record is another level where most of it has stepped away)
        i_max = int(np.argmax(np.abs(x - b0)))
        height = abs(x[i_max] - b0) / s0
        if height < params.onset_threshold_sigma:
            raise ReductionError(f"no impact found: the largest excursion is {height:.1f} sigma "
                                 f"of the pre-event noise (threshold "
                                 f"{params.onset_threshold_sigma})")
        above = np.abs(x[: i_max + 1] - b0) > params.onset_threshold_sigma * s0
        i_new = int(np.argmax(above))
        if i_new == i1:
            break
        i1 = i_new
        stop = i1 - gap
        if stop < MIN_NOISE_SAMPLES:
            break  # too few quiet samples to do better (the baseline will say so)
        seg = x[:stop]
        b0, s0 = robust_noise(seg)
    k = params.min_pulse_samples
    if k > 1:
        i1, b0, s0 = _pulse_onset(x, i1, i_max, b0, s0, k, gap, params.onset_threshold_sigma)
    n_wide = pulse_width_samples(params.min_pulse_s, fs)
    if n_wide > 1:
        i1 = _wide_onset(x, i1, i_max, b0, s0, n_wide, params, fs)
    return b0, s0, i1, i_max


#: The fraction of the shortest pulse (ReductionParams.min_pulse_s) an excursion must stay
#: above half its own height to be a pulse [-]: a half-sine's width at half height is 2/3 of
#: its duration; half of that leaves room for the noise on its flanks and the sampling's phase.
PULSE_WIDTH_FRACTION = 1.0 / 3.0


#: The width test applies where the shortest pulse spans at least this many samples [-] (40
#: kS/s at 0.1 ms): at 31 kS/s, where it spans 3.1, the sampled flanks of such a pulse lie near
#: half its height and the noise took both below in 13 of 400 at 12 sigma (none from 35 kS/s;
#: measured, and found first by tests/test_heavy_tails.py's hypothesis test).
PULSE_MIN_SAMPLES = 4.0


def pulse_width_samples(min_pulse_s: float, fs: float) -> int:
    """Fewest samples above half its height an excursion must hold to be a pulse at ``fs``
    [Hz], for pulses of at least ``min_pulse_s`` [s]; 1 (no test) where the rate does not
    resolve them (fewer than :data:`PULSE_MIN_SAMPLES` samples in the shortest pulse)."""
    if min_pulse_s * fs < PULSE_MIN_SAMPLES:
        return 1
    return int(math.ceil(PULSE_WIDTH_FRACTION * min_pulse_s * fs - 1e-9))  # >= 2 here


def half_height_width(dev: np.ndarray, i: int) -> int:
    """Samples in the run around ``i`` where ``dev`` (the excursion's magnitude, >= 0)
    exceeds half of ``dev[i]`` [-]."""
    half = 0.5 * dev[i]
    lo = i
    while lo > 0 and dev[lo - 1] > half:
        lo -= 1
    hi = i
    while hi + 1 < len(dev) and dev[hi + 1] > half:
        hi += 1
    return hi - lo + 1


def _wide_onset(x, i1, i_max, b0, s0, n_wide, params, fs):
    """The largest excursion must be a pulse (``n_wide`` samples above half its height);
    the onset is the first sample above the threshold that is not a lone spike (its own run
    above half its height at least ``n_wide`` long, or part of the pulse that follows it)."""
    dev = np.abs(x - b0)
    width = half_height_width(dev, i_max)
    if width < n_wide:
        raise ReductionError(
            f"no impact found: the largest excursion ({dev[i_max] / s0:.1f} sigma of the "
            f"pre-event noise, sample {i_max}) is {width} sample wide at half its height, and "
            f"an impact's pulse (at least {params.min_pulse_s * 1e3:g} ms, [reduction] "
            f"min_pulse_s) is at least {n_wide} samples at {fs:g} Hz: a spike of the noise "
            "or of the recorder, not an impact")
    above = np.nonzero(dev[i1:i_max + 1] > params.onset_threshold_sigma * s0)[0] + i1
    for i in above:  # i_max is among them, and wide
        if half_height_width(dev, int(i)) >= n_wide:
            return int(i)
    return i_max


#: Samples above the onset threshold more than this many samples before the first pulse (a
#: run of ``min_pulse_samples`` above it) are not part of its arrival [-]: two or more of
#: them mark heavy-tailed noise. An emergent arrival (a strong-motion record's first swings,
#: 0.5 s at 100 Hz before its first such run on the K-NET test record) lies within it.
EVENT_LEAD_SAMPLES = 100
#: Samples beyond HEAVY_TAIL_SIGMA robust sigmas before the arrival that mark the noise as
#: heavy-tailed: Gaussian noise puts 2e-9 of its samples beyond 6 sigma, Student-t noise of 5
#: and 2 degrees of freedom ~1e-3 and ~1e-2; the quiet leads of the public records none.
HEAVY_TAIL_SPIKES = 2
HEAVY_TAIL_SIGMA = 6.0


def _pulse_onset(x, i1, i_max, b0, s0, k, gap, sigma):
    """In heavy-tailed noise the onset is the first pulse's: the first run of k consecutive
    samples above ``sigma`` s0 (lone samples of the noise above it start nothing), with the
    noise measured again before it. Noise is heavy-tailed where at least
    :data:`HEAVY_TAIL_SPIKES` samples beyond :data:`HEAVY_TAIL_SIGMA` s0 lie more than
    :data:`EVENT_LEAD_SAMPLES` before that run (or before the largest excursion, without a
    run); elsewhere the onset ``i1`` stands (one sample above 8 sigma of Gaussian noise is an
    event). Returns (onset, b0, s0); raises when heavy-tailed noise holds no pulse."""
    dev = np.abs(x - b0)
    over = dev > sigma * s0
    run = np.convolve(over.astype(np.int32), np.ones(k, np.int32), "valid") == k
    j = int(np.argmax(run)) if run.any() else None
    cut = max(0, (j if j is not None else i_max) - EVENT_LEAD_SAMPLES)
    n_far = int(np.count_nonzero(dev[:cut] > HEAVY_TAIL_SIGMA * s0))
    if n_far < HEAVY_TAIL_SPIKES:
        return i1, b0, s0
    if j is None or j > i_max:
        raise ReductionError(
            f"no impact found: {int(over.sum())} lone samples above {sigma:g} sigma of the "
            f"pre-event noise and none of them a pulse ({k} samples in a row): heavy-tailed "
            "noise, not an impact")
    if j - gap >= MIN_NOISE_SAMPLES:
        b0, s0 = robust_noise(x[: j - gap])
    return j, b0, s0


def detect_onset(x: np.ndarray, fs: float, params: ReductionParams = ReductionParams()) -> int:
    """Index of the first sample of the impact: the first departure from the pre-event noise.

    Parameters
    ----------
    x : ndarray
        Samples [m/s2], finite.
    fs : float
        Sampling rate [Hz].
    params : ReductionParams
        ``onset_method`` and its thresholds (see :func:`leading_noise`).

    Raises
    ------
    ReductionError
        When no excursion stands above the noise.
    """
    x = np.asarray(x, dtype=np.float64)
    b0, _, i1, i_max = leading_noise(x, fs, params)
    if params.onset_method == "threshold":
        return i1
    nsta = max(1, int(round(params.sta_s * fs)))
    nlta = max(nsta + 1, int(round(params.lta_s * fs)))
    if len(x) <= nlta:
        raise ReductionError(f"record of {len(x)} samples shorter than the LTA window "
                             f"({nlta} samples)")
    from obspy.signal.trigger import classic_sta_lta  # scipy.signal: 1 s to import, on use

    ratio = classic_sta_lta(x - b0, nsta, nlta)
    above = np.nonzero(ratio[: i_max + 1] > params.stalta_on)[0]
    if above.size == 0:
        raise ReductionError(f"no impact found: STA/LTA never exceeds {params.stalta_on}")
    return int(above[0])


def fit_baseline(x: np.ndarray, fs: float, i_onset: int,
                 params: ReductionParams = ReductionParams()):
    """Baseline of the pre-event window ending a gap before the onset.

    The window is the pre-event segment [onset - gap - L, onset - gap), as long as the record
    allows up to L = max(``baseline_window_s`` fs, ``baseline_window_samples``) samples; the
    gap is max(``baseline_gap_s`` fs, ``baseline_gap_samples``).

    Returns
    -------
    baseline : ndarray
        Baseline at every sample [m/s2] (constant for 'mean').
    noise_rms : float
        rms of the window after removal [m/s2].
    window : (int, int)
        Sample indices [start, stop) of the window.
    slope : float
        Slope of the linear baseline [m/s3] (0 for 'mean').
    short : bool
        True when the window is shorter than max(``baseline_min_s`` fs,
        ``baseline_min_samples``).
    """
    gap = params.samples(params.baseline_gap_s, params.baseline_gap_samples, fs)
    nwin = max(2, params.samples(params.baseline_window_s, params.baseline_window_samples, fs))
    stop = max(0, i_onset - gap)
    start = max(0, stop - nwin)
    if stop - start < 2:
        raise ReductionError(f"no room for a baseline: the onset is at sample {i_onset}, "
                             f"{i_onset / fs * 1e3:.3f} ms after the start of the record")
    short = (stop - start) < min(nwin, params.samples(params.baseline_min_s,
                                                      params.baseline_min_samples, fs))
    w = x[start:stop]
    n = np.arange(len(x), dtype=np.float64)
    if params.baseline_mode == "linear":
        slope_per_sample, intercept = np.polyfit(n[start:stop], w, 1)
        baseline = intercept + slope_per_sample * n
        slope = slope_per_sample * fs
    else:
        baseline = np.full(len(x), float(np.mean(w)))
        slope = 0.0
    resid = w - baseline[start:stop]
    return baseline, float(np.sqrt(np.mean(resid**2))), (start, stop), float(slope), bool(short)


def first_pulse(y: np.ndarray, i_onset: int) -> tuple[int, float]:
    """End (exclusive) and largest abs(y) of the first pulse after the onset: the samples from the
    onset until y (baseline removed) first crosses zero against the sign of its departure."""
    if i_onset >= len(y):
        return i_onset, 0.0
    s = 1.0 if y[i_onset] >= 0 else -1.0
    back = s * y[i_onset:] <= 0
    end = i_onset + (int(np.argmax(back)) if back.any() else len(back))
    return end, float(np.max(np.abs(y[i_onset:max(end, i_onset + 1)])))


def trailing_max(a: np.ndarray, n: int) -> np.ndarray:
    """out[i] = max(a[max(0, i - n + 1) : i + 1]): the running maximum over the trailing ``n``
    samples, in O(len(a)) (van Herk / Gil-Werman: prefix and suffix maxima in blocks of n).
    The same as scipy.ndimage.maximum_filter1d(a, n, origin=(n - 1) // 2, mode="nearest")
    (tests/test_startup.py), without importing scipy.ndimage into a one-record command."""
    a = np.asarray(a, dtype=float)
    m = len(a)
    if m == 0 or n <= 1:
        return a.copy()
    n_blocks = -(-(m + n - 1) // n)
    p = np.full(n_blocks * n, -np.inf)
    p[n - 1:n - 1 + m] = a
    blocks = p.reshape(n_blocks, n)
    prefix = np.maximum.accumulate(blocks, axis=1).ravel()
    suffix = np.maximum.accumulate(blocks[:, ::-1], axis=1)[:, ::-1].ravel()
    # the window of out[i] is p[i : i + n]: the suffix of one block and the prefix of the next
    return np.maximum(suffix[:m], prefix[n - 1:n - 1 + m])


def pulse_decay(y: np.ndarray, i_onset: int, pulse_end: int, pulse_max: float) -> int | None:
    """Index where the first pulse has decayed: the first sample from ``pulse_end`` on where
    the record's envelope (the largest abs(y) over the trailing PULSE_ENVELOPE_WINDOWS pulse
    lengths) is below PULSE_DECAY_FRACTION of the first pulse's peak ``pulse_max``; None if it
    never is (the record rings on, or builds up, to its end)."""
    n_env = max(2, PULSE_ENVELOPE_WINDOWS * (pulse_end - i_onset))
    tail = np.abs(y[max(0, pulse_end - n_env + 1):])
    if not len(tail) or not pulse_max > 0:
        return None
    env = trailing_max(tail, n_env)
    env = env[min(len(env), pulse_end - max(0, pulse_end - n_env + 1)):]
    below = np.nonzero(env < PULSE_DECAY_FRACTION * pulse_max)[0]
    return int(pulse_end + below[0]) if below.size else None


def _quadratic_fit(x: np.ndarray, y: np.ndarray):
    """Least-squares a x^2 + b x + c through (x, y), by the normal equations (small n)."""
    x2 = x * x
    m = np.array([[np.dot(x2, x2), np.dot(x2, x), x2.sum()],
                  [np.dot(x2, x), x2.sum(), x.sum()],
                  [x2.sum(), x.sum(), float(len(x))]])
    rhs = np.array([np.dot(x2, y), np.dot(x, y), y.sum()])
    return np.linalg.solve(m, rhs)


def pick_peak(y: np.ndarray, i_start: int, i_stop: int, refine: bool = True,
              top_fraction: float = 0.9, max_half_width: int = 25, min_top_samples: int = 5,
              info: dict | None = None, sign: int = 0):
    """Largest excursion of ``y`` (baseline removed) in [i_start, i_stop); with ``sign`` +1 or
    -1, the largest on that side (the maximum of sign * y).

    Returns (index, sub-sample offset in samples, signed value).

    With ``refine``, a parabola is fitted by least squares to the samples around the maximum
    of abs(y) that stay above ``top_fraction`` of it (at most ``max_half_width`` on each side):
    its vertex gives the offset and the value. Averaging over the top of the pulse cuts the
    noise on alpha_peak by about the square root of the number of samples there. A top of
    fewer than 5 samples is not resolved: the sample value is kept
    (a three-point parabola through a noisy, coarsely sampled top, as in a 100 Hz
    strong-motion record, adds more than it corrects: +0.25 % on the K-NET test record,
    +0.7 % on a 250 Hz K2 record). ``min_top_samples`` <= 3 falls back to the parabola
    through the three samples around the maximum instead.
    ``info`` (a dict), when given, receives ``refinement``: what was done.
    """
    seg = np.abs(y[i_start:i_stop]) if not sign else sign * y[i_start:i_stop]
    i = i_start + int(np.argmax(seg))
    value = float(y[i])
    info = {} if info is None else info
    info["refinement"] = "none (not asked)"
    first, last = max(0, i_start), min(len(y), i_stop) - 1  # the search window's samples
    if not refine or not first < i < last:
        if refine:
            info["refinement"] = ("none (peak at the end of the record)"
                                  if not 0 < i < len(y) - 1 else
                                  "none (peak at the edge of the search window: the record "
                                  "beyond it is not read)")
        return i, 0.0, value
    s = 1.0 if value >= 0 else -1.0
    top = s * value * top_fraction
    lo = i
    while lo - 1 >= max(first, i - max_half_width) and s * y[lo - 1] >= top:
        lo -= 1
    hi = i
    while hi + 1 <= min(last, i + max_half_width) and s * y[hi + 1] >= top:
        hi += 1
    n_top = hi - lo + 1
    if n_top >= 5:
        a, b, c = _quadratic_fit(np.arange(lo - i, hi - i + 1, dtype=np.float64),
                                 s * y[lo:hi + 1])
        if a < 0:
            xv = -b / (2.0 * a)
            if lo - i <= xv <= hi - i:
                info["refinement"] = f"least-squares parabola over {n_top} samples"
                return i, float(xv), s * float(c - b * b / (4.0 * a))
    if min_top_samples > 3:
        info["refinement"] = (f"none: the top of the pulse spans {n_top} sample(s), fewer than "
                              "5")
        return i, 0.0, value
    a, b, c = s * y[i - 1], s * y[i], s * y[i + 1]
    denom = a - 2.0 * b + c
    offset = 0.0
    info["refinement"] = "three-point parabola"
    if denom < 0:
        offset = float(np.clip(0.5 * (a - c) / denom, -0.5, 0.5))
        value = s * float(b - 0.25 * (a - c) * offset)
    return i, offset, value


#: The post-event level: the median of the record's last POST_LEVEL_FRACTION (baseline
#: removed), once the first pulse is over [-]. It has stepped where it lies more than
#: STEP_SIGMA noise sigmas and STEP_FRACTION of the first pulse's peak from the baseline.
POST_LEVEL_FRACTION = 0.1
STEP_SIGMA = 8.0
STEP_FRACTION = 0.2


def post_event_level(y: np.ndarray, pulse_end: int, noise: float, pulse_max: float):
    """The level the record (baseline removed) settles at after the event [m/s2] where it has
    stepped away from the baseline (:data:`STEP_SIGMA`, :data:`STEP_FRACTION`), else None (no
    step, or no record after the first pulse to tell)."""
    n_tail = max(MIN_NOISE_SAMPLES, int(POST_LEVEL_FRACTION * len(y)))
    if len(y) - n_tail < pulse_end:
        return None
    level = _median(y[-n_tail:])
    if abs(level) > STEP_SIGMA * noise and abs(level) > STEP_FRACTION * pulse_max:
        return float(level)
    return None


def clipped_samples(x: np.ndarray, clip_level: float | None = None, min_run: int = 3) -> int:
    """Number of samples that look saturated.

    With ``clip_level`` [same unit as x]: samples with abs(x) >= clip_level. Without: samples in
    runs of at least ``min_run`` consecutive equal values at the record's maximum or minimum.
    """
    if clip_level is not None:
        return int(np.count_nonzero(np.abs(x) >= clip_level))
    count = 0
    for extreme in (np.max(x), np.min(x)):
        at = x == extreme
        if np.count_nonzero(at) < min_run:
            continue
        # lengths of runs of True
        edges = np.diff(np.concatenate(([0], at.view(np.int8), [0])))
        starts, stops = np.nonzero(edges == 1)[0], np.nonzero(edges == -1)[0]
        runs = stops - starts
        count += int(runs[runs >= min_run].sum())
    return count


def reduce_samples(x: np.ndarray, fs: float, time_origin_s: float = 0.0,
                   params: ReductionParams = ReductionParams()) -> PeakResult:
    """Onset, baseline and alpha_peak of one record.

    Parameters
    ----------
    x : ndarray
        Acceleration samples [m/s2].
    fs : float
        Sampling rate [Hz].
    time_origin_s : float
        Time of sample 0 [s].
    params : ReductionParams
        Reduction parameters.

    Returns
    -------
    PeakResult

    Raises
    ------
    ReductionError
        Non-finite samples, no impact above the noise, no samples before the onset.
    """
    x = np.asarray(x, dtype=np.float64)
    if x.ndim != 1 or len(x) < 16:
        raise ReductionError(f"expected a 1-D record of at least 16 samples, got shape {x.shape}")
    if not fs > 0:
        raise ReductionError(f"sampling rate must be > 0 Hz, got {fs}")
    bad = ~np.isfinite(x)
    if bad.any():
        k = int(np.argmax(bad))
        raise ReductionError(f"{int(bad.sum())} non-finite (NaN or inf) samples, the first at "
                             f"sample {k} (t = {time_origin_s + k / fs:.6g} s)", sample=k)
    huge = np.abs(x) > SAMPLE_LIMIT_MPS2
    if huge.any():
        k = int(np.argmax(huge))
        raise ReductionError(f"{int(huge.sum())} samples beyond {SAMPLE_LIMIT_MPS2:g} m/s2 (the "
                             f"first at sample {k}, t = {time_origin_s + k / fs:.6g} s: "
                             f"{x[k]:.4g} m/s2), past any accelerometer's range: a unit or "
                             "scale slip, or an overflow sentinel", sample=k)
    flags = []
    if params.onset_method == "origin":
        i_on = int(math.ceil(-time_origin_s * fs - 1e-9))  # the first sample at t >= 0
        if not 0 < i_on < len(x):
            raise ReductionError(
                f"onset_method 'origin': the record's time 0 (the impact, by this method) lies "
                f"outside it or at its first sample (it runs from {time_origin_s:.6g} to "
                f"{time_origin_s + (len(x) - 1) / fs:.6g} s): give samples before the impact, or "
                "another onset_method")
    else:
        i_on = detect_onset(x, fs, params)
    baseline, noise, (w0, w1), slope, short = fit_baseline(x, fs, i_on, params)
    if short:
        flags.append("no_baseline_room")
    y = x - baseline
    if params.lowpass_hz is not None:
        from obspy.signal.filter import lowpass  # scipy.signal: imported only when asked for

        if not params.lowpass_hz < fs / 2:
            raise ReductionError(f"lowpass_hz = {params.lowpass_hz:g} Hz is at or above the "
                                 f"record's Nyquist frequency ({fs / 2:g} Hz, half its "
                                 f"{fs:g} Hz rate): a low-pass there removes nothing; give a "
                                 "lower one, or none")
        y = lowpass(y, params.lowpass_hz, fs, corners=4, zerophase=True)
    i_stop = len(y) if params.search_window_s is None else \
        min(len(y), i_on + max(1, int(round(params.search_window_s * fs))))
    if params.pulse_window_s is None:
        pulse_end, pulse_max = first_pulse(y, i_on)
    else:
        pulse_end = min(len(y), i_on + params.samples(params.pulse_window_s,
                                                      params.pulse_window_samples, fs))
        pulse_max = float(np.max(np.abs(y[i_on:max(pulse_end, i_on + 1)])))
    # the level after the event: a sensor that shifts, a layer that settles. Where it steps
    # away from the baseline, the record's largest excursion may be the new level's, not the
    # impact's: flagged, and without a declared search window the peak is read in the pulse
    step = post_event_level(y, pulse_end, noise, pulse_max)
    if step is not None:
        flags.append("baseline_step")
        if params.search_window_s is None:
            i_stop = max(pulse_end, i_on + 1)
    pinfo: dict = {} if step is None else {"post_event_level_mps2": step}
    declared = params.peak_sign == "declared"
    sign = params.expected_polarity if declared else 0
    i_pk, off, value = pick_peak(y, i_on, i_stop, refine=params.refine_peak, info=pinfo,
                                 sign=sign)
    alpha = abs(value)
    polarity = -1 if value < 0 else 1
    if declared:
        alpha = max(sign * value, 0.0)  # (no excursion on the declared side: 0)
        polarity = sign
        opposite = float(max(np.max(-sign * y[i_on:max(i_stop, i_on + 1)]), 0.0))
        pinfo["opposite_peak_mps2"] = opposite
        if opposite > POLARITY_OPPOSITE_RATIO * alpha:
            flags.append("polarity")
    elif params.expected_polarity and polarity != params.expected_polarity:
        flags.append("polarity")
    snr = alpha / noise if noise > 0 else float("inf")
    if snr < params.min_snr:
        flags.append("low_snr")
    i_decay = pulse_decay(y, i_on, pulse_end, pulse_max)
    late = {}
    if pulse_end < len(y):
        # the largest excursion after the first pulse anywhere in the record, and whether it
        # is a separate event (after the pulse decayed) larger than the pulse
        i_late = pulse_end + int(np.argmax(np.abs(y[pulse_end:])))
        if (i_decay is not None and i_late > i_decay
                and abs(y[i_late]) > pulse_max + 3.0 * noise):
            late = {"late_excursion_mps2": float(abs(y[i_late])),
                    "late_excursion_s": time_origin_s + i_late / fs,
                    "late_excursion_in_search": bool(i_late < i_stop)}
    if i_pk >= pulse_end and abs(y[i_pk]) > pulse_max + 3.0 * noise:
        decayed = i_decay is not None and i_decay < i_pk
        flags.append("late_peak" if decayed else "ringing")
    n_clip = clipped_samples(x, params.clip_level_mps2, params.min_clip_run)
    if n_clip:
        flags.append("clipped")
    return PeakResult(
        alpha_peak_mps2=alpha, t_peak_s=time_origin_s + (i_pk + off) / fs,
        onset_s=time_origin_s + i_on / fs, baseline_mps2=float(baseline[i_on]),
        noise_rms_mps2=noise, snr=snr, polarity=polarity, flags=tuple(flags), i_onset=i_on,
        i_peak=i_pk, baseline_window_s=(time_origin_s + w0 / fs, time_origin_s + w1 / fs),
        baseline_slope_mps3=slope, sampling_rate_hz=fs,
        extra={"n_clipped": n_clip, "first_pulse_mps2": pulse_max, **pinfo,
               # the record the criteria read (labkit.model.criteria): baseline removed,
               # from the onset to the end of the search, the impact's side positive
               "pulse_mps2": polarity * y[i_on:max(i_stop, i_on + 1)],
               "first_pulse_end_s": time_origin_s + pulse_end / fs,
               "pulse_decay_s": None if i_decay is None else time_origin_s + i_decay / fs,
               **late},
    )


def params_from_setup(setup, overrides: dict | None = None) -> ReductionParams:
    """Reduction parameters for a campaign: its polarity, clip level and [reduction] table."""
    kw = dict(getattr(setup, "reduction", {}) or {})
    kw.update(overrides or {})
    kw.setdefault("expected_polarity", setup.polarity)
    if setup.clip_level_mps2 is not None:
        kw.setdefault("clip_level_mps2", setup.clip_level_mps2)
    return ReductionParams(**kw)


def _time_column_name(tr) -> str:
    """The name of a lab file's time column as its header gives it, for messages."""
    return (getattr(tr.stats, "labkit", None) or {}).get("time_name") or "the time column"


def _short_record_hint(tr, message: str) -> str:
    """Where a file's record leaves no room for a baseline or holds no impact (at the rate
    read from the file, no pulse is as wide as the shortest), and lasts less than
    :data:`SHORT_RECORD_S`, the likely cause: a time column in another unit than its header
    says."""
    fs = float(tr.stats.sampling_rate)
    duration = tr.stats.npts / fs
    if (not message.startswith(("no room for a baseline", "no impact found"))
            or duration >= SHORT_RECORD_S):
        return ""
    name = _time_column_name(tr)
    return (f"; the whole record is {duration * 1e3:.3g} ms long, sampled at {fs:.3g} Hz: a "
            f"shot's record holds milliseconds of quiet before its pulse, so {name!r} may hold "
            "values in another unit than it is read in (seconds under a 'ms' header make the "
            "record 1000x shorter): check its header's unit, or --time-unit / "
            "accelerometer.time_unit")


def reduce_trace(tr, params: ReductionParams = ReductionParams()) -> PeakResult:
    """Reduce an ObsPy Trace (samples in m/s2) and append the steps to ``tr.stats.processing``.

    The time origin is ``tr.stats.labkit.time_origin_s`` when present (lab CSVs), else 0 (the
    first sample).
    """
    labkit_stats = getattr(tr.stats, "labkit", None) or {}
    t0 = float(labkit_stats.get("time_origin_s", 0.0) or 0.0)
    try:
        res = reduce_samples(tr.data, tr.stats.sampling_rate, t0, params)
    except ReductionError as exc:
        source = labkit_stats.get("source")
        if source is None:
            raise
        line0 = labkit_stats.get("first_data_line")
        if exc.sample is not None and line0:  # a lab CSV: the line in the file
            raise InputError(source, str(exc), row=int(line0) + exc.sample,
                             field=labkit_stats.get("accel_name")) from None
        where = f"trace {tr.id}: " if tr.id.strip(".") else ""
        raise InputError(source, where + str(exc) + _short_record_hint(tr, str(exc))) from None
    record(tr,
        f"labkit.reduce.detect_onset(method={params.onset_method!r}, "
        f"threshold_sigma={params.onset_threshold_sigma}) -> onset_s={res.onset_s:.6g}")
    record(tr,
        f"labkit.reduce.fit_baseline(mode={params.baseline_mode!r}, "
        f"window_s=[{res.baseline_window_s[0]:.6g}, {res.baseline_window_s[1]:.6g}]) -> "
        f"baseline_mps2={res.baseline_mps2:.6g}, noise_rms_mps2={res.noise_rms_mps2:.3g}")
    record(tr,
        f"labkit.reduce.pick_peak(lowpass_hz={params.lowpass_hz}, refine={params.refine_peak}) "
        f"-> alpha_peak_mps2={res.alpha_peak_mps2:.6g} at t_peak_s={res.t_peak_s:.6g}, "
        f"flags={list(res.flags)}")
    return res
