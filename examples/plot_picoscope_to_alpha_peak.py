"""
A PicoScope export to alpha_peak, with its processing history
=============================================================

A shot's record as a PicoScope writes it (a units row, mV, a time axis in ms), read into an
ObsPy Trace in m/s2, its pre-impact baseline removed and alpha_peak picked; every step is in
the trace's ``stats.processing``.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from labkit.io import read_waveform
from labkit.reduce import reduce_trace
from labkit.synth import SynthConfig, synth_waveform

# %%
# A synthetic shot: a 7.5 m/s2 downward pulse of 1 ms at t = 6 ms, white noise of 6 mm/s2,
# written as a PicoScope CSV (mV at 10 mV per m/s2; time in ms; a units row).
cfg = SynthConfig()
t, x = synth_waveform(7.5, 6e-3, cfg, np.random.default_rng(1))
folder = Path(tempfile.mkdtemp())
path = folder / "shot_pico.csv"
rows = "\n".join(f"{1e3 * ti:.5f},{xi * cfg.sensitivity_mV_per_mps2:.4f}" for ti, xi in zip(t, x, strict=True))
path.write_text("Time,Channel A\n(ms),(mV)\n\n" + rows + "\n")
print(path.read_text()[:120])

# %%
# Read and reduce. The reader sniffs the dialect and converts mV to m/s2 with the sensitivity.
tr = read_waveform(path, sensitivity_mV_per_mps2=cfg.sensitivity_mV_per_mps2)[0]
res = reduce_trace(tr)
print(f"alpha_peak = {res.alpha_peak_mps2:.4f} m/s2 (true 7.5) at t = {res.t_peak_s * 1e3:.3f} ms")
print("\n".join(tr.stats.processing))

# %%
# The record around the onset: the baseline window (green), the onset (orange), the peak (red).
fs = tr.stats.sampling_rate
tt = res.baseline_window_s
time = tr.stats.labkit.time_origin_s + np.arange(tr.stats.npts) / fs
fig, ax = plt.subplots(figsize=(7, 3.2))
ax.plot(1e3 * time, tr.data, lw=0.7, color="0.2")
ax.axvspan(1e3 * tt[0], 1e3 * tt[1], color="tab:green", alpha=0.2, label="baseline window")
ax.axvline(1e3 * res.onset_s, color="tab:orange", label="onset")
ax.plot(1e3 * res.t_peak_s, -res.alpha_peak_mps2, "v", color="tab:red", label=r"$\alpha_{peak}$")
ax.set(xlim=(0, 20), xlabel="t [ms]", ylabel="acceleration [m/s$^2$]")
ax.legend(loc="lower right", fontsize=8)
plt.show()
