"""alpha_peak and onset accuracy of the default reduction on synthetic 50 kS/s shots.

    python benchmarks/pick_accuracy.py [--shots 500]

Prints bias, standard deviation and largest error of alpha_peak (relative) and the largest
onset error, at SNR 100 and at the lab's SNR (8 m/s2 over 6 mm/s2 noise).
"""

import argparse

import numpy as np

from labkit.reduce import reduce_samples
from labkit.synth import SynthConfig, synth_waveform


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--shots", type=int, default=500)
    a = ap.parse_args(argv)
    rng = np.random.default_rng(3)
    for A, noise in ((0.6, 6e-3), (8.0, 6e-3)):
        errs, onset = [], []
        for _ in range(a.shots):
            o = rng.uniform(5e-3, 10e-3)
            _, x = synth_waveform(A, o, SynthConfig(noise_mps2=noise, duration_s=0.05), rng)
            r = reduce_samples(x, 5e4)
            errs.append(r.alpha_peak_mps2 / A - 1)
            onset.append(r.onset_s - o)
        e = np.array(errs)
        print(f"SNR {A / noise:6.0f}: alpha_peak bias {100 * e.mean():+.3f} %, sd {100 * e.std():.3f} %, "
              f"max {100 * np.abs(e).max():.3f} %; onset max error {1e6 * np.max(np.abs(onset)):.1f} us "
              f"({a.shots} shots)")


if __name__ == "__main__":
    main()
