"""
A simulated campaign, read like a lab's
=======================================

The DEM runs the experiment itself: wet layers are poured and tilted until they slip (their
theta_m), then shot at from checkpoints of their own tilt a few degrees below it; each shot's
record is the base grains' contact acceleration through a simulated accelerometer
(:mod:`dem.wetlayer.sensor`), put on the lab's clock and written as a lab CSV. The campaign
folder (``campaign.toml``, ``runs.csv``, ``theta_m.csv``, ``waveforms/``) is what a lab
writes, and labkit reads it as it reads a lab's: through the files, never through an import.

This is a miniature of ``dem campaign --preset wet_quick`` (one layer per water content, 4
shots each, layers of 8 x 6 x 3 grains, bond number 4; 17-24 s on 2 cores): too small for
a k, enough to see every step. The committed record of the full campaign (192 shots) is in
the results.
"""

import logging
import multiprocessing
import tempfile
import time
from pathlib import Path

import dask
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from dem.wetlayer.campaign import run_campaign
from labkit.analysis import analyse_ingest, k_shots_text
from labkit.campaign import ingest_campaign
from labkit.figures import alpha_theta_diagram, waveform_figure

# labkit's figures keep their legends outside the axes: save them whole, as the reports do
plt.rcParams["savefig.bbox"] = "tight"

preset = """
[campaign]
name = "DEM wet layer (gallery miniature)"
W = [0.0, 0.0069]
seeds = [1]
tilt_rate_deg_per_s = 10.0
tilt_start_deg = 15.0
checkpoint_step_deg = 1.0
shots_per_layer = 4
controls_per_layer = 1
shot_span_deg = 4.0
shot_gap_deg = 0.5
grid_gap_deg = [1.0, 3.0]
grid_speed_mps = [0.8, 4.0]
speed_mean_mps = 1.0
speed_cv = 1.0
speed_max_mps = 4.0
projectile_d = 1.0
projectile_mass_kg = 0.001
after_s = 0.1
rate_check_deg_per_s = 0.0
pulse_window_tc = 10.0
seed = 2026

[layer]
length_d = 8.0
width_d = 6.0
thickness_d = 3.0
base_length_d = 20.0
bridge_formation = "contact"
bond = 4.0

[sensor]
noise_rms_mps2 = 0.006
cutoff_hz = 10000.0
order = 4
rate_hz = 50000.0
"""
work = Path(tempfile.mkdtemp())
(work / "miniature.toml").write_text(preset)
# two Dask worker processes, as `dem campaign` starts; forked where the platform allows it (a
# script run by the docs build cannot be re-imported by spawned workers)
method = "fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn"
logging.getLogger("distributed").setLevel(logging.WARNING)  # the cluster's start and stop
t0 = time.perf_counter()
with dask.config.set({"distributed.worker.multiprocessing-method": method}):
    summary = run_campaign(work / "miniature.toml", work / "campaign", n_workers=2,
                           progress=False)
print(f"the DEM side: {time.perf_counter() - t0:.1f} s, {summary['shots']['impacts']} shots, "
      f"{summary['shots']['collapse']} collapsed, {len(summary['failed'])} tasks failed")
for row in summary["theta_m"]:
    print(f"  W = {row['W']:g}: the layer slipped at {row['theta_m_mean_deg']:.1f} deg "
          f"({', '.join(row['modes'])})")
folder = work / "campaign"
print(sorted(p.name for p in folder.iterdir()))
print((folder / "runs.csv").read_text().splitlines()[1])

# %%
# labkit reads the folder as a lab's: the manifest accounts for every file (the DEM's own
# files beside the lab's are listed as not referenced by the run sheet), and each record's
# alpha_peak is read on the side the campaign declares (campaign.toml says why: the grains'
# downward push, the attenuation law's own observable).
ing = ingest_campaign(folder, progress=False, keep_examples=2)
print(ing.manifest["status"].value_counts().to_string())
an = analyse_ingest(ing, w_range=(0.0, 0.0069), theta_m_mode="interpolated")
print(an.ingest.shots[["run_id", "W", "theta_deg", "speed_mps", "alpha_peak_mps2",
                       "outcome"]].to_string(index=False))
print(f"k from the attenuation law: {an.k_linear.k:.3f} +/- {an.k_linear.k_err:.3f}")
print(f"k from the shots: {k_shots_text(an.shot_fit)}")
for note in an.notes:
    print("note:", note)

# %%
# Two of the records as labkit reduced them (baseline removed, the pick marked), and the wet
# layer's shots on the alpha_peak-theta diagram below its own theta_m, with the boundary the
# block model draws from k from the law (the bound from the shots above uses both layers,
# each at its own theta_m, so it is not drawn on one layer's diagram).
examples = [(rid, ex.trace, ex.result, ex.outcome) for rid, ex in ing.examples.items()][:2]
fig = waveform_figure(examples, window_ms=(-1.0, 4.0))
plt.show()
wet = an.shots[an.shots["W"] == 0.0069]
theta_m_wet = float(an.theta_m_tbl.loc[an.theta_m_tbl["W"] == 0.0069, "theta_m_mean_deg"].iloc[0])
fig = alpha_theta_diagram(wet, theta_m_wet, k_att=an.k_linear, w_range=(0.0069, 0.0069))
plt.show()

# %%
# What a lab cannot see and the DEM can: how far each layer moved downslope after the shot
# (its grains' mean displacement, which decided the outcome), against the alpha_peak labkit
# read from the record.
rows = []
for p in sorted((folder / "dem" / "shots").glob("*.json")):
    s = pd.read_json(p, typ="series")
    if s["speed_mps"] > 0:
        rows.append({"run_id": s["run_id"], "motion_d": s["mean_downslope_d"]})
motion = pd.DataFrame(rows).merge(an.ingest.shots, on="run_id")
fig, ax = plt.subplots(figsize=(5.5, 3.6), constrained_layout=True)
for W, g in motion.groupby("W"):
    c = g["outcome"] == "collapse"
    ax.scatter(g["alpha_peak_mps2"], g["motion_d"], marker="o", label=f"W = {W:g}")
    ax.scatter(g.loc[c, "alpha_peak_mps2"], g.loc[c, "motion_d"], marker="x", color="k",
               s=60, label="collapse" if W == motion["W"].max() else None)
ax.set(xscale="log", xlabel=r"$\alpha_{peak}$ read by labkit [m/s$^2$]",
       ylabel="the layer's motion after the shot [d]")
ax.legend(fontsize=8, loc="upper left")
plt.show()
print(f"rank correlation of the motion with alpha_peak: "
      f"{np.corrcoef(motion['alpha_peak_mps2'].rank(), motion['motion_d'].rank())[0, 1]:.2f} "
      f"over {len(motion)} shots")
