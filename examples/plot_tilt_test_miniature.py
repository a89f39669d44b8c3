"""
A wet layer's tilt test in miniature
====================================

How the DEM measures theta_m as the lab does: a layer is poured on a glued rough base, wetted
(liquid bridges at every contact, the pendular regime's Willett force), and tilted at a steady
rate until it slips (its mean downslope displacement passes half a grain). Here a dry and a wet
layer poured as 8 x 6 x 3 grains of 10 mm (139 grains, 4.2 d above the base as measured), one
realisation each, tilted at 10 deg/s from 15 deg (:func:`dem.wetlayer.layer.prepare_layer`,
:func:`dem.wetlayer.layer.tilt_test`).

A layer this small and thin is a sketch, not a measurement: one realisation of it moves its
slip angle by several degrees, and the campaigns use 1,111 grains and several seeds. The
presets' bond number of 8 would hold a 3-grain layer past 89 deg; the wet layer here has 4.
"""

import math
import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from dem.state import FIXED
from dem.wetlayer.layer import LayerSpec, prepare_layer, tilt_test

work = Path(tempfile.mkdtemp())
size = dict(length_d=8.0, width_d=6.0, thickness_d=3.0, base_length_d=20.0, seed=1,
            bridge_formation="contact")
layers = {"dry (W = 0)": LayerSpec(W=0.0, **size),
          "wet (W = 0.0069, Bo = 4)": LayerSpec(W=0.0069, bond=4.0, **size)}
results = {}
for name, spec in layers.items():
    info = prepare_layer(spec, work / f"{spec.W}.npz")
    meta = tilt_test(spec, work / f"{spec.W}.npz", work / f"tilt_{spec.W}.npz",
                     rate_deg_per_s=10.0, start_deg=15.0)
    results[name] = meta
    print(f"{name}: {info['grains']} grains, {info['thickness_d']:.2f} d thick; slipped at "
          f"{meta['theta_slip_deg']:.1f} deg ({meta['mode']} failure), "
          f"{meta['steps']} steps in {meta['wall_s']:.1f} s")
print(f"Coulomb's angle of the grains' friction, atan(mu = {layers['dry (W = 0)'].mu_pp}): "
      f"{math.degrees(math.atan(layers['dry (W = 0)'].mu_pp)):.1f} deg")

# %%
# The tilt traces: the layer's mean downslope displacement, and that of its bottom and top
# thirds, against the angle; the test ends where the mean passes half a grain.
d = layers["dry (W = 0)"].grain_d_m
fig, axes = plt.subplots(1, 2, figsize=(9, 3.4), sharey=True, constrained_layout=True)
for ax, (name, spec) in zip(axes, layers.items(), strict=True):
    with np.load(work / f"tilt_{spec.W}.npz") as z:
        th = z["trace_theta_deg"]
        for key, label in (("trace_mean_m", "mean"), ("trace_bottom_m", "bottom third"),
                           ("trace_top_m", "top third")):
            ax.plot(th, z[key] / d, label=label)
    ax.axhline(0.5, color="grey", lw=0.8, ls=":")
    ax.axvline(results[name]["theta_slip_deg"], color="k", lw=0.8, ls="--")
    ax.set(xlabel=r"tilt $\theta$ [deg]", title=name)
axes[0].set_ylabel("downslope displacement [d]")
axes[1].legend(loc="upper left", fontsize=8)
plt.show()

# %%
# The wet layer seen from the side, at the start of the tilt and at its slip (every grain to
# scale; the glued base grey), in the layer's own frame.
spec = layers["wet (W = 0.0069, Bo = 4)"]
with np.load(work / f"tilt_{spec.W}.npz") as z:
    kind, frames = z["kind"], (z["x_start"], z["x_end"])
with np.load(work / f"{spec.W}.npz") as z:  # the layer's checkpoint: radii, in id order
    r = z["r"][np.argsort(z["ids"])]
fig, axes = plt.subplots(2, 1, figsize=(9, 4.2), sharex=True, constrained_layout=True)
slip_deg = results["wet (W = 0.0069, Bo = 4)"]["theta_slip_deg"]
for ax, x, title in zip(axes, frames, ("start, 15 deg", f"slip, {slip_deg:.1f} deg"), strict=True):
    for xi, zi, ri, ki in zip(x[:, 0] / d, x[:, 2] / d, r / d, kind, strict=True):
        ax.add_patch(plt.Circle((xi, zi), ri, color="0.6" if ki == FIXED else "tab:blue",
                                alpha=0.6, lw=0))
    top = max(f[:, 2].max() for f in frames) / d + 0.8
    ax.set(aspect="equal", ylim=(-0.2, top), ylabel="z [d]")
    ax.set_title(title + " (grey: the glued base)", loc="left", fontsize=9)
axes[1].set(xlim=(x[:, 0].min() / d - 1, x[:, 0].max() / d + 1), xlabel="x, downslope [d]")
plt.show()
