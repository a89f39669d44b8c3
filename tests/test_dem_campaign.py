"""The simulated campaign: its preset checks, its shot plan, and the quick preset end to end, read
back by labkit exactly as a lab's campaign (through the files, with labkit's own CLI)."""

import csv
import json
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

from dem.scene import SceneError
from dem.wetlayer.campaign import CampaignPlan, load_campaign_preset, plan_shots, run_campaign
from dem.wetlayer.layer import (
    SHOT_MAX_OVERLAP,
    SHOT_QUIET_SIGMA,
    baseline_departure,
    impact_shot,
    lab_record,
    lab_time_scale,
)


def test_presets_load_and_bad_keys_are_named(tmp_path):
    for name in ("wet_quick", "wet"):
        plan = load_campaign_preset(name)
        assert isinstance(plan, CampaignPlan) and plan.shots_per_layer > 0
    text = (Path(__file__).parents[1] / "dem" / "presets" / "wet_quick.toml").read_text()
    p = tmp_path / "typo.toml"
    p.write_text(text.replace("shots_per_layer", "shots_per_layr"))
    with pytest.raises(SceneError, match="unknown key.*shots_per_layr"):
        load_campaign_preset(p)
    p.write_text(text.replace("length_d", "lenght_d"))
    with pytest.raises(SceneError, match="layer: unknown key.*lenght_d"):
        load_campaign_preset(p)
    p.write_text(text.replace("shot_gap_deg = 1.0", "shot_gap_deg = 20.0"))
    with pytest.raises(SceneError, match="shot_gap_deg < shot_span_deg"):
        load_campaign_preset(p)
    p.write_text(text.replace("grid_speed_mps = [0.1, 0.8, 4.0]", "grid_speed_mps = [0.1, 0.8]"))
    with pytest.raises(SceneError, match="a grid of 2 gaps x 2 speeds is 4 shots; "
                                         "shots_per_layer is 6"):
        load_campaign_preset(p)
    p.write_text(text.replace("noise_rms_mps2 = 0.006", "noise_mps2 = 0.006"))
    with pytest.raises(SceneError, match=r"sensor: unknown key\(s\) \['noise_mps2'\]"):
        load_campaign_preset(p)
    wet = (Path(__file__).parents[1] / "dem" / "presets" / "wet.toml").read_text()
    p.write_text(wet.replace("speed_min_mps = 0.01", "speed_min_mps = 0.0"))
    with pytest.raises(SceneError, match="'loguniform' needs 0 < speed_min_mps"):
        load_campaign_preset(p)


def test_shot_plan_stays_below_each_layers_own_slip_angle(tmp_path):
    plan = load_campaign_preset("wet")
    cps = {f"{a:g}": f"at_{a:g}.npz" for a in np.arange(22.0, 76.0, plan.checkpoint_step_deg)}
    tilt = {"W": 0.0069, "seed": 1, "slipped": True, "theta_slip_deg": 75.3, "checkpoints": cps}
    shots = plan_shots(plan, tilt, 2, tmp_path)
    assert shots == plan_shots(plan, tilt, 2, tmp_path)  # seeded: a rerun plans the same
    impacts = [s for s in shots if s["speed_mps"] > 0]
    assert len(impacts) == plan.shots_per_layer
    assert len(shots) - len(impacts) == plan.controls_per_layer
    for s in shots:
        assert 75.3 - plan.shot_span_deg <= s["theta_deg"] <= 75.3 - plan.shot_gap_deg
        assert s["checkpoint"] == cps[f"{s['theta_deg']:g}"]
        assert s["speed_mps"] <= plan.speed_max_mps
    # each control at the angle and checkpoint of impacts of the layer (the speed the one
    # difference), the first distinct angles
    controls = [s for s in shots if s["speed_mps"] == 0]
    angles = list(dict.fromkeys(s["theta_deg"] for s in impacts))
    assert [c["theta_deg"] for c in controls] == [angles[k % len(angles)]
                                                  for k in range(plan.controls_per_layer)]
    # stratified (a Latin hypercube): one impact in each twelfth of log speed; the angles
    # (snapped to the checkpoints) spread over the window
    th = [s["theta_deg"] for s in impacts]
    assert max(th) - min(th) >= plan.shot_span_deg - plan.shot_gap_deg - 2 * plan.checkpoint_step_deg
    from dem.wetlayer.campaign import _speeds

    lo, hi = np.log(plan.speed_min_mps), np.log(plan.speed_max_mps)
    cell = np.floor((np.log([s["speed_mps"] for s in impacts]) - lo) / (hi - lo) * 12)
    assert sorted(cell) == list(range(12))
    # the speed laws: log-uniform between the bounds; a gamma of mean 1.5 m/s, cv 0.37,
    # redrawn above 3.5 m/s
    v = np.log(_speeds(np.random.default_rng(0), 4000, plan))
    assert v.min() >= lo and v.max() <= hi and abs(v.mean() - 0.5 * (lo + hi)) < 0.05
    assert abs(v.std() - (hi - lo) / math.sqrt(12)) < 0.03
    import dataclasses

    gam = dataclasses.replace(plan, speed_law="gamma", speed_mean_mps=1.5, speed_cv=0.37,
                              speed_max_mps=3.5)
    v = np.array(_speeds(np.random.default_rng(0), 4000, gam))
    assert v.max() <= 3.5 and abs(v.mean() - 1.5) < 0.05 and abs(v.std() / v.mean() - 0.37) < 0.03
    # a grid plans every gap with every speed
    grid = dataclasses.replace(plan, grid_gap_deg=(3.0, 5.0), grid_speed_mps=(0.1, 1.0),
                               shots_per_layer=4, controls_per_layer=2)
    g = plan_shots(grid, tilt, 2, tmp_path)
    assert [(s["theta_deg"], s["speed_mps"]) for s in g] == [
        (72.0, 0.1), (72.0, 1.0), (70.0, 0.1), (70.0, 1.0), (72.0, 0.0), (70.0, 0.0)]
    # a layer with no checkpoint in the window gets no shots (not shots above its angle)
    tilt_low = dict(tilt, theta_slip_deg=23.0)
    assert plan_shots(plan, tilt_low, 2, tmp_path) == []


def test_lab_clock_scaling():
    # the paper's time unit T = sqrt(D/g): a 30 mm DEM projectile's record runs sqrt(6/30) as
    # long on the lab's clock; accelerations are unchanged
    assert lab_time_scale(0.03) == pytest.approx(math.sqrt(0.2))
    t = np.linspace(0, 0.01, 1001)
    a = np.sin(2 * np.pi * 100 * t)
    tl, al = lab_record(t, a, 0.03, rate_hz=5e4)
    assert np.diff(tl) == pytest.approx(np.full(len(tl) - 1, 2e-5))
    assert tl[-1] == pytest.approx(0.01 * math.sqrt(0.2), abs=2e-5)
    assert np.max(np.abs(al)) == pytest.approx(1.0, rel=1e-3)


def test_baseline_departure_tells_a_settling_record_from_noise():
    rng = np.random.default_rng(7)
    # 447 samples of white noise (a 0.02 s baseline on the lab's clock): the largest of 447
    # normal deviates is ~3 sd (P(|z| > 6) = 2e-9 per sample), and 1.4826 MAD is the sd
    noise = 7.0556 + 1.4e-4 * rng.standard_normal(447)
    assert 2.0 < baseline_departure(noise) < 4.5 < SHOT_QUIET_SIGMA
    # the AMD EPYC's rejected wet record: its first sample 1.2e-3 m/s2 off a baseline of
    # robust sd 1.4e-4 (labkit found its onset at sample 0: 8.7 sd, above its 8)
    settling = noise.copy()
    settling[0] += 1.2e-3
    assert baseline_departure(settling) > 8.0
    # and the dry one, falling from 10.5 to 5.5 m/s2 over its first 6 samples
    dry = 5.5 + 0.05 * rng.standard_normal(447)
    dry[:6] += np.linspace(5.0, 0.0, 6)
    assert baseline_departure(dry) > 50
    assert baseline_departure(np.full(10, 3.0)) == 0.0
    assert baseline_departure(np.r_[np.full(10, 3.0), 4.0]) == math.inf


@pytest.fixture(scope="module")
def quick_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("campaign")
    summary = run_campaign("wet_quick", out, n_workers=2, progress=False)
    return out, summary


@pytest.mark.slow
def test_quick_campaign_is_read_by_labkit_like_a_lab_campaign(quick_campaign, tmp_path, capsys):
    from labkit.cli import main as labkit_main

    out, summary = quick_campaign
    assert summary["failed"] == []
    assert summary["theta_m"][0]["n"] == 1
    plan = load_campaign_preset("wet_quick")
    n_shots = plan.shots_per_layer * len(plan.W)
    assert summary["shots"]["impacts"] == n_shots
    # the physics a small lab campaign shows: theta_m rises with W (dry, below the paper's
    # plateau, on it), and each wet W has both outcomes among its shots
    tm = [r["theta_m_mean_deg"] for r in summary["theta_m"]]
    assert tm == sorted(tm) and tm[0] < 35 < 55 < tm[1]
    # labkit's ingest accepts every shot the DEM wrote and rejects nothing
    assert labkit_main(["ingest", str(out), "--out", str(tmp_path / "ing"), "--quiet"]) == 0
    with open(tmp_path / "ing" / "manifest.csv") as fh:
        manifest = list(csv.DictReader(fh))
    assert not [r for r in manifest if r["status"] == "rejected"]
    with open(tmp_path / "ing" / "shots.csv") as fh:
        shots = {r["run_id"]: r for r in csv.DictReader(fh)}
    assert len(shots) == n_shots
    for W in plan.W[1:]:
        assert {r["outcome"] for r in shots.values() if float(r["W"]) == W} == {"crater",
                                                                               "collapse"}
    # campaign.toml declares the pulse's window: 10 contact times of the projectile on a grain,
    # on the lab's clock (the impact's pulse, not the layer sliding over the sensor later)
    from dem.wetlayer.layer import lab_time_scale, projectile_contact_time

    toml = tomllib.loads((out / "campaign.toml").read_text())
    tc = projectile_contact_time(plan.spec(0.0, 0), plan.projectile_mass_kg) * lab_time_scale(
        plan.projectile_d * plan.spec(0.0, 0).grain_d_m)
    assert toml["reduction"]["search_window_s"] == pytest.approx(10 * tc, rel=1e-5)
    assert toml["reduction"]["pulse_window_s"] == toml["reduction"]["search_window_s"]
    # the downward side is read (the attenuation law's observable, the lab's spike's sign), not
    # the larger of the two lobes, which either may be
    assert toml["accelerometer"]["polarity"] == "negative"
    assert toml["reduction"]["peak_sign"] == "declared"
    # labkit's alpha_peak, read from the sensor's record (10 kHz low-pass, noise, 50 kS/s), is the
    # DEM's own downward peak below its baseline in the same window: within 5 % where it stands
    # 50 noise sd from the baseline (measured: 0.966-1.007 on the 12 such shots of 18)
    strong = 0
    for run_id, r in shots.items():
        meta = json.loads((out / "dem" / "shots" / f"{run_id}.json").read_text())
        with np.load(out / "dem" / "shots" / f"{run_id}.npz") as z:
            t = z["t_s"] * lab_time_scale(meta["projectile_d_m"])
            on = float(r["onset_s"])
            win = (t >= on) & (t <= on + toml["reduction"]["search_window_s"])
            dem_peak = float(-(z["accel_mps2"][win] - meta["baseline_dem_mps2"]).min())
            # the sensor's noise is on every record: no baseline quieter than it
            pre = z["accel_lab_mps2"][z["t_lab_s"] < 0]
            assert np.std(pre) >= 0.95 * meta["sensor"]["noise_rms_mps2"]
        if float(r["snr"]) >= 50:
            strong += 1
            assert float(r["alpha_peak_mps2"]) == pytest.approx(dem_peak, rel=0.05)
        assert r["polarity"] == "negative" and "polarity" not in r["flags"].split(";")
        assert r["outcome"] == meta["outcome"]
        assert float(r["speed_mps"]) == pytest.approx(meta["impact_speed_mps"], rel=1e-3)
        # the shot's largest grain overlap, recorded: pressed, below the shots' limit
        assert 0 < meta["max_overlap_d"] < meta["max_overlap_limit_d"] == SHOT_MAX_OVERLAP
        # its baseline was quiet before the projectile came (held longer where it was not)
        assert meta["baseline_quiet"] and meta["hold_s"] >= meta["creep_s"]
        assert meta["baseline_departure_sigma"] <= SHOT_QUIET_SIGMA == meta["quiet_sigma"]
    assert strong >= n_shots // 2
    holds = summary["shots"]["holds"]
    assert holds["recorded"] == n_shots and holds["not_quiet"] == []
    worst = summary["shots"]["max_overlap"]
    assert worst["recorded"] == worst["impacts"] == n_shots
    assert worst["overlap_d"] == max(
        json.loads((out / "dem" / "shots" / f"{k}.json").read_text())["max_overlap_d"]
        for k in shots)
    # theta_m.csv carries the tilt test's slip angle
    with open(out / "theta_m.csv") as fh:
        tm = list(csv.DictReader(fh))
    layer = summary["layers"][0]
    assert float(tm[0]["theta_m_deg"]) == pytest.approx(layer["theta_slip_deg"], abs=1e-3)
    # the controls (the projectile placed at rest at the angle of impacts of the same layer,
    # from the same checkpoint): the layers stand there on their own
    metas = [json.loads(p.read_text()) for p in (out / "dem" / "shots").glob("*.json")]
    for c in summary["controls"]:
        assert c["outcome"] == "crater" and abs(c["mean_downslope_d"]) < 0.5 * c["collapse_d"]
        mc = next(m for m in metas if m["run_id"] == c["run_id"])
        assert mc["control"] and mc["impact_speed_mps"] is not None  # it touched, at rest
        assert any(m["checkpoint"] == mc["checkpoint"] and m["speed_mps"] > 0 for m in metas)
    # the report runs on it and says what k the shots give
    assert labkit_main(["report", str(out), "--out", str(tmp_path / "rep"), "--quiet"]) == 0
    k = json.loads((tmp_path / "rep" / "k.json").read_text())["k_shots"]
    assert k["n"] == plan.shots_per_layer  # the W on the plateau range
    # the DEM side's page reads labkit's k from its file
    from dem.cli import main as dem_main

    assert dem_main(["campaign-report", str(out), "--out", str(tmp_path / "drep"), "--labkit",
                     str(tmp_path / "rep")]) == 0
    page = (tmp_path / "drep" / "index.html").read_text()
    assert "labkit's reading of this campaign" in page and f"{k['k_low']:.3g}" in page
    assert "Baselines: each shot held its layer 0.05 s at the angle" in page
    assert "not quiet" not in page and "realisation (seed)" not in page  # one seed only
    assert "as labkit read it from the sensor" in page
    assert "Does the outcome follow the peak" in page and "Where the layers fail" in page
    assert (tmp_path / "drep" / "outcome_map.png").exists()


@pytest.mark.slow
def test_quick_campaign_resumes_without_rerunning_from_the_cli(quick_campaign, capsys, tmp_path):
    from dem.cli import main as dem_main

    out, first = quick_campaign
    runs = (out / "runs.csv").read_text()
    assert dem_main(["campaign", "--preset", "wet_quick", "--out", str(out), "--workers", "1",
                     "--quiet", "--report", str(tmp_path / "drep")]) == 0
    printed = capsys.readouterr()
    assert "W = 0.0069:" in printed.out
    # the hint runs as printed
    hint = next(ln for ln in printed.out.splitlines() if ln.startswith("next: "))
    args = hint.removeprefix("next: ").split()
    assert args[:2] == ["labkit", "report"]
    from labkit.cli import main as labkit_main

    assert labkit_main(args[1:] + ["--quiet"]) == 0
    assert "largest mean downslope motion" in printed.out
    assert f"largest grain overlap {first['shots']['max_overlap']['overlap_d']:.3g} d" in printed.out
    assert "smoke-test preset" not in printed.err  # three W: it shows the physics
    assert "impacts: baselines quiet (every sample within 6 robust sd)" in printed.out
    assert "not quiet" not in printed.err
    again = json.loads((out / "dem" / "summary.json").read_text())
    assert (out / "runs.csv").read_text() == runs
    assert again["theta_m"] == first["theta_m"]
    # the resume simulated nothing: its own time is small, and the campaign's wall time is the
    # first run's plus it (the record keeps what the work cost)
    assert again["wall_s_this_run"] < 0.2 * first["wall_s"]
    assert again["wall_s"] == pytest.approx(first["wall_s"] + again["wall_s_this_run"],
                                            rel=1e-9)
    page = (tmp_path / "drep" / "index.html").read_text()
    assert "theta_m: the tilt tests" in page and "Smoke-test preset" not in page


@pytest.mark.slow
def test_a_rerun_with_another_plan_is_refused_and_names_what_differs(quick_campaign, capsys,
                                                                     tmp_path):
    """A campaign folder resumes only its own plan: its layers and shots would otherwise be
    reused for another one (here the Bond number and how bridges form)."""
    from dem.cli import main as dem_main

    out, _ = quick_campaign
    text = (Path(__file__).resolve().parents[1] / "dem" / "presets" / "wet_quick.toml").read_text()
    assert 'bridge_formation = "contact"' in text and "bond = 8.0" in text
    other = tmp_path / "other.toml"
    other.write_text(text.replace("bond = 8.0", "bond = 4.0")
                     .replace('bridge_formation = "contact"', 'bridge_formation = "reach"'))
    plan_before = (out / "dem" / "plan.json").read_text()
    assert dem_main(["campaign", "--preset", str(other), "--out", str(out), "--workers", "1",
                     "--quiet"]) != 0
    err = capsys.readouterr().err
    assert "holds a campaign of another plan" in err
    assert "layer.bond" in err and "layer.bridge_formation" in err and "another --out" in err
    assert (out / "dem" / "plan.json").read_text() == plan_before


@pytest.mark.slow
def test_tilt_test_integrates_the_same_layer_with_another_dt(quick_campaign, tmp_path):
    """tilt_test(dt_fraction=) (benchmarks/tilt_convergence.py) runs the layer as poured with
    another time step: half the dt, twice the steps over the same angles."""
    from dem.wetlayer.layer import tilt_test

    out, _ = quick_campaign
    plan = load_campaign_preset("wet_quick")
    spec = plan.spec(plan.W[-1], plan.seeds[0])  # a wet layer: it stands at 40-41 deg
    layer = out / "dem" / "layers" / f"W{plan.W[-1]:g}_s{plan.seeds[0]}" / "layer.npz"
    runs = [tilt_test(spec, layer, tmp_path / f"t{k}.npz", 20.0, 40.0, max_deg=41.0, threads=1,
                      dt_fraction=f)
            for k, f in enumerate((None, 0.5 * spec.dt_fraction))]
    assert not any(r["slipped"] for r in runs)
    start = json.loads(str(np.load(layer)["meta"]))  # the tilt counts on from the layer's clock
    steps = [r["steps"] - start["step"] for r in runs]
    elapsed = [r["t_s"] - start["t_s"] for r in runs]
    # each tilt ends at its first test (every_s = 1 ms) at or past max_deg, 41 deg: 0.05 s
    for r, t in zip(runs, elapsed, strict=True):
        assert r["theta_end_deg"] == 41.0 and 0.05 - 1e-9 <= t <= 0.05 + 1e-3 * (1 + 1e-6)
    dt = [t / n for t, n in zip(elapsed, steps, strict=True)]
    assert steps[0] > 100 and dt[1] == pytest.approx(0.5 * dt[0], rel=1e-9)


@pytest.mark.slow
def test_a_shot_whose_baseline_is_never_quiet_holds_to_the_limit_and_says_so(quick_campaign,
                                                                             tmp_path, capsys):
    out, summary = quick_campaign
    plan = load_campaign_preset("wet_quick")
    meta = json.loads(next((out / "dem" / "shots").glob("DEM-*-00.json")).read_text())
    spec = plan.spec(meta["W"], meta["seed"])
    # a demand no record meets (departure <= -1 sd): held window after window up to the limit
    res = impact_shot(spec, meta["checkpoint"], tmp_path / "shot.npz", meta["theta_deg"], 1.0,
                      creep_s=0.0, pre_s=0.01, after_s=0.005, projectile_d=plan.projectile_d,
                      projectile_mass_kg=plan.projectile_mass_kg, threads=1, quiet_sigma=-1.0,
                      max_hold_s=0.02)
    assert res["hold_s"] == pytest.approx(0.02) and not res["baseline_quiet"]
    with np.load(tmp_path / "shot.npz") as z:  # the record keeps the last window only
        n_pre = int(np.sum(z["t_s"] <= 0))
    assert n_pre == int(round(0.01 / res["dt_s"]))
    # the CLI warns of such a shot
    from dem.cli import _print_campaign

    bad = json.loads(json.dumps(summary))
    bad["shots"]["holds"].update(not_quiet=["DEM-X"], max_departure_sigma=9.1)
    _print_campaign(bad)
    err = capsys.readouterr().err
    assert "DEM-X was still not quiet after the longest hold (departures up to 9.1 sd)" in err


def _shot(a, th, seed, collapse, W=0.0069):
    return {"alpha_peak_dem_mps2": a, "theta_deg": th, "seed": seed, "W": W,
            "outcome": "collapse" if collapse else "crater"}


def test_k_by_counting_finds_the_block_models_boundary():
    from dem.wetlayer.campaign_report import k_scan, realisation_scans

    g = 9.80665
    # theta_m = 60, theta = 30: the boundary (paper, block model) k alpha = g sin 30 / sin 60
    # = 5.662 m/s2; craters up to 19 m/s2, collapses from 21: k in (5.662/21, 5.662/19]
    shots = [_shot(a, 30.0, 1, a > 20) for a in (10, 15, 19, 21, 30)]
    res = k_scan(shots, lambda s: 60.0, g)
    edge = g * 0.5 / math.sin(math.radians(60))
    assert res["misclassified"] == 0 and res["n"] == 5 and res["n_collapse"] == 2
    step = 10 ** (3 / 600)  # the grid's ratio
    assert edge / 21 <= res["k_low"] < edge / 21 * step
    assert edge / 19 / step < res["k_high"] <= edge / 19
    # one shot on the wrong side of every boundary that fits the others: one misclassified
    res = k_scan(shots + [_shot(12, 30.0, 1, True)], lambda s: 60.0, g)
    assert res["misclassified"] == 1
    # two realisations whose layers slipped at other angles: each its own k
    shots2 = [_shot(a, 40.0, 2, a > 20) for a in (10, 15, 19, 21, 30)]
    slip = {(0.0069, 1): 60.0, (0.0069, 2): 50.0}
    rows = realisation_scans(shots + shots2, slip, g)
    assert [r["n"] for r in rows] == [5, 5] and "seed) 1 alone" in rows[0]["theta_m"]
    edge2 = g * math.sin(math.radians(10)) / math.sin(math.radians(50))
    assert edge2 / 21 <= rows[1]["k_low"] < edge2 / 21 * step
    assert realisation_scans(shots, slip, g) == []


def test_own_angle_fit_recovers_k_from_block_model_shots(rng):
    """own_angle_fits (labkit's probit likelihood, each shot's theta_m its own layer's slip
    angle): shots drawn from the block model (paper: collapse where k alpha_peak > g sin(theta_m
    - theta) / sin(theta_m), threshold scatter s) on 3 layers that slipped at 55, 62 and 70 deg,
    k = 0.03, s = 0.5 m/s2: the fit of all the shots holds 0.03 in its 95 % interval and lies
    within 10 % of it, each layer's alone within 25 %; a fourth layer that never slipped gives
    its shots no angle."""
    from dem.wetlayer.campaign_report import own_angle_fits

    g, k, s_true = 9.80665, 0.03, 0.5
    slip = {(0.0069, 1): 55.0, (0.0069, 2): 62.0, (0.0069, 3): 70.0, (0.0069, 4): None}
    shots = []
    for (W, seed), tm in slip.items():
        tm_draw = 60.0 if tm is None else tm
        for _ in range(60):
            th = rng.uniform(tm_draw - 25.0, tm_draw - 2.0)
            a = rng.uniform(10.0, 150.0)
            edge = g * math.sin(math.radians(tm_draw - th)) / math.sin(math.radians(tm_draw))
            shots.append(_shot(a, th, seed, k * a - edge + rng.normal(0, s_true) > 0, W))
    rows = own_angle_fits(shots, slip, g)
    assert [r["shots"] for r in rows] == ["all"] + [f"realisation (seed) {i} alone"
                                                    for i in (1, 2, 3, 4)]
    assert rows[0]["n"] == 180 and rows[0]["no angle"] == 60
    assert rows[4]["n"] == 0 and rows[4]["status"] == "too_few"
    lo, hi = map(float, rows[0]["k95"].split("-"))
    assert rows[0]["status"] == "fit" and lo < k < hi and abs(rows[0]["k"] / k - 1) < 0.1
    for r in rows[1:4]:  # 60 shots each: k within 25 % (the 55 and 70 deg layers given
        # each other's angle: k x2.0 and x0.24)
        assert r["status"] == "fit" and abs(r["k"] / k - 1) < 0.25, r
        assert 0 < r["collapse"] < r["n"] and r["k_low"] < r["k"] < r["k_high"]
    assert own_angle_fits(shots[:60], slip, g)[0]["shots"] == "all"  # one seed: one row
    assert len(own_angle_fits(shots[:60], slip, g)) == 1


@pytest.mark.slow
def test_a_tap_below_the_slip_angle_leaves_the_layer_standing_as_its_control_does(
        quick_campaign, tmp_path, monkeypatch):
    """Issue 21, item 0: a shot touches the layer only through its projectile. A tap (the
    projectile at 1 mm/s) 8.8 deg below the layer's slip angle leaves it standing, as its
    control (the projectile placed at rest) does, to within 0.002 d of the same displacement.
    What the shots did before, the engine's arrays allocated anew when the projectile was
    added (every spring and most bridges lost), collapses the same layer at the same angle
    (measured: 0.65 d at 56 deg, 2.19 d at 58 deg; the issue saw 2.1 d at 58 deg)."""
    from dem.simulation import Simulation

    out, _ = quick_campaign
    plan = load_campaign_preset("wet_quick")
    W = plan.W[-1]
    tilt = json.loads((out / "dem" / "layers" / f"W{W:g}_s1" / "tilt.json").read_text())
    th = 57.0
    assert 8.0 <= tilt["theta_slip_deg"] - th <= 10.0
    spec = plan.spec(W, 1)
    cp = tilt["checkpoints"][f"{th:g}"]
    kw = dict(after_s=0.25, projectile_d=plan.projectile_d,
              projectile_mass_kg=plan.projectile_mass_kg, threads=1)
    tap = impact_shot(spec, cp, tmp_path / "tap.npz", th, 1e-3, **kw)
    control = impact_shot(spec, cp, tmp_path / "control.npz", th, 0.0, **kw)
    assert tap["outcome"] == control["outcome"] == "crater"
    assert abs(tap["mean_downslope_d"]) < 0.01 and abs(control["mean_downslope_d"]) < 0.01
    assert abs(tap["mean_downslope_d"] - control["mean_downslope_d"]) < 0.002
    # both fell the same ~0.7 mm into a pocket of the surface before they touched (the grain
    # under the axis lies off it) and hit at the same ~0.09 m/s: a tap either way
    assert tap["impact_speed_mps"] < 0.1
    assert tap["impact_speed_mps"] == pytest.approx(control["impact_speed_mps"], rel=0.01)

    def reset(self, x, v, r, m, kind):  # the shots' old way: state appended, arrays anew
        i = self.state.append(x, v, r, m, kind)
        self._alloc()
        return i

    monkeypatch.setattr(Simulation, "add_particle", reset)
    old = impact_shot(spec, cp, tmp_path / "old.npz", th, 1e-3, **kw)
    assert old["outcome"] == "collapse" and old["mean_downslope_d"] > 0.5


def _profile_layer(disp_of_height, n=600, d=0.01, rng=None):
    """A layer of grains 0.5-6 d above the glued beads' tops (z = d) whose downslope
    displacement at the slip is disp_of_height(h [d]) [d], and 50 glued beads."""
    from dem.state import FIXED

    rng = rng or np.random.default_rng(3)
    h = rng.uniform(0.5, 6.0, n)
    x0 = np.column_stack([rng.uniform(0, 16, n) * d, rng.uniform(0, 12, n) * d, d + h * d])
    x1 = x0.copy()
    x1[:, 0] += disp_of_height(h) * d
    beads = np.column_stack([rng.uniform(0, 16, 50) * d, rng.uniform(0, 12, 50) * d,
                             np.full(50, 0.5 * d)])
    kind = np.r_[np.zeros(n, np.int8), np.full(50, FIXED, np.int8)]
    return ({"spec": {"grain_d_m": d}},
            {"x_start": np.vstack([x0, beads]), "x_end": np.vstack([x1, beads]), "kind": kind})


@pytest.mark.parametrize("disp, mode, h_half", [
    (lambda h: np.full_like(h, 0.8), "slides on the base", None),  # a rigid block
    (lambda h: np.clip(h - 1.0, 0, 1) * 0.8, "shear above the first grain layer", 1.5),
    (lambda h: np.clip(h - 2.5, 0, 1) * 0.8, "shear inside the layer", 3.0),
    (lambda h: np.clip(h - 4.5, 0, 1) * 2.0, "surface flow", 5.0),
])
def test_the_failure_mode_is_named_from_the_displacement_profile(disp, mode, h_half):
    """Profiles built by hand: a block that slides whole on the beads (the lab's wet mode), a
    shear plane just above the bottom grains (what the DEM's "block" layers do), one inside,
    and a surface flow (a dry pile); the mode and the height of half the top's displacement."""
    from dem.wetlayer.campaign_report import failure_profile

    fp = failure_profile(*_profile_layer(disp))
    assert fp["mode"] == mode
    if h_half is not None:
        assert fp["h_half_d"] == pytest.approx(h_half, abs=0.5)  # 1-d bins


def test_the_critical_acceleration_and_the_outcome_at_fixed_distance():
    from dem.wetlayer.campaign_report import outcome_by_distance
    from labkit.model import collapse_margin as critical_acceleration

    g = 9.80665
    # a_c = g (cos theta - sin theta / tan theta_m) (paper, block model), by hand at 60 / 66 deg
    want = g * (math.cos(math.radians(60)) - math.sin(math.radians(60))
                / math.tan(math.radians(66)))
    assert critical_acceleration(60.0, 66.0, g) == pytest.approx(want, rel=1e-12)
    assert critical_acceleration(66.0, 66.0, g) == pytest.approx(0.0, abs=1e-12)
    # at 3 deg below: collapse above 20 m/s2 (a threshold misclassifies none, against 2 if the
    # peak is ignored); at 5 deg below: outcomes unrelated to the peak (it does no better)
    shots = [_shot(a, 63.0, 1, a > 20) for a in (5, 10, 30, 40)]
    shots += [_shot(a, 61.0, 1, c) for a, c in ((5, True), (10, False), (30, True), (40, False))]
    rows = outcome_by_distance(shots, lambda s: 66.0, lambda s: s["alpha_peak_dem_mps2"])
    near, far = rows
    assert near["misclassified by it"] == 0 and near["misclassified ignoring the peak"] == 2
    assert near["best threshold [m/s2]"] == 10
    assert far["misclassified by it"] == far["misclassified ignoring the peak"] == 2


def test_longest_hold_tie_does_not_depend_on_task_order():
    """The summary's longest hold: two shots held equally long (holds are whole windows) give
    the first run_id whichever task ended first (a rerun of wet_quick named the other one)."""
    from dem.wetlayer.campaign import _holds

    def shot(run_id, hold):
        return {"run_id": run_id, "hold_s": hold, "creep_s": 0.05, "quiet_sigma": 6.0,
                "baseline_quiet": True, "baseline_departure_sigma": 1.0}

    a = [shot("DEM-b", 0.09), shot("DEM-a", 0.09), shot("DEM-c", 0.05)]
    assert _holds(a)["longest_run_id"] == "DEM-a"
    assert _holds(a[::-1])["longest_run_id"] == "DEM-a"
    assert _holds([shot("DEM-b", 0.10), *a[1:]])["longest_run_id"] == "DEM-b"
