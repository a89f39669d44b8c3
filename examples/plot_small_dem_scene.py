"""
A small DEM scene, run and looked at
====================================

The preset ``dem/presets/small_impact.toml`` made smaller (300 frictionless spheres of
10 mm poured into a roofless cylinder, then one identical sphere at 10 m/s), run stage by
stage with :func:`dem.run.run_scene` as ``dem run`` does: the bed after the pour, the peak
downward contact acceleration in bins of depth on the axis (the paper's observable, its
Fig. 3a in miniature), and the energy the impact leaves in the bed. The scene declares its
effects (Hooke contacts, gravity, walls, two probes); only those are compiled and run.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

import dem
from dem.run import run_scene
from dem.scene import load_scene

preset = Path(dem.__file__).parent / "presets" / "small_impact.toml"
text = (preset.read_text().replace("count = 600", "count = 300")
        .replace("min_time_s = 0.15", "min_time_s = 0.08")
        .replace("ke_threshold_J = 1e-7", "ke_threshold_J = 1e-6"))
folder = Path(tempfile.mkdtemp())
(folder / "scene.toml").write_text(text)
scene = load_scene(folder / "scene.toml")
summary = run_scene(scene, folder / "run", progress=False)
for s in summary["stages"]:
    print(f"{s['kind']}: {s['steps']} steps in {s['wall_s']:.2f} s")

# %%
# The bed after the impact, seen from the side (every sphere to scale), and the peak
# downward acceleration on the axis against depth (z bins of 2 d from the surface).
with np.load(folder / "run" / "stage_01_impact.npz") as z:
    x, r = z["x"], z["r"]
    peak = z["probe_binned_max_down"]  # (r bins, z bins) [m/s2]
    diss = z["probe_energy_dissipated_J"]
d = 0.01
fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9, 3.6), constrained_layout=True)
for xi, zi, ri in zip(x[:, 0] / d, x[:, 2] / d, r / d, strict=True):
    ax1.add_patch(plt.Circle((xi, zi), ri, color="tab:blue", alpha=0.5, lw=0))
ax1.set(xlim=(-5.5, 5.5), ylim=(0, x[:, 2].max() / d + 1), aspect="equal",
        xlabel="x [d]", ylabel="z [d]", title="the bed after the impact (side view)")
zc = 2 * np.arange(peak.shape[1]) + 1
ax2.plot(zc, peak[0], "o-", label="on the axis (r < d)")
ax2.set(xlabel="depth below the surface, bin centre [d]", ylabel=r"peak $a_z$ [m/s$^2$]",
        yscale="log", title="peak downward contact acceleration")
ax2.legend(fontsize=8)
plt.show()
print(f"energy dissipated during the impact: {diss[-1] * 1e3:.3f} mJ of "
      f"{0.5 * 1e-3 * 10**2 * 1e3:.0f} mJ brought in")
