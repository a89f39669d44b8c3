"""
Which part of the pulse collapses the layer: peak or sliding block
==================================================================

The paper's block model is pseudo-static: a shot collapses the layer when k alpha_peak
exceeds the critical acceleration a_c. Newmark's sliding block (1965) lets the layer slide
while k a(t) > a_c and stop after: a longer pulse of the same peak slides farther. Here a
campaign is drawn whose outcomes follow the sliding block, pulses 0.25-1 ms long, and the
four criteria are fitted to it with one likelihood; then the question one level up, whether
the peak or the pulse's time course decides.
"""

import math

import matplotlib.pyplot as plt
import numpy as np

from labkit.model import compare_criteria, newmark_displacement, pulse_features
from labkit.synth import SynthConfig, clean_pulse, draw_shots, theta_m_truth

# %%
# Two pulses of one peak and different lengths against one critical level: the slide.
fs = 5e4
cfg = SynthConfig()
for tau in (0.25e-3, 1e-3):
    a = clean_pulse(8.0, tau, cfg)
    d, v = newmark_displacement(0.034 * a, 1 / fs, 0.2, math.tan(math.radians(68.4)))
    print(f"tau = {tau * 1e3:.2f} ms: slide {d * 1e9:.2f} nm, top speed {v * 1e6:.1f} um/s")

# %%
# A campaign decided by the sliding block (D_c = 10 nm), shots on theta_m's plateau.
cfg = SynthConfig(pulse_s_range=(0.25e-3, 1e-3), criterion="newmark",
                  critical_displacement_m=1e-8)
rng = np.random.default_rng(3)
shots = draw_shots(cfg, rng)
shots = shots[shots["W"] >= 0.0069]
feats = [pulse_features(clean_pulse(a, t, cfg) + rng.normal(0, 6e-3, 4750), fs)
         for a, t in zip(shots["alpha_peak_true_mps2"], shots["pulse_s"], strict=True)]
tm = float(theta_m_truth(0.01, cfg))
cmp = compare_criteria(feats, shots["theta_deg"], shots["outcome"] == "collapse", tm)
for name, f in cmp["criteria"].items():
    print(f"{name:8s} k = {f['k']:.4g} ({f['k_low']:.3g} - {f['k_high']:.3g})  "
          f"AIC {f['aic']:.2f}  misclassified {len(f['misclassified'])} of {f['n']}")
print(cmp["verdict"])
# one level up, the paper's question: the peak, or the pulse's time course at all?
print("peak or time course:", cmp["peak_or_time_course"]["verdict"])

# %%
# The peak criterion's view: the outcomes against alpha_peak and the distance below theta_m,
# coloured by each pulse's duration. Under the sliding block, short pulses need a higher peak.
fig, ax = plt.subplots(figsize=(6, 3.8))
c = shots["outcome"] == "collapse"
sc = ax.scatter(tm - shots["theta_deg"], shots["alpha_peak_true_mps2"], c=1e3 * shots["pulse_s"],
                marker="o", s=np.where(c, 60, 18), cmap="viridis")
fig.colorbar(sc, ax=ax, label="pulse duration [ms]")
ax.set(xlabel=r"$\theta_m - \theta$ [deg]", ylabel=r"$\alpha_{peak}$ [m/s$^2$]",
       title="large markers: collapse", xscale="log")
plt.show()
