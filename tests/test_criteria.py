"""The collapse criteria (labkit.model.criteria, issue 24) against closed forms and an
independent generator.

References:
- Newmark (1965), Geotechnique 15, 139: a rigid block under a rectangular pulse of height A
  and length t0 with yield acceleration a_y slides D = A t0^2 (A - a_y) / (2 a_y).
- The half-sine pulse: the closed-form slide of tests/independent_campaigns.py
  (half_sine_newmark: v(t) integrated analytically, the stop found by brentq), itself checked
  against scipy's solve_ivp with an event at rtol 1e-12 (agreement 3e-11, below).
- Arias (1970): I_a = pi / (2 g) int a^2 dt; a half-sine A sin(pi t / T) gives
  int a^2 dt = A^2 T / 2.
"""

import json
import math

import numpy as np
import pytest
from scipy import special
from scipy.integrate import solve_ivp

from labkit.cli import main
from labkit.model import (
    arias_intensity,
    compare_criteria,
    fit_criterion,
    fit_k_from_shots,
    impulse_above,
    newmark_displacement,
    pulse_features,
)
from labkit.model.block import collapse_margin
from labkit.model.criteria import (
    K_MAX,
    LEVEL_FRACTIONS,
    _criterion_nll,
    _demand,
    _invert,
    _log_ndtr,
    _stack,
)
from tests.independent_campaigns import G, criterion_campaign, half_sine_newmark

FS = 5e4  # the lab's sampling rate [Hz]


def _newmark_reference(a, dt, y, mu=1.0):
    """Plain-Python reference of the kernel (samples held over their intervals)."""
    v = d = 0.0
    for x in a:
        acc = mu * (x - y)
        if v > 0 or acc > 0:
            if v + acc * dt > 0:
                d += (2 * v + acc * dt) * dt / 2
                v += acc * dt
            else:
                d += v * v / (-2 * acc)
                v = 0.0
    return d


def _half_sine(A, T, length_s=0.02):
    t = np.arange(int(round(length_s * FS))) / FS
    return np.where(t < T, A * np.sin(np.pi * t / T), 0.0)


@pytest.mark.parametrize("A,ay,t0", [(10.0, 4.0, 1e-3), (3.0, 0.5, 0.3e-3), (1.0, 0.99, 2e-3)])
def test_rectangular_pulse_is_newmarks_closed_form(A, ay, t0):
    a = np.zeros(int(0.05 * FS))
    a[:int(round(t0 * FS))] = A
    d, vmax = newmark_displacement(a, 1 / FS, ay)
    # the held samples are the rectangle exactly: rounding only
    assert d == pytest.approx(A * t0**2 * (A - ay) / (2 * ay), rel=1e-12)
    assert vmax == pytest.approx((A - ay) * t0, rel=1e-12)
    assert d == pytest.approx(_newmark_reference(a, 1 / FS, ay), rel=1e-12)


def test_half_sine_closed_form_is_right():
    """The test's own reference against an ODE solver with an event (independent of both)."""
    A, T = 10.0, 1e-3
    for q in (0.05, 0.5, 0.95):  # q >= ~0.72: the block stops inside the pulse
        y = q * A
        t1 = T / math.pi * math.asin(q)

        def f(t, s, y=y):
            return [(A * math.sin(math.pi * t / T) if t < T else 0.0) - y, s[0]]

        def stop(t, s, t1=t1):
            return s[0] if t > t1 + 1e-12 else 1.0
        stop.terminal, stop.direction = True, -1
        r = solve_ivp(f, (t1, 50 * T), [0.0, 0.0], events=stop, rtol=1e-12, atol=1e-18,
                      max_step=T / 5000)
        assert half_sine_newmark(A, y, T) == pytest.approx(r.y[1, -1], rel=1e-9)


@pytest.mark.parametrize("T", [1e-3, 0.5e-3])
@pytest.mark.parametrize("q", [0.05, 0.2, 0.5, 0.8])
def test_half_sine_within_half_a_percent_at_50_kS_per_s(T, q):
    # measured: <= 0.19 % for these (1 ms: 50 samples, 0.5 ms: 25); held samples are first
    # order in dt / T, so a yield near the peak (q = 0.9 at 0.5 ms: 1.2 %) needs more samples
    A = 10.0
    d, _ = newmark_displacement(_half_sine(A, T), 1 / FS, q * A)
    assert d == pytest.approx(half_sine_newmark(A, q * A, T), rel=5e-3)


def test_displacement_monotone_in_k_and_zero_below_the_critical_level():
    rng = np.random.default_rng(3)
    a = _half_sine(8.0, 0.6e-3) + rng.normal(0, 6e-3, 1000)
    ks = np.linspace(0.01, 1.0, 60)
    d = [newmark_displacement(k * a, 1 / FS, 0.5, 2.5)[0] for k in ks]
    assert np.all(np.diff(d) >= 0) and d[-1] > 0
    peak = a.max()
    assert newmark_displacement(a, 1 / FS, peak)[0] == 0.0
    assert newmark_displacement(a, 1 / FS, peak * 1.0001)[0] == 0.0
    assert impulse_above(a, 1 / FS, peak) == 0.0
    # mu scales the slide exactly (D = mu x the mu = 1 slide)
    assert newmark_displacement(a, 1 / FS, 2.0, 2.5)[0] == pytest.approx(
        2.5 * newmark_displacement(a, 1 / FS, 2.0, 1.0)[0], rel=1e-12)


def test_impulse_and_arias_of_a_half_sine():
    A, T = 5.0, 1e-3
    a = _half_sine(A, T)
    # impulse above 0: 2 A T / pi; the samples' sum is the midpoint-free rectangle rule
    assert impulse_above(a, 1 / FS, 0.0) == pytest.approx(2 * A * T / math.pi, rel=1e-3)
    assert arias_intensity(a, 1 / FS) == pytest.approx(math.pi / (2 * G) * A**2 * T / 2,
                                                       rel=1e-3)


def test_impulse_table_is_impulse_above_at_every_level():
    """pulse_features' impulse table (samples sorted once, cumulative sums) against
    impulse_above level by level on a noisy half-sine (the plain sum of clipped samples): 1e-12
    relative; with ties (a clipped top) and a level above every sample too."""
    from labkit.model.criteria import _impulse_table

    rng = np.random.default_rng(11)
    a = _half_sine(6.0, 0.4e-3) + rng.normal(0, 6e-3, 1000)
    f = pulse_features(a, FS)
    ref = [impulse_above(a, 1 / FS, u) for u in LEVEL_FRACTIONS * f.peak_mps2]
    np.testing.assert_allclose(f.impulse_mps, ref, rtol=1e-12, atol=0)
    b = np.minimum(a, 4.0)  # a flat, clipped top: many samples equal
    lv = np.array([0.0, 1.0, 3.999, 4.0, 4.5])
    np.testing.assert_allclose(_impulse_table(b, 1 / FS, lv),
                               [impulse_above(b, 1 / FS, u) for u in lv], rtol=1e-12, atol=0)


def test_table_inversion_against_brute_force():
    """The level at which the tabulated slide equals a target, against bisection on the
    kernel itself: within the table's spacing (7.5 % in level)."""
    rng = np.random.default_rng(5)
    a = _half_sine(6.0, 0.4e-3) + rng.normal(0, 6e-3, 1000)
    f = pulse_features(a, FS)
    for target in (1e-9, 1e-8, 1e-7):
        lvl = _invert(f.newmark_m[None, :], LEVEL_FRACTIONS, np.array([target]))[0]
        lo, hi = 1e-4, f.peak_mps2
        for _ in range(60):
            mid = math.sqrt(lo * hi)
            lo, hi = (mid, hi) if newmark_displacement(a, 1 / FS, mid)[0] > target else (lo, mid)
        assert lvl * f.peak_mps2 == pytest.approx(lo, rel=0.02)


def _features(alpha, tau, rng, noise=6e-3):
    t = np.arange(int(5e-3 * FS)) / FS
    return [pulse_features(np.where(t < T, a * np.sin(np.pi * t / T), 0.0)
                           + rng.normal(0, noise, t.size), FS) for a, T in zip(alpha, tau, strict=True)]


def test_log_ndtr_is_scipys():
    """The compiled log Phi(z) against scipy.special.log_ndtr (Cephes' ndtr and its
    asymptotic series) over z = -1e4 .. 40, through both switches (0, -20): 1e-13 relative
    (measured: at most 5.7e-14 apart, where erfc's tail is ~1e-114, z = 22.6)."""
    z = np.concatenate([np.linspace(-40, 40, 20001), -np.geomspace(1, 1e4, 2001),
                        np.nextafter(np.array([0.0, -20.0]), [np.inf, -np.inf]),
                        np.array([0.0, -20.0])])
    ours = np.array([_log_ndtr(v) for v in z])
    ref = special.log_ndtr(z)
    # (from z = 37.7 scipy returns -0.0 where the tail's log is a subnormal number)
    assert np.all(np.abs(ours - ref) <= 1e-13 * np.abs(ref) + 1e-300)


@pytest.mark.parametrize("name", ["peak", "arias", "newmark", "impulse"])
def test_compiled_likelihood_is_the_numpy_one(name):
    """fit_criterion's likelihood, one compiled pass over the shots, against the plain numpy
    expression it replaced (the criterion's demand from the tables, collapse_margin, scipy's
    log_ndtr) at random parameters, theta_m per shot: 1e-12 relative."""
    rng = np.random.default_rng(3)
    alpha, tau, th, y, tm, sem = criterion_campaign(rng, "newmark", d_c=1e-8)
    feats = _features(alpha, tau, rng)
    peak, arias, nm, imp, alpha_pk = _stack(feats)
    sign = np.where(y, 1.0, -1.0)
    meas = np.sqrt(arias) if name == "arias" else alpha_pk
    code = {"peak": 0, "arias": 0, "newmark": 1, "impulse": 2}[name]
    table = imp if name == "impulse" else nm
    for _ in range(50):
        k, s = 10 ** rng.uniform(-3, 0), 10 ** rng.uniform(-4, 0)
        p = 10 ** rng.uniform(-12, -6) if name == "newmark" else 10 ** rng.uniform(-9, -3)
        tms = tm + rng.normal(0, 0.5, th.size)
        mu = np.tan(np.deg2rad(tms))
        d = _demand(name, k, p, peak, arias, nm, imp, mu, alpha_pk) - collapse_margin(th, tms)
        ref = -special.log_ndtr(sign * d / s).sum()
        got = _criterion_nll(code, k, s, p, tms, th, sign, meas, peak, table,
                             LEVEL_FRACTIONS, G)
        assert got == pytest.approx(ref, rel=1e-12)


def test_peak_criterion_is_k_from_the_shots():
    """The comparison's peak row is labkit's k from the shots: the same maximum and the same
    integrated interval (grids differ: 1e-3 and 1 %)."""
    rng = np.random.default_rng(7)
    alpha, tau, th, y, tm, sem = criterion_campaign(rng, "peak", s=0.05)
    fit = fit_criterion("peak", _features(alpha, tau, rng), th, y, tm, theta_m_err_deg=sem)
    ref = fit_k_from_shots(alpha, th, y, tm, theta_m_err_deg=sem)
    assert ref.status == fit.status == "fit"
    # alpha_peak read from the noisy record differs from the true one by ~noise: 1e-3
    assert fit.k == pytest.approx(ref.k, rel=3e-3)
    assert fit.loglik == pytest.approx(ref.loglike, abs=0.02)
    assert fit.k_low == pytest.approx(ref.k_low, rel=0.01)
    assert fit.k_high == pytest.approx(ref.k_high, rel=0.01)
    # given the same alpha_peak (as the ingest gives it), the same interval: the peak row
    # is computed by k from the shots' own shot_likelihood_k
    feats = _features(alpha, tau, rng)
    for f, a in zip(feats, alpha, strict=True):
        f.alpha_peak_mps2 = float(a)
    same = fit_criterion("peak", feats, th, y, tm, theta_m_err_deg=sem)
    assert (same.k_low, same.k_high) == pytest.approx((ref.k_low, ref.k_high), rel=1e-12)
    assert same.k == pytest.approx(ref.k, rel=1e-4)  # two optimisers of one likelihood


def test_newmark_campaign_prefers_a_duration_criterion_and_names_misclassified():
    """Under Newmark's block with durations varied 4x the peak criterion misclassifies
    shots a duration-aware criterion classifies; the nested newmark fit is never worse."""
    rng = np.random.default_rng([24, 1])
    alpha, tau, th, y, tm, sem = criterion_campaign(rng, "newmark", d_c=1e-8)
    ids = [f"R{i}" for i in range(len(y))]
    cmp = compare_criteria(_features(alpha, tau, rng), th, y, tm, theta_m_err_deg=sem,
                           run_ids=ids)
    c = cmp["criteria"]
    assert c["newmark"]["loglik"] >= c["peak"]["loglik"] - 1e-6  # nested: D_c -> 0 is peak
    assert cmp["preferred"] != "peak"
    assert cmp["delta_aic"]["peak"] > 10  # measured 22.0 on this seed
    assert len(c["peak"]["misclassified"]) >= 5 and set(c["peak"]["misclassified"]) <= set(ids)
    assert c["newmark"]["misclassified"] == []
    # (whether the intervals cover the truth is a rate, measured over many campaigns in
    # benchmarks/criteria_coverage.py, not a property of one seed)


def test_time_course_k_stops_at_one_and_says_so():
    """k is the fraction of the sensor's pulse the layer takes: at most 1 (K_MAX). A newmark
    campaign generated at k = 0.6 (D_c = 1 um) whose likelihood stays high toward large k:
    before, the search ran to 4x the largest flip and the set's upper end was inf ("bounded
    below only"; measured: newmark 0.666 - inf, impulse 0.255 - inf on this seed); now k and
    its set end at 1, flagged as the assumption's end, in the message and the field."""
    rng = np.random.default_rng([1, 7])
    alpha, tau, th, y, tm, sem = criterion_campaign(rng, "newmark", k=0.6, d_c=1e-6)
    feats = _features(alpha, tau, rng, noise=0.0)
    for name in ("newmark", "impulse"):
        fit = fit_criterion(name, feats, th, y, tm, theta_m_err_deg=sem)
        assert fit.k <= K_MAX and fit.k_high <= K_MAX
        assert fit.k_high_assumed and fit.k_high == K_MAX
        assert "largest k assumed" in fit.message
        assert fit.k_low > 0.2  # bounded below by the shots
    peak = fit_criterion("peak", feats, th, y, tm, theta_m_err_deg=sem)
    assert not peak.k_high_assumed  # the peak's interval is k from the shots'


def test_one_duration_says_the_criteria_cannot_be_told_apart():
    """All pulses 1 ms long: peak and Arias intensity rank the shots alike (sqrt(I_a) is
    proportional to alpha_peak at one pulse shape), so the output says they are not told
    apart; newmark and impulse nest the peak and do not reject it (the boundary
    likelihood-ratio test), so the peak, the simpler, is preferred over them."""
    rng = np.random.default_rng(11)
    alpha, tau, th, y, tm, sem = criterion_campaign(rng, "peak", s=0.05,
                                                    durations=(1e-3, 1e-3))
    cmp = compare_criteria(_features(alpha, tau, rng), th, y, tm, theta_m_err_deg=sem)
    assert not cmp["distinguishable"]
    assert cmp["preferred"] in ("peak", "arias")
    assert cmp["selection"]["tied"] == ["arias" if cmp["preferred"] == "peak" else "peak"]
    assert "not told apart" in cmp["verdict"]
    assert cmp["durations_s"][1] == pytest.approx(cmp["durations_s"][0], rel=0.1)


def test_bad_input_is_refused():
    with pytest.raises(ValueError, match="criterion"):
        fit_criterion("sliding", [], [], [], 60.0)
    with pytest.raises(ValueError, match="dt_s"):
        newmark_displacement([1.0, 2.0], 0.0, 1.0)
    with pytest.raises(ValueError, match="non-finite"):
        newmark_displacement([1.0, np.nan], 1e-5, 1.0)


@pytest.mark.slow
def test_criteria_cli_json_on_a_newmark_campaign(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "c"), "--seed", "3", "--pulse-ms", "0.25,1",
                 "--criterion", "newmark", "--critical-displacement-um", "0.01"]) == 0
    truth = json.loads((tmp_path / "c" / "truth.json").read_text())
    assert truth["criterion"] == "newmark" and truth["critical_displacement_m"] == 1e-8
    taus = [s["pulse_s"] for s in truth["shots"]]
    assert 0.25e-3 <= min(taus) and max(taus) <= 1e-3 and max(taus) / min(taus) > 3.5
    capsys.readouterr()
    assert main(["criteria", str(tmp_path / "c"), "--json", "--quiet"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert set(out["criteria"]) == {"angle", "peak", "newmark", "impulse", "arias"}
    for f in out["criteria"].values():
        assert {"k", "k_low", "k_high", "loglik", "aic", "misclassified", "n"} <= set(f)
    best = min(out["criteria"], key=lambda c: out["criteria"][c]["aic"])
    assert out["preferred"] == best == "newmark"  # measured: dAIC 4.1 to the next
    assert main(["criteria", str(tmp_path / "c"), "--quiet", "--next", "6", "--seed", "2"]) == 0
    text = capsys.readouterr().out
    assert "verdict: newmark is preferred" in text and "misclassified" in text
    # the adaptive design's next shots: six rows, each a recorded run at a new inclination
    assert "next shots: 6 shots where the criteria disagree most" in text
    rows = text.split("P(collapse) angle / peak / newmark / impulse / arias")[1].splitlines()[1:7]
    runs = {s["run_id"] for s in truth["shots"]}
    assert len(rows) == 6 and all(r.split()[0] in runs for r in rows)
    assert main(["criteria", str(tmp_path / "c"), "--quiet", "--json", "--next", "3"]) == 0
    nxt = json.loads(capsys.readouterr().out)["next_shots"]
    assert len(nxt["shots"]) == 3 and nxt["seed"] == 0
    tm = {round(r["theta_deg"] + r["below_theta_m_deg"], 9) for r in nxt["shots"]}
    assert len(tm) == 1  # the plateau's theta_m, one for every shot: theta = theta_m - below
    assert tm.pop() == pytest.approx(truth["theta_m_plateau_deg"], abs=1.0)
    for r in nxt["shots"]:
        assert set(r["p_collapse"]) == {"angle", "peak", "newmark", "impulse", "arias"}
        assert 0 <= r["below_theta_m_deg"] <= 6 and r["like"] in runs
    with pytest.raises(SystemExit) as exc:
        main(["criteria", str(tmp_path / "c"), "--next", "-1"])
    assert exc.value.code == 2
    assert "--next: expected a whole number >= 0, got -1" in capsys.readouterr().err


def test_synth_newmark_needs_its_displacement(tmp_path, capsys):
    assert main(["synth", "--out", str(tmp_path / "c"), "--criterion", "newmark"]) == 2
    assert "critical_displacement_m" in capsys.readouterr().err


def test_slide_against_motion_reads_labkits_table(tmp_path):
    """dem's comparison of labkit's slides with the layer's motion (dem.wetlayer.campaign_report):
    from the files alone; a slide ranked exactly as the motion gives rank correlation 1 at
    that k, and the control column (the peak's excess) is computed from the same shots."""
    import pandas as pd

    from dem.wetlayer.campaign_report import RHO, RHO_PEAK, slide_against_motion

    rng = np.random.default_rng(2)
    n = 12
    moved = np.sort(rng.uniform(1e-4, 1e-2, n))
    d = 0.01  # grain diameter [m]
    impacts = [{"run_id": f"S{i}", "mean_downslope_d": m / d, "spec": {"grain_d_m": d}}
               for i, m in enumerate(moved)]
    tab = pd.DataFrame({"run_id": [f"S{i}" for i in range(n)], "W": 0.01,
                        "theta_deg": 60.0, "outcome": ["crater"] * 6 + ["collapse"] * 6,
                        "alpha_peak_mps2": rng.uniform(1, 10, n), "theta_m_deg": 68.0,
                        "duration_s": 5e-4, "arias_mps": 1e-3,
                        "slide_m_k0.1": moved * 1e-3,  # ranked as the motion
                        "slide_m_k1": moved[::-1] * 1e-3})  # ranked the other way
    tab.to_csv(tmp_path / "criteria_shots.csv", index=False)
    sm = slide_against_motion(impacts, tmp_path)
    rows = {r["k"]: r for r in sm["rows"]}
    assert rows[0.1][RHO] == pytest.approx(1.0) and rows[1.0][RHO] == pytest.approx(-1.0)
    assert sm["best"]["k"] == 0.1 and sm["n"] == n
    # the peak's excess at one theta is a monotone map of alpha_peak: the same rank order
    assert rows[0.1][RHO_PEAK] == pytest.approx(sm["peak_rank_correlation"])
    assert slide_against_motion(impacts, tmp_path / "none") is None


def test_motion_time_course_of_known_motions(tmp_path):
    """dem's reading of when the layer moves (campaign_report.motion_time_course) on motions
    whose answers are known in closed form: a layer accelerating uniformly from the impact,
    x = t^2 (half its last displacement at T / sqrt(2), 19 % over the last tenth, (w / T)^2
    within a window w), and one that moves only within the window and then rests (all of it
    within; half at w / 2 for x linear in t there; none over the last tenth). The window is
    the campaign.toml's search window on the lab's clock, converted to the DEM's by
    lab_time_scale; labkit's slides ranked as the displacement within the window give 1."""
    import pandas as pd

    from dem.wetlayer.campaign_report import motion_time_course, slide_against_motion
    from dem.wetlayer.layer import lab_time_scale

    camp = tmp_path / "c"
    (camp / "dem" / "shots").mkdir(parents=True)
    win_lab, dp = 4e-3, 3e-3  # search window [s, lab clock]; projectile diameter [m]
    (camp / "campaign.toml").write_text(f"[reduction]\nsearch_window_s = {win_lab}\n")
    w = win_lab / lab_time_scale(dp)  # the window on the DEM's clock [s]
    T = 50 * w
    t = np.linspace(T / 250, T, 250)
    motions = {"A": ("collapse", 1e-2 * (t / T) ** 2),
               "B": ("crater", 1e-4 * np.clip(t / w, 0, 1)),
               "C": ("crater", 3e-4 * np.clip(t / w, 0, 1)),
               "D": ("crater", -1e-5 * np.clip(t / w, 0, 1))}  # ends upslope: said, not read
    impacts = []
    for rid, (outcome, x) in motions.items():
        p = camp / "dem" / "shots" / f"{rid}.npz"
        np.savez(p, motion_t_s=t, motion_downslope_m=x)
        impacts.append({"run_id": rid, "outcome": outcome, "projectile_d_m": dp,
                        "dem_path": str(tmp_path / "elsewhere" / p.name),  # moved: found beside
                        "mean_downslope_d": x[-1] / 1e-3, "spec": {"grain_d_m": 1e-3}})
    tc = motion_time_course(camp, impacts)
    rows = {r["run_id"]: r for r in tc["rows"]}
    assert set(rows) == {"A", "B", "C"} and tc["not_downslope"] == ["D"]
    assert tc["window_dem_s"] == pytest.approx(w)
    assert rows["A"]["t50_windows"] == pytest.approx(50 / math.sqrt(2), rel=1e-3)
    assert rows["A"]["last_tenth"] == pytest.approx(0.19, rel=1e-3)
    assert rows["A"]["window_m"] / rows["A"]["final_m"] == pytest.approx(1 / 2500, rel=0.05)
    assert rows["B"]["window_m"] == pytest.approx(rows["B"]["final_m"])
    assert rows["B"]["t50_windows"] == pytest.approx(0.5, rel=1e-3)
    assert rows["B"]["last_tenth"] == 0.0
    summ = {r["outcome"]: r for r in tc["summary"]}
    assert summ["crater"]["within the pulse's window, median [% of the end's]"] == 100.0
    # labkit's slides: ranked as the displacement within the window (B < C < A there)
    pd.DataFrame({"run_id": ["A", "B", "C"], "theta_deg": 60.0, "theta_m_deg": 68.0,
                  "outcome": ["collapse", "crater", "crater"],
                  "alpha_peak_mps2": [3.0, 1.0, 2.0], "duration_s": 5e-4,
                  "slide_m_k0.5": [3e-9, 1e-9, 2e-9]}).to_csv(tmp_path / "criteria_shots.csv",
                                                              index=False)
    from dem.wetlayer.campaign_report import _time_course_html

    assert "Not in the table: 1 shot whose layer ended no farther downslope" in \
        _time_course_html(tc)
    tc = motion_time_course(camp, impacts, slide_against_motion(impacts, tmp_path))
    assert tc["k"] == 0.5 and tc["n_ranked"] == 3
    assert tc["rho_end"] == pytest.approx(1.0)  # A > C > B at the end too
    assert motion_time_course(tmp_path / "nowhere", impacts) is None


def _fit(aic, threshold_low=float("nan"), n_par=None, name=""):
    n_par = n_par if n_par is not None else (3 if name in ("newmark", "impulse") else 2)
    return {"aic": aic, "threshold_low": threshold_low, "loglik": n_par - aic / 2}


def test_peak_or_time_course_rule():
    """The family verdict (labkit.model.criteria.peak_or_time_course): newmark and impulse
    nest the peak (D_c -> 0) and reject it by the boundary likelihood-ratio test (LR > 2.71,
    Self & Liang 1987); arias, not nested, by an AIC more than 2 lower. The time course where
    one rejects the peak; the peak where none does and arias lies more than 2 above it; else
    the shots cannot tell."""
    from labkit.model import peak_or_time_course

    def nm(aic, name="newmark"):
        return _fit(aic, 0.0, name=name)

    nest = {"peak": _fit(10.0), "newmark": nm(12.0), "impulse": nm(12.0, "impulse"),
            "arias": _fit(25.0)}
    v = peak_or_time_course(nest)
    assert v["preferred"] == "peak" and v["delta_aic"] == pytest.approx(-2.0)
    assert "newmark LR 0.00" in v["verdict"] and "none rejects it" in v["verdict"]
    v = peak_or_time_course({**nest, "arias": _fit(11.0)})  # arias within 2: cannot tell
    assert v["preferred"] is None and "arias's AIC +1.0" in v["verdict"]
    # newmark's AIC 1 below the peak's: LR = 2 (log L gain) = 2 x 1.5 = 3.0 > 2.71: rejects
    v = peak_or_time_course({**nest, "newmark": nm(9.0)})
    assert v["preferred"] == "time course" and "newmark LR 3.00" in v["verdict"]
    # AIC 0.5 below: LR 2.5, below the boundary test's 2.71: the peak stays
    v = peak_or_time_course({**nest, "newmark": nm(9.5)})
    assert v["preferred"] == "peak"
    v = peak_or_time_course({**nest, "arias": _fit(7.5)})  # arias 2.5 below: time course
    assert v["preferred"] == "time course" and v["best_time_course"] == "arias"
    v = peak_or_time_course({**nest, "arias": _fit(float("nan")),
                             "newmark": _fit(float("nan")), "impulse": _fit(float("nan"))})
    assert v["preferred"] is None and "not compared" in v["verdict"]


def test_selection_rule_prefers_the_simplest_that_no_richer_rejects():
    """select_criterion: the inclination alone is preferred unless a pulse criterion beats
    its AIC by more than 2; the peak over newmark and impulse unless their boundary LR
    exceeds 2.71 (numbers made by hand: AIC = 2 n_par - 2 log L)."""
    from labkit.model.criteria import BOUNDARY_LR_CRITICAL, select_criterion

    assert BOUNDARY_LR_CRITICAL == pytest.approx(2.7055, abs=1e-4)  # chi2_1 at 0.90
    base = {"angle": _fit(30.0), "peak": _fit(29.0), "newmark": nm3(30.0),
            "impulse": nm3(31.0, "impulse"), "arias": _fit(29.5)}
    s = select_criterion(base)  # nothing beats the angle by more than 2
    assert s["preferred"] == "angle" and s["pulse_matters"] is False
    assert "inclination alone" in s["verdict"]
    s = select_criterion({**base, "peak": _fit(27.0)})  # peak 3 below the angle
    assert s["preferred"] == "peak" and s["pulse_matters"] is True and s["tied"] == []
    # newmark 1.5 AIC below the peak: log L = n_par - AIC / 2, so log L_peak = 2 - 27/2 =
    # -11.5, log L_newmark = 3 - 25.5/2 = -9.75: LR = 2 x 1.75 = 3.5 > 2.71
    s = select_criterion({**base, "peak": _fit(27.0), "newmark": nm3(25.5)})
    assert s["preferred"] == "newmark"
    # newmark 0.5 AIC below the peak: LR = 2 (3 - 13.25 + 11.5) = 2.5 < 2.71: the peak stays
    s = select_criterion({**base, "peak": _fit(27.0), "newmark": nm3(26.5)})
    assert s["preferred"] == "peak"
    # arias and peak both survive, within 2: the lower AIC, the other named as tied
    s = select_criterion({**base, "peak": _fit(27.0), "arias": _fit(26.0)})
    assert s["preferred"] == "arias" and s["tied"] == ["peak"] and s["pulse_matters"] is True
    # newmark rejects the peak (LR 3.5); arias, not nested, is 2 AIC above newmark only, but
    # fits no better than the rejected peak: it falls with it
    s = select_criterion({**base, "peak": _fit(27.0), "newmark": nm3(25.5), "arias": _fit(27.2)})
    assert s["preferred"] == "newmark"
    assert select_criterion({})["preferred"] is None


def nm3(aic, name="newmark"):
    return _fit(aic, 0.0, name=name)


@pytest.mark.parametrize("family, expect, at_least", [
    ("newmark", "time course", 10), ("peak", "peak", 7), ("newmark-1ms", None, 10)])
@pytest.mark.slow
def test_peak_or_time_course_on_campaigns_of_known_criterion(family, expect, at_least):
    """On campaigns of the independent generator with 60 shots (the benchmark's designs,
    tests/independent_campaigns.CRITERION_DESIGNS; 10 seeded campaigns each): under the
    sliding block with durations of 0.1-1 ms, the time course is preferred over the peak in
    every one (benchmarks/criteria_coverage.py, 40 campaigns: 1.00); under the peak criterion
    the peak in at least 7 of 10 (benchmark: 0.80; the nested criteria lower the AIC by chance,
    7.9 % each at the boundary); with one duration (1 ms) for every shot, the comparison
    cannot tell the criteria apart in every one (benchmark: 1.00). The benchmark measures the
    rates; this pins them at fixed seeds."""
    from tests.independent_campaigns import CRITERION_DESIGNS

    gen, durations, below = CRITERION_DESIGNS[family]
    got = []
    for i in range(10):
        rng = np.random.default_rng([2412, i])
        alpha, tau, th, y, tm, sem = criterion_campaign(rng, gen, durations=durations,
                                                        below_deg=below)
        cmp = compare_criteria(_features(alpha, tau, rng), th, y, tm, theta_m_err_deg=sem)
        got.append(cmp["peak_or_time_course"]["preferred"] if expect else
                   cmp["distinguishable"])
    if expect is None:
        assert got.count(False) >= at_least, got
    else:
        assert got.count(expect) >= at_least, got


def test_dem_alpha_is_read_within_labkits_window(tmp_path):
    """Without a labkit report, dem's page reads the DEM's own alpha_peak within the search
    window labkit would read (campaign_report.dem_alpha_in_window), not over the whole record
    where a collapse's later motion is larger (the stored alpha_peak_dem_mps2's reading)."""
    from dem.wetlayer.campaign_report import dem_alpha_in_window
    from dem.wetlayer.layer import lab_time_scale

    dp, win_lab = 3e-3, 4e-3
    w = win_lab / lab_time_scale(dp)
    t = np.linspace(-0.01, 0.25, 26001)
    base = 9.0
    a = (base + 2.0 * np.exp(-0.5 * ((t - 0.3 * w) / (0.05 * w)) ** 2)  # the impact's pulse
         - 1.5 * np.exp(-0.5 * ((t - 0.5 * w) / (0.05 * w)) ** 2)  # its rebound, other side
         + 30.0 * np.exp(-0.5 * ((t - 0.2) / 0.005) ** 2))  # the layer's own motion, later
    np.savez(tmp_path / "S.npz", t_s=t, accel_mps2=a)
    s = {"dem_path": str(tmp_path / "S.npz"), "projectile_d_m": dp, "baseline_dem_mps2": base}
    assert dem_alpha_in_window(tmp_path, s, win_lab) == pytest.approx(2.0, rel=1e-3)
    assert np.max(np.abs(a[t > 0] - base)) == pytest.approx(30.0, rel=1e-3)  # the old reading
