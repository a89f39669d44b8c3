"""The depth study (issue 21, item 5): the wet_depth preset's layers follow the rules it
states, a small two-depth study runs end to end through the dem CLI, labkit reads every shot
of every depth, and the study's report puts the two k of each depth side by side."""

from __future__ import annotations

import csv
import json
import math
import shlex
from pathlib import Path

import numpy as np
import pytest

from dem.scene import SceneError
from dem.wetlayer.campaign import load_campaign_preset
from dem.wetlayer.layer import SURFACE_ROUGHNESS_D, footprint_for_depth, slab_bond_number
from labkit.attenuation import PAPER_ATTENUATION

ROOT = Path(__file__).resolve().parents[1]

# Two shallow depths, one layer each, a grid of two strong shots and a control: the pipeline,
# not the physics (a tilt from 50 deg at 20 deg/s, 0.1 s after each impact); ~25 s on 2 cores
SMALL = """
[campaign]
name = "DEM depth study (CI)"
W = [0.0069]
seeds = [1]
tilt_rate_deg_per_s = 20.0
tilt_start_deg = 50.0
checkpoint_step_deg = 1.0
shots_per_layer = 2
controls_per_layer = 1
shot_span_deg = 8.0
shot_gap_deg = 3.0
grid_gap_deg = [5.0]
grid_speed_mps = [1.0, 3.0]
speed_mean_mps = 1.0
speed_cv = 1.0
speed_max_mps = 4.0
projectile_d = 1.0
projectile_mass_kg = 0.001
after_s = 0.1
pulse_window_tc = 10.0
seed = 7
smoke_test = true

[layer]
bridge_formation = "contact"

[sensor]
noise_rms_mps2 = 0.006
cutoff_hz = 10000.0
order = 4
rate_hz = 50000.0

[[depth]]
thickness_d = 2.0
length_d = 9.0
width_d = 9.0
base_length_d = 20.0
bond = 3.0

[[depth]]
thickness_d = 4.0
length_d = 13.0
width_d = 13.0
base_length_d = 24.0
bond = 5.5
"""


def test_slab_bond_number_keeps_the_slab_laws_angle():
    """The Mohr-Coulomb slab on its base (Halsey & Levine 1998, PRL 80, 3141; Nowak et al.
    2005, Nature Phys. 1, 50): sin(theta) = mu cos(theta) + C d / h, with C proportional to
    the Bond number. With the (mu, C) fitted to the tilt tests of
    reports/benchmarks/tilt_thickness.json (Bo = 8, h the measured thickness), the Bond
    number slab_bond_number gives each thickness must put the slab at the same angle as the
    6 d layer: solved here for theta by bisection, independently of the rule's algebra."""
    fit = json.loads((ROOT / "reports/benchmarks/tilt_thickness.json").read_text())["slab_fit"]
    mu, C8 = fit["mu"], fit["C"]

    def theta(h_measured, bond):  # sin(t) - mu cos(t) = C d / h, root in (0, 90) deg
        rhs = C8 * bond / 8.0 / h_measured
        lo, hi = 0.0, math.pi / 2
        for _ in range(200):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if math.sin(mid) - mu * math.cos(mid) < rhs else (lo, mid)
        return math.degrees(lo)

    ref = theta(6.0 + SURFACE_ROUGHNESS_D, 8.0)
    for h in (3.0, 4.5, 12.0, 24.0):
        assert theta(h + SURFACE_ROUGHNESS_D, slab_bond_number(h)) == pytest.approx(ref, abs=1e-9)
    # and a thicker layer at the same Bond number slips lower (the size dependence itself)
    assert theta(12.4, 8.0) < ref - 10
    with pytest.raises(ValueError):
        slab_bond_number(0.0)


def test_footprint_puts_the_walls_where_the_profile_has_fallen_to_a_fifth():
    """The paper's law (Eq. 4: beta = beta0 Z~^-gamma2, beta0 = 0.33, gamma2 = 1.36): at the
    footprint's half side the Gaussian keeps <= 20 % of its axis value, one grain less and it
    keeps more (brute force over the side)."""
    b0, g2 = PAPER_ATTENUATION.beta0, PAPER_ATTENUATION.gamma2
    for h in (2.0, 3.0, 6.0, 12.0, 24.0):
        side = footprint_for_depth(h, b0, g2)
        beta = b0 * (h + SURFACE_ROUGHNESS_D) ** -g2
        amp = [math.exp(-beta * (s / 2) ** 2) for s in range(1, 200)]
        assert side == 1 + next(i for i, a in enumerate(amp) if a <= 0.20)
    # the paper's lab (Z~ = 70) would need a 79 d wide base: its 245 x 370 grain container
    # is three times wider, the reason its k is small
    assert footprint_for_depth(70.0 - SURFACE_ROUGHNESS_D, b0, g2) == 80


def test_the_wet_depth_preset_follows_its_stated_rules():
    plan = load_campaign_preset("wet_depth")
    subs = plan.depth_plans()
    assert [n for n, _ in subs] == ["depth_3d", "depth_6d", "depth_12d"]
    h = [s.spec(0.0, 0).thickness_d for _, s in subs]
    assert max(h) / min(h) >= 4  # the span
    for name, sub in subs:
        spec = sub.spec(0.0069, 1)
        side = footprint_for_depth(spec.thickness_d, PAPER_ATTENUATION.beta0,
                                   PAPER_ATTENUATION.gamma2)
        assert spec.length_d == spec.width_d == side, name
        assert spec.bond_number == pytest.approx(slab_bond_number(spec.thickness_d), abs=5e-3)
        assert spec.base_length_d == spec.length_d + 24
        assert sub.depths == () and sub.W == plan.W
    assert subs[-1][1].seeds == (1, 2) and subs[0][1].seeds == plan.seeds


@pytest.mark.parametrize("table, msg", [
    ("[[depth]]\nlength_d = 9.0\n", "missing key thickness_d"),
    ("[[depth]]\nthickness_d = 2.0\nthicknes_d = 3.0\n", "unknown key(s) ['thicknes_d']"),
    ("[[depth]]\nthickness_d = 2.0\n[[depth]]\nthickness_d = 2.0\n", "twice"),
])
def test_bad_depth_tables_are_named(tmp_path, table, msg):
    base = SMALL.split("[[depth]]")[0]
    p = tmp_path / "bad.toml"
    p.write_text(base + table)
    with pytest.raises(SceneError, match=None) as e:
        load_campaign_preset(p)
    assert msg in str(e.value) and "depth" in str(e.value)


@pytest.fixture(scope="module")
def small_study(tmp_path_factory):
    from dem.cli import main as dem_main

    tmp = tmp_path_factory.mktemp("depth")
    preset = tmp / "depth_small.toml"
    preset.write_text(SMALL)
    out = tmp / "study"
    return preset, out, dem_main


def test_a_small_depth_study_runs_through_both_clis(small_study, capsys):
    from distributed import LocalCluster

    from labkit.cli import main as labkit_main

    preset, out, dem_main = small_study
    # on an existing Dask cluster (--scheduler), as a user with a cluster runs the deep layers
    with LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address=None) as cluster:
        assert dem_main(["campaign", "--preset", str(preset), "--out", str(out), "--scheduler",
                         cluster.scheduler_address, "--quiet"]) == 0
    printed = capsys.readouterr().out
    study = json.loads((out / "depth_study.json").read_text())
    assert [r["folder"] for r in study["depths"]] == ["depth_2d", "depth_4d"]
    assert study["failed"] == []
    for r in study["depths"]:
        # each depth is a campaign of its own, of its own geometry
        toml = (out / r["folder"] / "campaign.toml").read_text()
        assert f"container_width_mm = {r['layer']['width_d'] * 10:g}" in toml
        assert r["shots"]["impacts"] == 2 and r["task_wall_s"] > 0
        assert f"== {r['folder']}" in printed
    # the next steps printed run as printed: labkit on each depth, then the study's report
    nxt = printed.split("next:")[-1].split("report:")[0].strip().splitlines()
    assert len(nxt) == 3
    for line in nxt[:2]:
        argv = shlex.split(line)
        assert argv[:2] == ["labkit", "report"]
        assert labkit_main(argv[1:] + ["--quiet"]) == 0
        # every shot of every depth accepted by labkit, none rejected
        with open(Path(argv[4]) / "manifest.csv") as fh:
            rows = list(csv.DictReader(fh))
        wf = [x for x in rows if x["kind"] == "waveform"]
        assert len(wf) == 2 and all(x["status"] == "accepted" for x in wf), wf
        assert not [x for x in rows if x["status"] == "rejected"]
    argv = shlex.split(nxt[2])
    assert argv[:2] == ["dem", "campaign-report"]
    assert dem_main(argv[1:]) == 0
    page = (out / "report" / "index.html").read_text()
    for r in study["depths"]:
        assert (out / "report" / r["folder"] / "index.html").exists()
        assert f"href='{r['folder']}/index.html'" in page
    assert "not read" not in page  # labkit read both depths
    # one column per depth, a row per quantity; k from the law said to hardly move
    assert "<th style='text-align:left'>k from the law (1 sd)</th>" in page
    assert "k from the law is " in page and "at every depth here" in page
    # k from the law per depth, as labkit computed it for that depth's layer and base
    from dem.wetlayer.depth_report import depth_rows

    rows = depth_rows(out)
    for r in rows:
        kj = json.loads((out / r["folder"] / "labkit" / "k.json").read_text())
        assert r["k_law"] == kj["k_attenuation"]["linear"]["k"]
        assert r["read_by_labkit"] == 2
    # the depths are the declared ones, measured thicker by about the surface's roughness
    assert np.allclose([r["thickness_d"] for r in rows], [2.0, 4.0], atol=0.9)


def test_a_plan_stored_before_a_key_existed_resumes_only_where_it_holds_the_default():
    """The record's plan.json predates ``depths``: a resume of the same preset must not call it
    another plan, while a real change still is one (and is named)."""
    from dem.wetlayer.campaign import plan_differences

    now = load_campaign_preset("wet").to_dict()
    old = json.loads(json.dumps(now))
    del old["depths"], old["pulse_window_tc"]
    old["preset"] = "wet"
    assert plan_differences(old, now) == ["pulse_window_tc"]  # not at its default (10)
    old["pulse_window_tc"] = now["pulse_window_tc"]
    assert plan_differences(old, now) == []
    old["layer"] = {**old["layer"], "bond": 9.0}
    assert plan_differences(old, now) == ["layer.bond"]
    # the committed record's own plan resumes
    rec = json.loads((ROOT / "reports/dem_wet/campaign/dem/plan.json").read_text())
    assert plan_differences(rec, now) == []


def test_a_campaign_task_that_fails_is_listed_and_the_cli_exits_1(tmp_path, monkeypatch,
                                                                  capsys):
    """Issue 22: a task that raises (here one shot's impact, made to fail) is listed in the
    summary with its error, left out of the campaign's files, the others done; the CLI says
    it on stderr and exits 1. (An in-process Dask cluster, so that the failure injected here
    reaches the task.)"""
    from distributed import Client, LocalCluster

    import dem.wetlayer.campaign as campaign
    from dem.cli import main as dem_main

    one_depth = SMALL.split("[[depth]]")[0]  # the small study's first layer, alone
    preset = tmp_path / "one.toml"
    preset.write_text(one_depth.replace('[layer]\nbridge_formation = "contact"',
                                        '[layer]\nbridge_formation = "contact"\n'
                                        "thickness_d = 2.0\nlength_d = 9.0\nwidth_d = 9.0\n"
                                        "base_length_d = 20.0\nbond = 3.0"))
    real = campaign.impact_shot

    def flaky(spec, checkpoint, dem_path, theta, speed, **kw):
        if dem_path.endswith("-01.npz"):
            raise RuntimeError("injected: the shot's engine stopped")
        return real(spec, checkpoint, dem_path, theta, speed, **kw)

    monkeypatch.setattr(campaign, "impact_shot", flaky)
    out = tmp_path / "camp"
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        summary = campaign.run_campaign(preset, out, progress=False, client=client)
    assert [f["error"] for f in summary["failed"]] == [
        "RuntimeError: injected: the shot's engine stopped"]
    assert "DEM-W0069-s1-01" in summary["failed"][0]["task"]
    runs = (out / "runs.csv").read_text()
    assert "DEM-W0069-s1-00" in runs and "DEM-W0069-s1-01" not in runs
    assert summary["files"]["runs"] == 1
    # the CLI on that summary: the failure on stderr, exit 1
    monkeypatch.setattr(campaign, "run_campaign", lambda *a, **k: summary)
    assert dem_main(["campaign", "--preset", str(preset), "--out", str(out), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert "dem: task failed:" in err and "injected" in err
