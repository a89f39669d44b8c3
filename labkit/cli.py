"""``labkit``: the command line. Each subcommand parses, calls one workflow, prints.

Exit status: 0 success; 1 some inputs rejected (``ingest``, ``report``; everything good was
still written); 2 usage error or an unreadable input.
"""

from __future__ import annotations

import argparse
import json
import shlex
import sys
import time
from pathlib import Path

from . import __version__
from .constants import MM_TO_M
from .errors import LabkitError

__all__ = ["main"]


def _floats(text: str, n: int | None = None, sep: str = ",") -> list[float]:
    try:
        vals = [float(x) for x in text.replace("x", sep).replace("X", sep).split(sep) if x != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by '{sep}', got {text!r}") from None
    if n is not None and len(vals) != n:
        raise argparse.ArgumentTypeError(f"expected {n} numbers, got {text!r}")
    return vals


def _base_mm(text: str):
    return _floats(text, 2)


def _pair(text: str):
    return _floats(text, 2)


def _reduction_args(p):
    g = p.add_argument_group("reduction")
    g.add_argument("--onset-method", choices=["threshold", "stalta"], default=None)
    g.add_argument("--onset-sigma", type=float, default=None,
                   help="onset threshold in robust noise sigmas (default 8)")
    g.add_argument("--baseline", choices=["mean", "linear"], default=None,
                   help="baseline model of the pre-impact window (default mean)")
    g.add_argument("--baseline-window-ms", type=float, default=None,
                   help="length of the pre-impact window [ms] (default 5)")
    g.add_argument("--lowpass-hz", type=float, default=None,
                   help="zero-phase low-pass before picking [Hz] (default off)")
    g.add_argument("--no-refine", action="store_true",
                   help="no parabolic sub-sample refinement of the peak")
    g.add_argument("--min-snr", type=float, default=None, help="flag low_snr below this")


def _reduction_overrides(a) -> dict:
    kw = {}
    if a.onset_method:
        kw["onset_method"] = a.onset_method
    if a.onset_sigma is not None:
        kw["onset_threshold_sigma"] = a.onset_sigma
    if a.baseline:
        kw["baseline_mode"] = a.baseline
    if a.baseline_window_ms is not None:
        kw["baseline_window_s"] = a.baseline_window_ms * 1e-3
    if a.lowpass_hz is not None:
        kw["lowpass_hz"] = a.lowpass_hz
    if a.no_refine:
        kw["refine_peak"] = False
    if a.min_snr is not None:
        kw["min_snr"] = a.min_snr
    return kw


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="labkit", description="Impact-induced collapse of an inclined wet granular layer: "
        "from raw accelerometer shots to phase diagrams and the calibrated block model.")
    p.add_argument("--version", action="version", version=f"labkit {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")

    s = sub.add_parser("pick", help="reduce one waveform file and print alpha_peak")
    s.add_argument("file", type=Path)
    s.add_argument("--json", action="store_true", help="print JSON (a list for several traces)")
    s.add_argument("--unit", choices=["m/s^2", "g", "V", "mV"], default="m/s^2",
                   help="sample unit when the file's header does not say (default m/s^2)")
    s.add_argument("--time-unit", choices=["s", "ms", "us"], default="s",
                   help="time unit when the header does not say (default s)")
    s.add_argument("--sensitivity-mv-per-mps2", type=float, default=None,
                   help="sensor sensitivity [mV/(m/s2)] for voltage samples")
    s.add_argument("--polarity", choices=["negative", "positive", "any"], default="negative",
                   help="expected sign of the impact spike (default negative)")
    _reduction_args(s)

    s = sub.add_parser("ingest", help="check and reduce a campaign folder into shots.csv")
    s.add_argument("campaign", type=Path)
    s.add_argument("--out", type=Path, required=True, help="output folder")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    _reduction_args(s)

    s = sub.add_parser("k", help="k +/- dk from the attenuation law (paper, Sec. 4.2)")
    s.add_argument("--attenuation", type=Path, help="attenuation.json written by the DEM fits")
    s.add_argument("--beta0", type=float)
    s.add_argument("--beta0-err", type=float, default=0.0)
    s.add_argument("--gamma2", type=float)
    s.add_argument("--gamma2-err", type=float, default=0.0)
    s.add_argument("--grain-mm", type=float, default=0.4, help="grain diameter d_g [mm]")
    s.add_argument("--grain-err-mm", type=float, default=0.0)
    s.add_argument("--thickness-mm", type=float, default=28.0, help="layer thickness Z [mm]")
    s.add_argument("--thickness-err-mm", type=float, default=0.0)
    g = s.add_mutually_exclusive_group()
    g.add_argument("--base-mm", type=_base_mm, default=None,
                   help="rectangular base a x b [mm], e.g. 98x148 (default)")
    g.add_argument("--disc-mm", type=float, default=None, help="circular base, diameter [mm]")
    s.add_argument("--impact-mm", type=_pair, default=(0.0, 0.0),
                   help="impact point from the base centre x,y [mm] (default 0,0)")
    s.add_argument("--method", choices=["linear", "montecarlo"], default="linear")
    s.add_argument("--draws", type=int, default=100_000, help="Monte Carlo draws")
    s.add_argument("--seed", type=int, default=0, help="Monte Carlo seed")
    s.add_argument("--json", action="store_true")

    s = sub.add_parser("report", help="HTML report of a campaign (phase diagrams, k, tables)")
    s.add_argument("campaign", type=Path)
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--attenuation", type=Path, help="attenuation.json (default: the paper's)")
    s.add_argument("--w-range", type=_pair, default=(0.0069, 0.020),
                   help="plateau range of W, min,max (default 0.0069,0.020)")
    s.add_argument("--draws", type=int, default=100_000)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--quiet", action="store_true")
    _reduction_args(s)

    s = sub.add_parser("synth", help="write a synthetic campaign with known truth")
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--seed", type=int, default=0)
    _synth_args(s)

    s = sub.add_parser("demo", help="synth -> ingest -> phase diagrams -> k -> report")
    s.add_argument("--out", type=Path, default=Path("reports/demo"))
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--quiet", action="store_true")
    return p


def _synth_args(s):
    from .synth import FORMATS, SynthConfig

    d = SynthConfig()
    s.add_argument("--k", type=float, default=d.k, help=f"true k (default {d.k})")
    s.add_argument("--theta-m-plateau", type=float, default=d.theta_m_plateau_deg,
                   help="plateau of theta_m(W) [deg]")
    s.add_argument("--theta-m-dry", type=float, default=d.theta_m_dry_deg,
                   help="theta_m at W = 0 [deg]")
    s.add_argument("--w-knee", type=float, default=d.w_knee,
                   help="W where theta_m reaches its plateau [-]")
    s.add_argument("--W-grid", type=_floats, default=d.W_grid, help="water contents, a,b,c")
    s.add_argument("--theta-grid", type=_floats, default=d.theta_grid_deg,
                   help="absolute inclinations [deg], a,b,c")
    s.add_argument("--theta-offsets", type=_floats, default=d.theta_offsets_deg,
                   help="inclinations below theta_m(W) [deg], a,b,c")
    s.add_argument("--shots", type=_pair, default=(d.shots_min, d.shots_max),
                   help="shots per condition, min,max (default 1,3)")
    s.add_argument("--alpha-mean", type=float, default=d.alpha_mean_mps2, help="[m/s2]")
    s.add_argument("--alpha-sd", type=float, default=d.alpha_sd_mps2, help="[m/s2]")
    s.add_argument("--scatter", type=float, default=d.threshold_scatter_mps2,
                   help="shot-to-shot scatter of the collapse threshold [m/s2]")
    s.add_argument("--noise", type=float, default=d.noise_mps2, help="pre-impact noise [m/s2]")
    s.add_argument("--drift", type=float, default=d.drift_mps3, help="baseline drift [m/s3]")
    s.add_argument("--hum", type=float, default=d.hum_mps2, help="mains hum amplitude [m/s2]")
    s.add_argument("--clip-fraction", type=float, default=d.clip_fraction,
                   help="fraction of clipped shots")
    s.add_argument("--duration", type=float, default=d.duration_s, help="record length [s]")
    s.add_argument("--formats", type=lambda t: tuple(t.split(",")), default=d.formats,
                   help=f"waveform formats in rotation, from {','.join(FORMATS)}")


def _synth_config(a):
    from .synth import SynthConfig

    return SynthConfig(k=a.k, theta_m_plateau_deg=a.theta_m_plateau, theta_m_dry_deg=a.theta_m_dry,
                       w_knee=a.w_knee, W_grid=tuple(a.W_grid), theta_grid_deg=tuple(a.theta_grid),
                       theta_offsets_deg=tuple(a.theta_offsets), shots_min=int(a.shots[0]),
                       shots_max=int(a.shots[1]), alpha_mean_mps2=a.alpha_mean,
                       alpha_sd_mps2=a.alpha_sd, threshold_scatter_mps2=a.scatter,
                       noise_mps2=a.noise, drift_mps3=a.drift, hum_mps2=a.hum,
                       clip_fraction=a.clip_fraction, duration_s=a.duration, formats=a.formats)


def _fmt_pick(path, i, res) -> str:
    d = res.to_dict()
    flags = ", ".join(d["flags"]) or "none"
    return (f"{path} [trace {i}]: alpha_peak = {d['alpha_peak_mps2']:.5g} m/s2 ({d['polarity']}) "
            f"at t = {d['t_peak_s']:.6g} s; onset {d['onset_s']:.6g} s; baseline "
            f"{d['baseline_mps2']:.4g} m/s2; noise rms {d['noise_rms_mps2']:.3g} m/s2; "
            f"SNR {d['snr']:.4g}; flags: {flags}")


def _cmd_pick(a) -> int:
    from .io.waveform import read_waveform
    from .reduce import ReductionParams, reduce_trace

    pol = {"negative": -1, "positive": 1, "any": 0}[a.polarity]
    params = ReductionParams(expected_polarity=pol, **_reduction_overrides(a))
    st = read_waveform(a.file, accel_unit=a.unit, time_unit=a.time_unit,
                       sensitivity_mV_per_mps2=a.sensitivity_mv_per_mps2)
    results = []
    for tr in st:
        res = reduce_trace(tr, params)
        results.append((tr, res))
    if a.json:
        docs = []
        for tr, res in results:
            d = res.to_dict()
            d["trace_id"] = tr.id
            d["processing"] = list(tr.stats.processing)
            docs.append(d)
        print(json.dumps(docs[0] if len(docs) == 1 else docs, indent=2))
    else:
        for i, (_, res) in enumerate(results):
            print(_fmt_pick(a.file, i, res))
    return 0


def _cmd_ingest(a) -> int:
    from .campaign import ingest_campaign, write_ingest

    t0 = time.perf_counter()
    res = ingest_campaign(a.campaign, reduction=_reduction_overrides(a), progress=not a.quiet)
    paths = write_ingest(res, a.out)
    m = res.manifest
    n_acc = int(((m.kind == "waveform") & (m.status == "accepted")).sum())
    print(f"labkit ingest: {n_acc} shots accepted, {res.n_rejected} inputs rejected, "
          f"{int((m.status == 'ignored').sum())} ignored, in {time.perf_counter() - t0:.2f} s")
    for _, r in m[m.status == "rejected"].iterrows():
        print(f"  rejected: {r.reason}", file=sys.stderr)
    print(f"  {paths['shots']}\n  {paths['manifest']}")
    return 1 if res.n_rejected else 0


def _cmd_k(a) -> int:
    from .attenuation import AttenuationLaw
    from .model import Base, k_from_attenuation

    if a.attenuation is not None:
        law = AttenuationLaw.read_json(a.attenuation)
    else:
        if a.beta0 is None or a.gamma2 is None:
            raise LabkitError("give --beta0 and --gamma2 (with --beta0-err, --gamma2-err), or "
                              "--attenuation FILE")
        law = AttenuationLaw.from_errors(a.beta0, a.beta0_err, a.gamma2, a.gamma2_err)
    ix, iy = (v * MM_TO_M for v in a.impact_mm)
    if a.disc_mm is not None:
        base = Base.disc(a.disc_mm * MM_TO_M, ix, iy)
    else:
        w, l = a.base_mm or (98.0, 148.0)
        base = Base.rectangle(w * MM_TO_M, l * MM_TO_M, ix, iy)
    est = k_from_attenuation(law, thickness_m=a.thickness_mm * MM_TO_M,
                             grain_m=a.grain_mm * MM_TO_M, base=base,
                             thickness_err_m=a.thickness_err_mm * MM_TO_M,
                             grain_err_m=a.grain_err_mm * MM_TO_M, method=a.method,
                             n_draws=a.draws, seed=a.seed)
    if a.json:
        from .report import _clean

        d = est.to_dict()
        print(json.dumps(_clean(d), indent=2))
    else:
        print(f"k = {est.k:.5f} +/- {est.k_err:.5f} ({est.method}; 68 % interval "
              f"[{est.k_low:.5f}, {est.k_high:.5f}])")
        print(f"  Z/d_g = {est.z_tilde:.4g}, beta = {est.beta:.4g}, base: {est.base}")
        print("  error budget: " + ", ".join(f"{n} {v:.1%}" for n, v in est.budget.items()))
        rho = est.inputs.get("corr_beta0_gamma2", 0.0)
        if abs(est.budget.get("correlations", 0.0)) > 0.5:
            print(f"  (beta0 and gamma2 are correlated, rho = {rho:+.3f}: each alone would give more "
                  "than the total; the correlation term takes most of it back)")
    return 0


def _cmd_report(a, command: str) -> int:
    from .analysis import analyse_campaign
    from .attenuation import AttenuationLaw
    from .report import write_report

    law = AttenuationLaw.read_json(a.attenuation) if a.attenuation else None
    an = analyse_campaign(a.campaign, law=law, reduction=_reduction_overrides(a),
                          progress=not a.quiet, w_range=tuple(a.w_range), n_draws=a.draws,
                          seed=a.seed)
    paths = write_report(an, a.out, command=command)
    print(f"labkit report: k (attenuation) = {an.k_linear.k:.4f} +/- {an.k_linear.k_err:.4f}; "
          f"k (shots, {an.shot_fit.status}) = {an.shot_fit.k:.4f}")
    print(f"  {paths['index.html'].resolve()}")
    return 1 if an.ingest.n_rejected else 0


def _cmd_synth(a) -> int:
    from .synth import write_campaign

    truth = write_campaign(a.out, seed=a.seed, cfg=_synth_config(a), progress=True)
    print(f"labkit synth: {len(truth['shots'])} shots, k = {truth['k']}, into {a.out} "
          f"(truth in {a.out / 'truth.json'})")
    return 0


def _cmd_demo(a, command: str) -> int:
    from .analysis import analyse_campaign
    from .report import write_report
    from .synth import write_campaign

    t0 = time.perf_counter()
    camp = a.out / "campaign"
    truth = write_campaign(camp, seed=a.seed, progress=not a.quiet, name="demo (synthetic)")
    an = analyse_campaign(camp, progress=not a.quiet)
    paths = write_report(an, a.out, title="labkit demo: a synthetic campaign with known truth",
                         command=command)
    dt = time.perf_counter() - t0
    print(f"labkit demo: {len(truth['shots'])} synthetic shots (true k = {truth['k']}), "
          f"{len(an.ingest.shots)} reduced, {an.ingest.n_rejected} rejected, in {dt:.1f} s")
    print(f"  k from the paper's attenuation law: {an.k_linear.k:.4f} +/- {an.k_linear.k_err:.4f}")
    print(f"  k from the shots ({an.shot_fit.status}): {an.shot_fit.k:.4f} "
          f"[{an.shot_fit.k_low:.4f}, {an.shot_fit.k_high:.4f}]")
    print(f"  theta_m plateau: {an.plateau['mean_deg']:.2f} +/- {an.plateau['sem_deg']:.2f} deg "
          f"(true {truth['theta_m_plateau_deg']})")
    print(f"  report: {paths['index.html'].resolve()}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``labkit`` command; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser().parse_args(argv)
    command = "labkit " + " ".join(shlex.quote(x) for x in argv)
    try:
        if args.cmd == "pick":
            return _cmd_pick(args)
        if args.cmd == "ingest":
            return _cmd_ingest(args)
        if args.cmd == "k":
            return _cmd_k(args)
        if args.cmd == "report":
            return _cmd_report(args, command)
        if args.cmd == "synth":
            return _cmd_synth(args)
        if args.cmd == "demo":
            return _cmd_demo(args, command)
    except LabkitError as exc:
        print(f"labkit: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        print(f"labkit: error: {exc}", file=sys.stderr)
        return 2
    return 2  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
