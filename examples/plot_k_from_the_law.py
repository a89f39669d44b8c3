"""
k from an attenuation law, its error budget and what moves it
=============================================================

k = alpha_eff / alpha_peak is the mean over the container's base of the attenuated pulse,
exp(-beta r~^2) with beta = beta0 Z~^-gamma2 (the paper's Sec. 4.2). With the paper's law,
its 28 mm layer of 0.4 mm grains and its 98 mm x 148 mm base, k is 0.034; how it moves with
the layer's depth Z / d_g, and where its uncertainty comes from.
"""

import matplotlib.pyplot as plt
import numpy as np

from labkit.attenuation import PAPER_ATTENUATION
from labkit.model import k_from_attenuation

# %%
# The paper's case: linear propagation (with the beta0-gamma2 correlation) and Monte Carlo.
lin = k_from_attenuation(PAPER_ATTENUATION, method="linear")
mc = k_from_attenuation(PAPER_ATTENUATION, method="montecarlo", n_draws=50_000, seed=1)
print(f"linear: k = {lin.k:.4f} +/- {lin.k_err:.4f}")
print(f"Monte Carlo: median {mc.k:.4f}, 68 % interval {mc.k_low:.4f} - {mc.k_high:.4f}")
for name, share in lin.budget.items():
    print(f"  share of var(k) from {name}: {share:+.1%}")

# %%
# k against the layer's depth, with its 68 % band: deeper layers spread the pulse over more of
# the base, so the base's mean approaches its centre's value.
depths = np.geomspace(5, 200, 30)  # Z / d_g
est = [k_from_attenuation(PAPER_ATTENUATION, thickness_m=z * 0.4e-3) for z in depths]
k = np.array([e.k for e in est])
dk = np.array([e.k_err for e in est])
fig, ax = plt.subplots(figsize=(6, 3.5))
ax.fill_between(depths, k - dk, k + dk, color="tab:red", alpha=0.2, lw=0, label="68 % (linear)")
ax.plot(depths, k, color="tab:red", label="k from the paper's law")
ax.axvline(70, color="k", ls=":", lw=1, label="the paper's layer, Z / d_g = 70")
ax.set(xscale="log", yscale="log", xlabel=r"layer depth $Z / d_g$ [-]", ylabel="k [-]")
ax.legend(fontsize=8)
plt.show()
