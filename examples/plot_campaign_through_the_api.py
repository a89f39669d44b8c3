"""
A campaign from files to both phase diagrams and k, through the Python API
===========================================================================

What ``labkit report`` does, step by step as a notebook user calls it: a campaign folder (here
one written by :func:`labkit.synth.write_campaign`, in three lab dialects: canonical CSV,
PicoScope exports and miniSEED, with a known k = 0.034) is read and reduced shot by shot
(:func:`labkit.campaign.ingest_campaign`), every file accounted for in the manifest; then
theta_m, the conditions and both estimates of k (:func:`labkit.analysis.analyse_ingest`), and
the paper's two phase diagrams (:mod:`labkit.figures`).
"""

import json
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

from labkit.analysis import analyse_ingest, k_shots_text
from labkit.campaign import ingest_campaign
from labkit.figures import alpha_theta_diagram, theta_w_diagram, waveform_figure
from labkit.synth import write_campaign

# labkit's figures keep their legends outside the axes: save them whole, as the reports do
plt.rcParams["savefig.bbox"] = "tight"

folder = Path(tempfile.mkdtemp()) / "campaign"
write_campaign(folder, seed=1)
print(sorted(p.name for p in folder.iterdir()))

# %%
# Ingest: each run-sheet row read (whatever its format), its baseline removed and alpha_peak
# picked; every input appears in the manifest as accepted, rejected or ignored, with a reason.
ing = ingest_campaign(folder, progress=False, keep_examples=4)
print(ing.manifest["status"].value_counts().to_string())
print(ing.manifest.loc[ing.manifest["status"] != "accepted", ["input", "status", "reason"]]
      .to_string(index=False))
print(ing.shots[["run_id", "W", "theta_deg", "alpha_peak_mps2", "snr", "outcome"]].head())

# %%
# The analysis: theta_m per W and its plateau, the conditions (paper, Fig. 2a), k from the
# attenuation law (the paper's, linear error propagation) and k from the shots (the block
# model's likelihood, theta_m a nuisance parameter). Where the shots are perfectly separated k
# is a bound, and said so.
an = analyse_ingest(ing)
print(an.theta_m_tbl.to_string(index=False))
print(f"plateau theta_m = {an.plateau['mean_deg']:.2f} +/- {an.plateau['sem_deg']:.2f} deg "
      f"over {an.plateau['n_W']} water contents")
print(f"k from the attenuation law: {an.k_linear.k:.4f} +/- {an.k_linear.k_err:.4f}")
print(f"k from the shots: {k_shots_text(an.shot_fit)}")
k_true = json.loads((folder / "truth.json").read_text())["k"]
fit = an.shot_fit
print(f"the truth this campaign was drawn with: k = {k_true}; inside the 68 % interval: "
      f"{fit.k_low <= k_true <= fit.k_high}, inside the 95 % one: "
      f"{fit.k95[0] <= k_true <= fit.k95[1]} (a 68 % interval misses the truth in about a "
      "third of campaigns)")
for note in an.notes:
    print("note:", note)

# %%
# The theta-W phase diagram (paper, Fig. 2a): each condition's class, theta_m(W) above.
fig = theta_w_diagram(an.conditions, an.theta_m_tbl)
plt.show()

# %%
# The alpha_peak-theta diagram of the plateau's shots (paper, Fig. 2c) with both boundaries;
# the right panel zooms on the last degrees below theta_m, where the outcomes change.
plateau = an.shots[(an.shots["W"] >= an.w_range[0]) & (an.shots["W"] <= an.w_range[1])]
fig = alpha_theta_diagram(plateau, an.plateau["mean_deg"], k_att=an.k_linear, k_shots=an.shot_fit,
                          w_range=an.w_range)
plt.show()

# %%
# Where alpha_peak was read: a few of the reduced records, baseline removed, with the pick.
examples = [(rid, ex.trace, ex.result, ex.outcome) for rid, ex in ing.examples.items()]
fig = waveform_figure(examples)
plt.show()
