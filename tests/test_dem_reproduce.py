"""The paper's DEM workflow: fits on synthetic data, Dask ensembles that resume, the quick
preset end to end on a smaller scene."""

import json
import math
import os
from pathlib import Path

import numpy as np
import pytest

from dem.bed.ensemble import ImpactSpec, plan_impacts, run_ensemble
from dem.bed.fit import fit_attenuation
from dem.bed.reproduce import load_preset, reproduce

D = 0.01
G = 9.80665


def synthetic_impacts(rng, alpha0=420.0, gamma1=2.73, beta0=0.33, gamma2=1.36, n=10, V=40.0,
                      scatter=0.1, nr=20, nz=11):
    """alpha~(r~, z~) from known parameters, 10 % multiplicative scatter per impact and bin."""
    T = math.sqrt(D / G)
    r = np.arange(nr) + 0.5
    z = 2 * np.arange(nz) + 1.0
    law = alpha0 * z[None, :] ** (-gamma1) * np.exp(-beta0 * z[None, :] ** (-gamma2) * r[:, None] ** 2)
    out = []
    for _ in range(n):
        noisy = law * np.exp(rng.normal(0, scatter, law.shape))
        out.append({"speed_mps": V, "max_down": noisy * V / T, "r_width_m": D, "z_width_m": 2 * D,
                    "axis_t": np.zeros(0), "axis_series": np.zeros((0, nz))})
    return out


def test_fits_recover_known_parameters_within_their_errors(rng):
    imp = synthetic_impacts(rng)
    fit = fit_attenuation(imp, D, D, 40.0, (10, 20), 17)
    law = fit.law
    err = law.stderr
    for name, true in (("alpha0", 420.0), ("gamma1", 2.73), ("beta0", 0.33), ("gamma2", 1.36)):
        assert abs(getattr(law, name) - true) < 3 * err[name], (name, getattr(law, name), err[name])
        assert err[name] > 0
    # alpha0 and gamma1 are strongly correlated (an extrapolation to z~ = 1)
    c = law.cov[0, 1] / math.sqrt(law.cov[0, 0] * law.cov[1, 1])
    assert c > 0.9
    assert not fit.warnings


@pytest.mark.parametrize("n", [4, 40])
def test_the_fits_errors_are_the_scatter_of_its_estimates(n):
    """The stated error is honest: over 100 realisations of the synthetic ensemble (n impacts
    a speed), gamma2's stderr (rms) is the sd of its estimates within 20 % (the sd of an sd
    from 100 draws: ~7 %; measured 0.0526 against 0.0503 at n = 4, 0.0121 against 0.0115 at
    40), and the 1-sigma interval covers the true 1.36 in 68 % of them within 3 binomial sd
    (measured 58 % and 62 %). (A single pair of fits, as this test was, says little: the
    error from 4 impacts is itself scattered, its ratio to 40's ran from 4 to 20 over seeds.)"""
    est, err = [], []
    for seed in range(100):
        law = fit_attenuation(synthetic_impacts(np.random.default_rng(1000 + seed), n=n),
                              D, D).law
        est.append(law.gamma2)
        err.append(law.stderr["gamma2"])
    est, err = np.array(est), np.array(err)
    assert math.sqrt(np.mean(err**2)) == pytest.approx(est.std(ddof=1), rel=0.2)
    cover = np.mean(np.abs(est - 1.36) < err)
    assert abs(cover - 0.6827) < 3 * math.sqrt(0.6827 * 0.3173 / 100)


def test_attenuation_json_from_a_fit_feeds_labkit_k(tmp_path, rng, capsys):
    """The file dem writes is the law labkit reads (every parameter and the covariance), and
    labkit's k from it is k_from_attenuation of the fitted law at the paper's layer."""
    from labkit.attenuation import AttenuationLaw
    from labkit.cli import main as labkit_main
    from labkit.model import k_from_attenuation

    law = fit_attenuation(synthetic_impacts(rng), D, D).law
    p = law.write_json(tmp_path / "attenuation.json")
    back = AttenuationLaw.read_json(p)
    np.testing.assert_array_equal(back.values, law.values)
    np.testing.assert_array_equal(back.cov, law.cov)
    assert labkit_main(["k", "--attenuation", str(p), "--json"]) == 0
    d = json.loads(capsys.readouterr().out)
    want = k_from_attenuation(law)
    assert d["k"] == pytest.approx(want.k, rel=1e-12)
    assert d["k_err"] == pytest.approx(want.k_err, rel=1e-12)
    assert 0.02 < d["k"] < 0.05  # the paper's law, recovered: 0.034 at its layer


SMALL = None


@pytest.fixture(scope="module")
def small_preset(tmp_path_factory):
    """The quick preset, smaller: 700 spheres in a cylinder of 5 d, 1 impact per speed."""
    text = (Path(__file__).resolve().parents[1] / "dem" / "presets" / "quick.toml").read_text()
    text = (text.replace("count = 2000", "count = 700").replace("radius_m = 0.08", "radius_m = 0.05")
            .replace("impacts_per_speed = 2", "impacts_per_speed = 1")
            .replace("duration_s = 1.5e-3", "duration_s = 0.6e-3")
            .replace("pour_min_time_s = 0.2", "pour_min_time_s = 0.15")
            .replace("r_bins = 8", "r_bins = 5").replace("fit_r_max = 6.0", "fit_r_max = 4.0"))
    p = tmp_path_factory.mktemp("preset") / "small.toml"
    p.write_text(text)
    return p


@pytest.fixture(scope="module")
def small_run(small_preset, tmp_path_factory):
    """The small preset through `dem reproduce`'s CLI (issue 22: its CLI was never run); the
    summary is the run's reproduce.json, and the printed k for the lab is labkit's
    k_from_attenuation of the attenuation.json it wrote."""
    import contextlib
    import io

    from dem.cli import main as dem_main
    from labkit.attenuation import AttenuationLaw
    from labkit.model import k_from_attenuation

    out = tmp_path_factory.mktemp("run")
    report = tmp_path_factory.mktemp("report")
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert dem_main(["reproduce", "--preset", str(small_preset), "--out", str(out),
                         "--workers", "2", "--report", str(report), "--quiet"]) == 0
    printed = buf.getvalue()
    summary = json.loads((out / "reproduce.json").read_text())
    est = k_from_attenuation(AttenuationLaw.read_json(out / "attenuation.json"))
    assert f"k for the lab geometry: {est.k:.4f} +/- {est.k_err:.4f}" in printed
    assert f"report: {summary['report']}" in printed
    return out, report, summary


def test_quick_preset_end_to_end(small_run):
    out, report, summary = small_run
    assert summary["ensemble"]["done"] == 2 and not summary["ensemble"]["failed"]
    doc = json.loads((out / "attenuation.json").read_text())
    assert doc["format"] == "labkit-attenuation"
    assert set(doc["parameters"]) == {"alpha0", "gamma1", "beta0", "gamma2"}
    assert doc["fit_ranges"]["z_tilde"] == [2.0, 8.0] and doc["scene_hash"]
    for name in ("index.html", "fig3a_axis.png", "fig3b_radial.png", "fig3c_beta.png",
                 "fig2b_axis_time.png", "k.json"):
        assert (report / name).stat().st_size > 0
    z = np.load(out / "impact_v40_00.npz")
    assert z["max_down"].shape == (5, 5) and z["steps"] == 2000


def test_a_local_dask_cluster_runs_the_tasks_and_a_rerun_resumes(small_run, small_preset):
    out, _, _ = small_run
    doc, rep, _ = load_preset(small_preset)
    specs = plan_impacts(out, rep["speeds_mps"], rep["impacts_per_speed"], rep["impact_radius_m"],
                         doc["particles"]["seed"])
    before = {s.path: np.load(s.path)["max_down"].copy() for s in specs}
    Path(specs[1].path).unlink()  # as if interrupted before the second impact was written
    bad = ImpactSpec(40.0, 0.0, 0.0, 9, str(out / "no_such_dir" / "impact_v40_09.npz"))
    res = run_ensemble(out / "bed.npz", json.dumps(doc), specs + [bad], rep["duration_s"],
                       n_workers=2, progress=False)
    assert res["skipped"] == [specs[0].path]
    assert [r["path"] for r in res["done"]] == [specs[1].path]
    assert res["done"][0]["pid"] != os.getpid()  # it ran in a worker process
    assert len(res["failed"]) == 1 and "no_such_dir" in res["failed"][0]["path"]
    # the redone impact is identical to the first run's
    np.testing.assert_array_equal(np.load(specs[1].path)["max_down"], before[specs[1].path])


def test_preset_validation(tmp_path):
    from dem.scene import SceneError

    p = tmp_path / "p.toml"
    p.write_text("[particles]\ndiameter_m = 0.01\nmass_kg = 1e-3\ncount = 10\n"
                 "[contact]\nlaw = 'hooke'\nstiffness_Npm = 1e6\nrestitution = 0.9\n")
    with pytest.raises(SceneError, match=r"\[reproduce\] table"):
        load_preset(p)
    assert load_preset("paper")[1]["impacts_per_speed"] == 10


def test_dem_fit_solves_the_documented_least_squares_problem(small_run, tmp_path):
    """``dem fit`` against an independent solution of the problem dem/bed/fit.py documents
    (numpy's weighted polyfit for the two power laws in log space, scipy's curve_fit for the
    Gaussian at each depth, instead of lmfit), on the run's own ensemble profiles: the same
    four parameters to the optimisers' tolerance."""
    from scipy.optimize import curve_fit

    from dem.bed.fit import ensemble_profiles, load_impacts
    from dem.cli import main

    out, _, _ = small_run
    target = tmp_path / "refit.json"
    assert main(["fit", str(out), "--out", str(target)]) == 0
    doc = json.loads(target.read_text())
    par = {k: v["value"] if isinstance(v, dict) else v for k, v in doc["parameters"].items()}
    lo, hi = doc["fit_ranges"]["z_tilde"]
    r_max = doc["fit_ranges"]["r_tilde_max"]
    with np.load(out / "bed.npz") as z:
        d = json.loads(str(z["scene_toml"]))["particles"]["diameter_m"]
    # the projectile is one grain's size (dem.bed.reproduce.refit: diameter d for both)
    prof = ensemble_profiles(load_impacts(out), d, d)[doc["fit_speed_mps"]]

    def power_law(z, y, e):
        m = (z > lo) & (z < hi) & np.isfinite(y) & (y > 0)
        w = y[m] / e[m] if np.all(np.isfinite(e[m]) & (e[m] > 0)) else np.ones(m.sum())
        slope, icpt = np.polyfit(np.log(z[m]), np.log(y[m]), 1, w=w)
        return math.exp(icpt), -slope

    a0, g1 = power_law(prof.z_tilde, prof.mean[0], prof.sem[0])
    zs, betas, berrs = [], [], []
    for k, z in enumerate(prof.z_tilde):
        y, e = prof.mean[:, k], prof.sem[:, k]
        m = (prof.r_tilde <= r_max) & np.isfinite(y) & (y > 0)
        if m.sum() < 3:
            continue
        sig = e[m] if np.all(np.isfinite(e[m]) & (e[m] > 0)) else None
        slope, icpt = np.polyfit(prof.r_tilde[m] ** 2, np.log(y[m]), 1)
        (_, b), cov = curve_fit(lambda r, A, b: A * np.exp(-b * r**2), prof.r_tilde[m], y[m],
                                p0=(math.exp(icpt), max(-slope, 1e-6)), sigma=sig,
                                bounds=([0, 0], [np.inf, np.inf]), xtol=1e-14, ftol=1e-14)
        zs.append(z)
        betas.append(b)
        berrs.append(math.sqrt(cov[1, 1]))  # (scaled by the residuals, as lmfit's)
    # beta's power law weighted by the errors of beta (dem/bed/fit.py's docstring)
    b0, g2 = power_law(np.array(zs), np.array(betas), np.array(berrs))
    # the axis law is one linear least-squares problem: 1e-6. The betas come from nonlinear
    # fits that lmfit (leastsq, ftol 1.5e-8) stops earlier than curve_fit here, and their
    # errors weigh the beta law: measured 8e-6 relative on beta0, 4.5e-6 absolute on gamma2
    # (= 0.023 +/- 1.5 on this smoke-test bed: 3e-6 of its own error)
    for name, ref, rel, ab in (("alpha0", a0, 1e-6, 0), ("gamma1", g1, 1e-6, 0),
                               ("beta0", b0, 1e-4, 0), ("gamma2", g2, 0, 2e-5)):
        assert par[name] == pytest.approx(ref, rel=rel, abs=ab), name


# ------------------------------------------------------------ validity, several beds (issue 13)
def test_the_quick_presets_fit_says_it_is_no_law(small_run, capsys):
    """The small preset (a 5 d cylinder, fits over 2 < z~ < 8, 1 impact a speed): its
    attenuation.json is flagged, and dem fit says why in words."""
    from dem.cli import main

    out, report, summary = small_run
    doc = json.loads((out / "attenuation.json").read_text())
    assert doc["valid"] is False and doc["smoke_test"].startswith("a smoke test, not a law")
    failed = {c["check"]: c["message"] for c in doc["validity"] if not c["ok"]}
    assert "depth_range" in failed and "lies above z~ = 10" in failed["depth_range"]
    assert "impacts" in failed and "1 impact(s) at 40 m/s" in failed["impacts"]
    assert main(["fit", str(out), "--out", str(out / "again.json")]) == 0
    err = capsys.readouterr().err
    assert "dem: warning: the fit range 2 < z~ < 8" in err
    html = (report / "index.html").read_text()
    assert "a smoke test, not a law" in html and "FAILED" in html


def test_the_wall_check_names_the_bed_radius_needed(rng):
    from dem.bed.fit import validity_checks

    imp = synthetic_impacts(rng)
    for i in imp:
        i.update(impact_xy_m=np.array([0.005, 0.0]), surface_z_m=0.22)
    fit = fit_attenuation(imp, D, D, 40.0, (10, 20), 17)
    scene = {"particles": {"diameter_m": D},
             "walls": [{"type": "plane", "point_m": [0, 0, 0], "normal": [0, 0, 1]},
                       {"type": "cylinder", "radius_m": 0.08}]}
    wall = {c["check"]: c for c in validity_checks(fit, imp, scene)}["wall"]
    assert not wall["ok"] and wall["amplitude_at_wall"] > 0.5
    # beta(19) = 0.33 * 19^-1.36 = 0.006: the Gaussian falls to 20 % at 16.4 d (+ 0.5 d offset)
    need = math.sqrt(math.log(5) / fit.law.beta(19.0)) + 0.5
    assert f"use a bed of radius >= {need:.0f} d" in wall["message"], wall["message"]
    scene["walls"][1]["radius_m"] = 0.25
    assert {c["check"]: c for c in validity_checks(fit, imp, scene)}["wall"]["ok"]


def test_combining_beds_keeps_the_scatter_between_them():
    from dem.bed.fit import combine_beds
    from labkit.attenuation import AttenuationLaw
    from labkit.model import k_from_attenuation

    fit_cov = np.diag([50.0, 0.1, 0.02, 0.04]) ** 2
    sd = np.sqrt(np.diag(fit_cov))
    # four beds whose beta0 and gamma2 scatter 3x more than their fit errors say (orthogonal
    # patterns), alpha0 and gamma1 not at all
    offs = np.array([[0, 0, 1, 1], [0, 0, -1, 1], [0, 0, 1, -1], [0, 0, -1, -1]], float)
    laws = [AttenuationLaw(*(np.array([250, 1.9, 0.32, 1.40]) + 3 * sd * o), cov=fit_cov)
            for o in offs]
    c = combine_beds(laws)
    np.testing.assert_allclose(c.values, [250, 1.9, 0.32, 1.40])
    # where the beds scatter, the mean's variance is S / N: by hand, beta0 at 0.32 +/- 0.06
    # and gamma2 at 1.40 +/- 0.12 over four beds give S = 4 x 0.06^2 / 3 = 0.0048 and
    # 4 x 0.12^2 / 3 = 0.0192, so 0.0012 and 0.0048; where they do not, the fits' alone:
    # 50^2 / 4 = 625 and 0.1^2 / 4 = 0.0025
    np.testing.assert_allclose(np.diag(c.cov), [625.0, 0.0025, 0.0012, 0.0048], rtol=1e-10)
    np.testing.assert_allclose(c.cov[2, 3], 0.0, atol=1e-15)  # (orthogonal patterns)
    k = k_from_attenuation(c)
    assert k.components["beds"] > 0.8 and k.components["fit"] == pytest.approx(
        1 - k.components["beds"], abs=1e-12)
    # beds that agree: the fit errors alone
    same = combine_beds([AttenuationLaw(250, 1.9, 0.32, 1.40, cov=fit_cov)] * 3)
    np.testing.assert_allclose(same.cov, fit_cov / 3)
    assert k_from_attenuation(same).components["beds"] == pytest.approx(0.0, abs=1e-12)


@pytest.mark.slow
def test_two_beds_end_to_end(small_preset, tmp_path):
    out = tmp_path / "two"
    s = reproduce(small_preset, out, n_workers=2, progress=False, report_dir=tmp_path / "rep",
                  beds=2)
    assert s["beds"] == 2 and s["bed_preparation"]["done"] == 2 and s["ensemble"]["done"] == 4
    a, b = (np.load(out / f"bed_0{k}" / "bed.npz") for k in (0, 1))
    assert not np.array_equal(a["x"], b["x"])  # independent beds
    doc = json.loads((out / "attenuation.json").read_text())
    assert doc["n_beds"] == 2 and len(doc["per_bed"]) == 2
    assert set(doc["covariance_components"]) == {"order", "fit", "beds"}
    assert "scatter between beds" in s["k_lab"]
    html = (tmp_path / "rep" / "index.html").read_text()
    assert "2 beds" in html and "combined" in html
    # a rerun does nothing again
    s2 = reproduce(small_preset, out, n_workers=2, progress=False, report_dir=tmp_path / "rep",
                   beds=2)
    assert s2["bed_preparation"]["done"] == 0 and s2["ensemble"]["done"] == 0
