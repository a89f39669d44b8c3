"""``labkit``: the command line. Each subcommand parses, calls one workflow, prints.

Exit status: 0 success; 1 some inputs rejected (``pick``, ``ingest``, ``report``; everything
good was still written); 2 usage error or an unreadable input.

Start-up is kept short: this module imports only the standard library at the top, and a
subcommand's options (some need the library's defaults, which import numpy and more) are
declared only for the subcommand being run, so ``labkit --version`` and ``labkit --help``
import no scientific package (benchmarks/startup.py measures it).
"""

from __future__ import annotations

import argparse
import glob
import json
import math
import os
import shlex
import sys
import time
from pathlib import Path

from . import __version__

__all__ = ["main"]

#: The subcommands and their one-line help, in the order ``--help`` lists them.
COMMANDS = {
    "pick": "reduce waveform files (paths or glob patterns) and print alpha_peak",
    "ingest": "check and reduce a campaign folder into shots.csv",
    "k": "k +/- dk from the attenuation law (paper, Sec. 4.2)",
    "report": "HTML report of a campaign (phase diagrams, k, tables)",
    "criteria": "which part of the pulse predicts collapse: peak, Newmark's sliding block, "
                "impulse, Arias intensity, fitted and compared by AIC",
    "synth": "write a synthetic campaign with known truth",
    "demo": "synth -> ingest -> phase diagrams -> k -> report",
}

#: Fewest Monte Carlo draws beyond each end of an interval (the ends are percentiles; with
#: 1000 draws in each tail their standard error is about 2 % of sigma).
MIN_TAIL_DRAWS = 1000


class _UsageError(Exception):
    """A bad option value found after parsing (argparse's own errors exit 2 directly)."""


def _floats(text: str, n: int | None = None, sep: str = ",") -> list[float]:
    try:
        vals = [float(x) for x in text.split(sep) if x.strip() != ""]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected numbers separated by '{sep}', got {text!r}") from None
    if n is not None and len(vals) != n:
        raise argparse.ArgumentTypeError(f"expected {n} numbers separated by '{sep}', got {text!r}")
    if not all(math.isfinite(v) for v in vals):
        raise argparse.ArgumentTypeError(f"expected finite numbers, got {text!r}")
    return vals


def _base_mm(text: str):
    """'98x148' (also 'X'): two lengths in mm; '98*148' and the like get a suggestion."""
    t = text.strip()
    if "x" not in t.lower():
        for wrong in ("*", "×", ",", ";", "/", " "):
            a, found, b = t.partition(wrong)
            if found and a.strip() and b.strip():
                raise argparse.ArgumentTypeError(
                    f"expected WIDTHxLENGTH in mm, got {text!r}; did you mean "
                    f"'{a.strip()}x{b.strip()}'?")
        raise argparse.ArgumentTypeError(f"expected WIDTHxLENGTH in mm, e.g. 98x148; got {text!r}")
    return _floats(t.lower(), 2, sep="x")


def _pair(text: str):
    return _floats(text, 2)


def _finite(text: str, unit: str = "") -> float:
    """A finite number from an option's text (unit, if any, for the message)."""
    u = f" [{unit}]" if unit else ""
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number{u}, got {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"expected a finite number{u}, got {text}")
    return v


#: Bytes a Monte Carlo draw of k takes at its peak (the 4 normal deviates, k and masks,
#: float64, with numpy's temporaries: measured 127 bytes a draw, peak RSS over labkit k's own,
#: at 1e6 and 1e7 draws).
BYTES_PER_DRAW = 160


def _memory_bytes() -> int | None:
    try:
        return int(os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def _draws(text: str) -> int:
    """--draws: an integer >= 1 whose draws fit in half the machine's memory."""
    n = _whole(text, 1, "of draws")
    mem = _memory_bytes()
    if mem is not None and n * BYTES_PER_DRAW > mem // 2:
        most = mem // 2 // BYTES_PER_DRAW
        raise argparse.ArgumentTypeError(
            f"{n} draws need ~{n * BYTES_PER_DRAW / 2**30:.3g} GiB, more than half this "
            f"machine's memory ({mem / 2**30:.3g} GiB); use at most {most} (1e5-1e6 give "
            "the interval's ends to ~1 %)")
    return n


def _positive(kind: str, unit: str):
    def conv(text: str):
        v = _finite(text, unit)
        if kind == ">0" and not v > 0:
            raise argparse.ArgumentTypeError(f"expected > 0 {unit}, got {text}")
        if kind == ">=0" and not v >= 0:
            raise argparse.ArgumentTypeError(f"expected >= 0 {unit}, got {text}")
        return v
    return conv


def _whole(text: str, least: int, what: str = "") -> int:
    """A whole number >= ``least``; ``what`` names it in the message ('of draws')."""
    name = f"a whole number{' ' + what if what else ''}"
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected {name}, got {text!r}") from None
    if v < least:
        raise argparse.ArgumentTypeError(f"expected {name} >= {least}, got {v}")
    return v


def _count(text: str) -> int:
    """A whole number >= 0 (--next)."""
    return _whole(text, 0)


# ---------------------------------------------------------------------------------- options
def _reduction_args(p):
    g = p.add_argument_group("reduction")
    g.add_argument("--onset-method", choices=["threshold", "stalta", "origin"], default=None,
                   help="threshold (default): the first departure from the noise; stalta; "
                        "origin: the impact is at the record's time 0 (a trigger; the "
                        "simulated campaigns' records)")
    g.add_argument("--onset-sigma", type=_positive(">0", "sigma"), default=None,
                   help="onset threshold in robust noise sigmas (default 8)")
    g.add_argument("--baseline", choices=["mean", "linear"], default=None,
                   help="baseline model of the pre-event window (default mean)")
    g.add_argument("--baseline-window-ms", type=_positive(">0", "ms"), default=None,
                   help="longest pre-event window [ms] (default 5, at least 200 samples)")
    g.add_argument("--search-window-ms", type=_positive(">0", "ms"), default=None,
                   help="search alpha_peak only this long after the onset [ms] "
                        "(default: to the end of the record)")
    g.add_argument("--pulse-window-ms", type=_positive(">0", "ms"), default=None,
                   help="the impact's pulse lasts this long after the onset [ms]: its peak is "
                        "the first pulse's, and a larger excursion after it has decayed is "
                        "flagged late_peak (default: the first lobe)")
    g.add_argument("--lowpass-hz", type=_positive(">0", "Hz"), default=None,
                   help="zero-phase low-pass before picking [Hz] (default off)")
    g.add_argument("--no-refine", action="store_true",
                   help="no parabolic sub-sample refinement of the peak")
    g.add_argument("--min-snr", type=_positive(">=0", ""), default=None,
                   help="flag low_snr below this")
    g.add_argument("--peak-sign", choices=["largest", "declared"], default=None,
                   help="alpha_peak: the largest excursion of either sign (default), or the "
                        "largest on the declared polarity's side")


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
    if a.search_window_ms is not None:
        kw["search_window_s"] = a.search_window_ms * 1e-3
    if a.pulse_window_ms is not None:
        kw["pulse_window_s"] = a.pulse_window_ms * 1e-3
    if a.lowpass_hz is not None:
        kw["lowpass_hz"] = a.lowpass_hz
    if a.no_refine:
        kw["refine_peak"] = False
    if a.min_snr is not None:
        kw["min_snr"] = a.min_snr
    if a.peak_sign is not None:
        kw["peak_sign"] = a.peak_sign
    return kw


def _model_args(p):
    """What every command that computes k from shots takes: the W range and theta_m's rule."""
    g = p.add_argument_group("block model")
    g.add_argument("--w-range", type=_pair, default=(0.0069, 0.020), metavar="MIN,MAX",
                   help="water contents on theta_m's plateau: the shots of the alpha-theta "
                        "diagram and of the k fit (default 0.0069,0.020, the paper's); shots "
                        "outside are counted and said")
    g.add_argument("--theta-m", choices=["plateau", "interpolate", "shot"], default="plateau",
                   help="theta_m in the shot fit: 'plateau', the mean over --w-range with its "
                        "standard error (fitted as a constrained nuisance parameter, the "
                        "paper's rule), 'interpolate', theta_m(W) of each shot's W, linear "
                        "between the measured W, or 'shot', each shot's own from runs.csv's "
                        "theta_m_deg column (a simulated layer's slip angle) (default plateau)")


def _add_pick(s):
    s.add_argument("files", nargs="+", metavar="FILE",
                   help="waveform files or glob patterns ('shots/*.mseed')")
    s.add_argument("--json", action="store_true",
                   help="print JSON (one object for one trace, else a list)")
    s.add_argument("--unit", choices=["m/s^2", "g", "V", "mV"], default="m/s^2",
                   help="sample unit when the file's header does not say (default m/s^2)")
    s.add_argument("--time-unit", choices=["s", "ms", "us"], default="s",
                   help="time unit when the header does not say (default s)")
    s.add_argument("--sensitivity-mv-per-mps2", type=_positive(">0", "mV/(m/s2)"), default=None,
                   help="sensor sensitivity [mV/(m/s2)] for voltage samples")
    s.add_argument("--channel", default=None, metavar="NAME",
                   help="the acceleration column (or ObsPy channel code) to read where a file "
                        "holds several, e.g. acc_z or 'Channel B'")
    s.add_argument("--polarity", choices=["negative", "positive", "any"], default="negative",
                   help="expected sign of the impact spike (default negative)")
    _reduction_args(s)


def _add_ingest(s):
    s.add_argument("campaign", type=Path)
    s.add_argument("--out", type=Path, required=True, help="output folder")
    s.add_argument("--data-root", type=Path, action="append", default=[], metavar="DIR",
                   help="a folder outside the campaign where its waveforms may lie "
                        "(repeatable; default: waveforms must lie inside the campaign folder)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    _reduction_args(s)


def _add_k(s):
    s.add_argument("--attenuation", type=Path,
                   help="attenuation.json written by the DEM fits (default: the paper's law)")
    s.add_argument("--beta0", type=_positive(">0", ""), help="beta0 [-] (with --gamma2)")
    s.add_argument("--beta0-err", type=_positive(">=0", ""), default=0.0)
    s.add_argument("--gamma2", type=_finite, help="gamma2 [-] (with --beta0)")
    s.add_argument("--gamma2-err", type=_positive(">=0", ""), default=0.0)
    s.add_argument("--grain-mm", type=_positive(">0", "mm"), default=0.4,
                   help="grain diameter d_g [mm] (default 0.4)")
    s.add_argument("--grain-err-mm", type=_positive(">=0", "mm"), default=0.0)
    s.add_argument("--thickness-mm", type=_positive(">0", "mm"), default=28.0,
                   help="layer thickness Z [mm] (default 28)")
    s.add_argument("--thickness-err-mm", type=_positive(">=0", "mm"), default=0.0)
    g = s.add_mutually_exclusive_group()
    g.add_argument("--base-mm", type=_base_mm, default=None,
                   help="rectangular base a x b [mm], e.g. 98x148 (default)")
    g.add_argument("--disc-mm", type=_positive(">0", "mm"), default=None,
                   help="circular base, diameter [mm]")
    s.add_argument("--impact-mm", type=_pair, default=(0.0, 0.0),
                   help="impact point from the base centre x,y [mm] (default 0,0)")
    s.add_argument("--method", choices=["linear", "montecarlo"], default="linear")
    s.add_argument("--draws", type=_draws, default=100_000, help="Monte Carlo draws")
    s.add_argument("--level", type=_finite, default=None,
                   help="probability of the interval (default 0.6827: one sigma)")
    s.add_argument("--seed", type=int, default=0, help="Monte Carlo seed")
    s.add_argument("--json", action="store_true")


def _add_report(s):
    s.add_argument("campaign", type=Path)
    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--attenuation", type=Path, help="attenuation.json (default: the paper's)")
    s.add_argument("--data-root", type=Path, action="append", default=[], metavar="DIR",
                   help="a folder outside the campaign where its waveforms may lie")
    _model_args(s)
    s.add_argument("--draws", type=int, default=100_000)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--quiet", action="store_true")
    _reduction_args(s)


def _add_criteria(s):
    s.add_argument("campaign", type=Path)
    s.add_argument("--json", action="store_true",
                   help="print one JSON object: {criteria: {name: {...}}, preferred, ...}")
    s.add_argument("--data-root", type=Path, action="append", default=[], metavar="DIR",
                   help="a folder outside the campaign where its waveforms may lie")
    _model_args(s)
    s.add_argument("--next", type=_count, default=0, metavar="N",
                   help="also suggest N next shots where the fitted criteria disagree most "
                        "(an adaptive design: each a repeat of a recorded shot at a new "
                        "inclination; in the JSON as next_shots)")
    s.add_argument("--seed", type=int, default=0, help="seed of --next's draws")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    _reduction_args(s)


def _add_synth(s):
    from .synth import FORMATS, SynthConfig

    s.add_argument("--out", type=Path, required=True)
    s.add_argument("--seed", type=int, default=0)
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
    s.add_argument("--pulse-ms", type=_pair, default=None, metavar="MIN,MAX",
                   help="each shot's pulse duration drawn log-uniformly in MIN..MAX [ms] "
                        f"(default: all {d.pulse_s * 1e3:g} ms)")
    s.add_argument("--criterion", choices=["peak", "newmark"], default=d.criterion,
                   help="what decides each outcome: the peak (the paper's block model) or "
                        "Newmark's sliding block with --critical-displacement (default peak)")
    s.add_argument("--critical-displacement-um", type=_positive(">0", "um"), default=None,
                   help="D_c of the newmark criterion [um]")
    s.add_argument("--formats", type=lambda t: tuple(t.split(",")), default=d.formats,
                   help=f"waveform formats in rotation, from {','.join(FORMATS)}")


def _add_demo(s):
    s.add_argument("--out", type=Path, default=Path("reports/demo"))
    s.add_argument("--seed", type=int, default=0)
    _model_args(s)
    s.add_argument("--quiet", action="store_true")


_ADDERS = {"pick": _add_pick, "ingest": _add_ingest, "k": _add_k, "report": _add_report,
           "criteria": _add_criteria, "synth": _add_synth, "demo": _add_demo}


def _parser(cmd: str | None = None) -> argparse.ArgumentParser:
    """The parser; only subcommand ``cmd`` gets its options (None: none, for --help)."""
    p = argparse.ArgumentParser(
        prog="labkit", description="Impact-induced collapse of an inclined wet granular layer: "
        "from raw accelerometer shots to phase diagrams and the calibrated block model.",
        epilog="'labkit COMMAND --help' lists a command's options.")
    p.add_argument("--version", action="version", version=f"labkit {__version__}")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
    for name, text in COMMANDS.items():
        s = sub.add_parser(name, help=text, description=text)
        if name == cmd:
            _ADDERS[name](s)
    return p


def _command_of(argv: list[str]) -> str | None:
    for x in argv:
        if x in COMMANDS:
            return x
        if not x.startswith("-"):
            return None
    return None


def _synth_config(a):
    from .synth import SynthConfig

    return SynthConfig(k=a.k, theta_m_plateau_deg=a.theta_m_plateau, theta_m_dry_deg=a.theta_m_dry,
                       w_knee=a.w_knee, W_grid=tuple(a.W_grid), theta_grid_deg=tuple(a.theta_grid),
                       theta_offsets_deg=tuple(a.theta_offsets), shots_min=int(a.shots[0]),
                       shots_max=int(a.shots[1]), alpha_mean_mps2=a.alpha_mean,
                       alpha_sd_mps2=a.alpha_sd, threshold_scatter_mps2=a.scatter,
                       noise_mps2=a.noise, drift_mps3=a.drift, hum_mps2=a.hum,
                       clip_fraction=a.clip_fraction, duration_s=a.duration, formats=a.formats,
                       pulse_s_range=(tuple(x * 1e-3 for x in a.pulse_ms) if a.pulse_ms
                                      else ()),
                       criterion=a.criterion,
                       critical_displacement_m=(a.critical_displacement_um or 0.0) * 1e-6)


# --------------------------------------------------------------------------------- commands
def _fmt_pick(path, trace_id, res) -> str:
    d = res.to_dict()
    flags = ", ".join(d["flags"]) or "none"
    return (f"{path} [{trace_id}]: alpha_peak = {d['alpha_peak_mps2']:.5g} m/s2 "
            f"({d['polarity']}) at t = {d['t_peak_s']:.6g} s; onset {d['onset_s']:.6g} s; "
            f"baseline {d['baseline_mps2']:.4g} m/s2; noise rms {d['noise_rms_mps2']:.3g} m/s2; "
            f"SNR {d['snr']:.4g}; flags: {flags}")


def _expand(patterns: list[str]) -> list[tuple[str, str | None]]:
    """(path, None) per file; (pattern, error) for a pattern that matches nothing."""
    out = []
    for pat in patterns:
        if glob.has_magic(pat):
            hits = sorted(glob.glob(pat, recursive=True))
            if not hits:
                out.append((pat, "no file matches this pattern"))
            out += [(h, None) for h in hits if Path(h).is_file()]
        else:
            out.append((pat, None))
    return out


def _cmd_pick(a) -> int:
    from .errors import LabkitError
    from .io.waveform import read_waveform
    from .reduce import ReductionParams, reduce_trace

    pol = {"negative": -1, "positive": 1, "any": 0}[a.polarity]
    params = ReductionParams(expected_polarity=pol, **_reduction_overrides(a))
    docs, n_ok, n_bad = [], 0, 0
    for path, err in _expand(a.files):
        if err is not None:
            docs.append({"file": path, "error": err})
            n_bad += 1
            continue
        try:
            st = read_waveform(path, accel_unit=a.unit, time_unit=a.time_unit,
                               sensitivity_mV_per_mps2=a.sensitivity_mv_per_mps2,
                               channel=a.channel)
        except LabkitError as exc:
            docs.append({"file": path, "error": str(exc)})
            n_bad += 1
            continue
        for i, tr in enumerate(st):
            tid = tr.id if tr.id.strip(".") else f"trace {i}"
            try:
                res = reduce_trace(tr, params)
            except LabkitError as exc:
                docs.append({"file": path, "trace_id": tid, "error": str(exc)})
                n_bad += 1
                continue
            d = res.to_dict()
            d.update(file=path, trace_id=tid, processing=list(tr.stats.processing))
            docs.append(d)
            n_ok += 1
            if not a.json:
                print(_fmt_pick(path, tid, res))
    for d in docs:
        if "error" in d:
            msg = d["error"]
            if not msg.startswith(d["file"]):
                msg = f"{d['file']}: {msg}"
            print(f"labkit: error: {msg}", file=sys.stderr)
    if a.json:
        print(json.dumps(docs[0] if len(docs) == 1 else docs, indent=2))
    if n_bad and len(docs) > 1:
        print(f"labkit pick: {n_ok} trace(s) reduced, {n_bad} rejected", file=sys.stderr)
    return 0 if not n_bad else (1 if n_ok else 2)


def _cmd_ingest(a) -> int:
    from .campaign import check_out_dir, ingest_campaign, late_peak_lines, write_ingest

    t0 = time.perf_counter()
    check_out_dir(a.out, a.campaign)  # before the work: never into the campaign
    # shots.csv and the manifest only: the criteria's pulse features are not tabulated
    res = ingest_campaign(a.campaign, reduction=_reduction_overrides(a), progress=not a.quiet,
                          data_roots=a.data_root, criteria_features=False)
    paths = write_ingest(res, a.out)
    m = res.manifest
    n_acc = int(((m.kind == "waveform") & (m.status == "accepted")).sum())
    print(f"labkit ingest: {n_acc} shots accepted, {res.n_rejected} inputs rejected, "
          f"{int((m.status == 'ignored').sum())} ignored, in {time.perf_counter() - t0:.2f} s")
    for _, r in m[m.status == "rejected"].iterrows():
        print(f"  rejected: {r.reason}", file=sys.stderr)
    for line in late_peak_lines(res.shots):
        print(f"  note: {line}", file=sys.stderr)
    for line in res.notes:
        print(f"  warning: {line}", file=sys.stderr)
    print(f"  {paths['shots']}\n  {paths['manifest']}")
    return 1 if res.n_rejected else 0


#: What labkit k accepts: beta0 of the law (paper 0.33), |gamma2| (paper 1.36), and the
#: layer's thickness in grains (paper 70) [-]; beyond them the law's numbers overflow or mean
#: nothing.
BETA0_MAX = 100.0
GAMMA2_MAX = 10.0
Z_TILDE_RANGE = (1.0, 1e5)


def _cmd_k(a) -> int:
    from .attenuation import PAPER_ATTENUATION, AttenuationLaw
    from .constants import MM_TO_M
    from .model import ONE_SIGMA, Base, k_from_attenuation

    given = [n for n in ("beta0", "gamma2") if getattr(a, n) is not None]
    errs = [n for n in ("beta0_err", "gamma2_err") if getattr(a, n)]
    if a.attenuation is not None and (given or errs):
        opts = ", ".join("--" + n.replace("_", "-") for n in given + errs)
        raise _UsageError(f"give either --attenuation FILE or {opts}, not both")
    if len(given) == 1:
        other = "--gamma2" if given[0] == "beta0" else "--beta0"
        raise _UsageError(f"--{given[0]} needs {other} too (or neither: the paper's law)")
    if errs and not given:
        raise _UsageError("--beta0-err and --gamma2-err go with --beta0 and --gamma2")
    if a.attenuation is not None:
        law = AttenuationLaw.read_json(a.attenuation)
    elif given:
        law = AttenuationLaw.from_errors(a.beta0, a.beta0_err, a.gamma2, a.gamma2_err)
    else:
        law = PAPER_ATTENUATION
    a.level = ONE_SIGMA if a.level is None else a.level
    if not 0 < a.level < 1:
        raise _UsageError(f"--level: expected a probability in (0, 1), got {a.level}")
    if a.method == "montecarlo":
        need = int(-(-MIN_TAIL_DRAWS // ((1 - a.level) / 2)))
        if a.draws < need:
            raise _UsageError(f"--draws {a.draws} is too few for a {a.level:.4g} interval: "
                              f"its ends are percentiles, and at least {MIN_TAIL_DRAWS} draws "
                              f"must lie beyond each; use --draws {need} or more")
    if not 0 < law.beta0 <= BETA0_MAX or not abs(law.gamma2) <= GAMMA2_MAX:
        raise _UsageError(f"beta0 = {law.beta0:g}, gamma2 = {law.gamma2:g}: expected 0 < beta0 "
                          f"<= {BETA0_MAX:g} and |gamma2| <= {GAMMA2_MAX:g} (the paper's: "
                          "0.33, 1.36)")
    z_tilde = a.thickness_mm / a.grain_mm
    if not Z_TILDE_RANGE[0] <= z_tilde <= Z_TILDE_RANGE[1]:
        raise _UsageError(f"--thickness-mm {a.thickness_mm:g} over --grain-mm {a.grain_mm:g} is "
                          f"Z/d_g = {z_tilde:.3g} grains: expected {Z_TILDE_RANGE[0]:g} to "
                          f"{Z_TILDE_RANGE[1]:g} (the paper's layer: 70)")
    ix, iy = (v * MM_TO_M for v in a.impact_mm)
    try:
        if a.disc_mm is not None:
            base = Base.disc(a.disc_mm * MM_TO_M, ix, iy)
        else:
            w, length = a.base_mm or (98.0, 148.0)
            if not (w > 0 and length > 0):
                raise _UsageError(f"--base-mm: expected lengths > 0 mm, got {w:g}x{length:g}")
            base = Base.rectangle(w * MM_TO_M, length * MM_TO_M, ix, iy)
    except ValueError as exc:
        if "outside the base" in str(exc):
            raise _UsageError(f"--impact-mm {a.impact_mm[0]:g},{a.impact_mm[1]:g} lies outside "
                              "the base") from None
        raise
    est = k_from_attenuation(law, thickness_m=a.thickness_mm * MM_TO_M,
                             grain_m=a.grain_mm * MM_TO_M, base=base,
                             thickness_err_m=a.thickness_err_mm * MM_TO_M,
                             grain_err_m=a.grain_err_mm * MM_TO_M, method=a.method,
                             n_draws=a.draws, seed=a.seed, level=a.level)
    if a.json:
        from .report import _clean

        print(json.dumps(_clean(est.to_dict()), indent=2))
    else:
        print(f"k = {est.k:.5f} +/- {est.k_err:.5f} ({est.method}; {a.level:.1%} interval "
              f"[{est.k_low:.5f}, {est.k_high:.5f}])")
        if est.n_discarded:
            print(f"  note: {est.n_discarded} of {est.n_draws} draws ({est.n_discarded / est.n_draws:.1%}) "
                  "had beta0 <= 0, Z <= 0 or d_g <= 0 and were discarded: the law's errors are "
                  "large against its values, and k's interval is that of the kept draws")
        if est.method == "linear" and (est.k_low < 0 or est.k_err > 0.5 * est.k):
            print(f"  note: the linear interval's error ({est.k_err:.3g}) is "
                  f"{est.k_err / est.k:.0%} of k{', and it runs below 0' if est.k_low < 0 else ''}"
                  ": first-order propagation does not hold for errors this large; use "
                  "--method montecarlo", file=sys.stderr)
        print(f"  attenuation law: {law.source} (beta0 = {law.beta0:.4g} +/- "
              f"{law.stderr['beta0']:.2g}, gamma2 = {law.gamma2:.4g} +/- "
              f"{law.stderr['gamma2']:.2g})")
        print(f"  Z/d_g = {est.z_tilde:.4g}, beta = {est.beta:.4g}, base: {est.base}")
        ext = law.extrapolation_note(est.z_tilde)
        if ext:
            print(f"  note: {ext}")
        names = {"thickness_m": "Z", "grain_m": "d_g"}
        print("  error budget (share of var k): " + ", ".join(
            f"{names.get(n, n)} {v:.1%}" for n, v in est.budget.items()))
        if est.components:
            print("  by source: " + ", ".join(
                f"{ {'fit': 'fit errors', 'beds': 'scatter between DEM beds'}.get(n, n)} {v:.1%}"
                for n, v in est.components.items()))
        rho = est.inputs.get("corr_beta0_gamma2", 0.0)
        if abs(est.budget.get("correlations", 0.0)) > 0.5:
            print(f"  (beta0 and gamma2 are correlated, rho = {rho:+.3f}: each alone would give more "
                  "than the total; the correlation term takes most of it back)")
    return 0


def _theta_m_mode(a) -> str:
    return {"plateau": "plateau", "interpolate": "interpolated", "shot": "shot"}[a.theta_m]


def _print_analysis(an, prefix: str):
    """What the report says in words, in the terminal too: exclusions, bounds, warnings."""
    from .analysis import k_shots_text, prior_text

    print(f"  k from the attenuation law: {an.k_linear.k:.4f} +/- {an.k_linear.k_err:.4f} "
          f"(68 %, linear)")
    print(f"  k from the shots: {k_shots_text(an.shot_fit)}")
    if (said := prior_text(an.shot_fit, full=False)) is not None:
        print(f"    {said}")
    for n in an.notes:
        print(f"  note: {n}", file=sys.stderr)


def _cmd_report(a, command: str) -> int:
    from .analysis import analyse_campaign
    from .attenuation import AttenuationLaw
    from .campaign import check_out_dir
    from .report import write_report

    check_out_dir(a.out, a.campaign)  # before the work: never into the campaign
    law = AttenuationLaw.read_json(a.attenuation) if a.attenuation else None
    an = analyse_campaign(a.campaign, law=law, reduction=_reduction_overrides(a),
                          progress=not a.quiet, w_range=tuple(a.w_range), n_draws=a.draws,
                          seed=a.seed, theta_m_mode=_theta_m_mode(a), data_roots=a.data_root)
    paths = write_report(an, a.out, command=command)
    print(f"labkit report: {len(an.ingest.shots)} shots reduced, {an.ingest.n_rejected} inputs "
          "rejected")
    _print_analysis(an, "")
    print(f"  {paths['index.html'].resolve()}")
    return 1 if an.ingest.n_rejected else 0


def criteria_text(cmp: dict) -> list[str]:
    """The criteria comparison as the lines the terminal prints."""
    from .analysis import _g

    lvl = f"{cmp['level']:.0%}"
    lines = [f"{'criterion':9} {'k (' + lvl + ')':28} {'threshold (' + lvl + ')':34} "
             f"{'s':>12} {'log L':>8} {'AIC':>8} {'dAIC':>6} misclassified"]
    for name, f in cmp["criteria"].items():
        if f["status"] == "too_few":
            lines.append(f"{name:9} not fitted: {f['message']}")
            continue
        unit = "" if f["k_unit"] in ("-", "") else f" {f['k_unit']}"
        if math.isfinite(f["k"]) or math.isfinite(f["k_low"]):
            hi = _g(f["k_high"]) + (" assumed" if f.get("k_high_assumed") else "")
            k = f"{_g(f['k'])} ({_g(f['k_low'])}-{hi}){unit}"
        else:
            k = "- (no pulse)"
        if math.isfinite(f["threshold"]):
            what = "delta " if name == "angle" else ""
            thr = (f"{what}{_g(f['threshold'])} ({_g(f['threshold_low'])}-"
                   f"{_g(f['threshold_high'])}) {f['threshold_unit']}")
        else:
            thr = "-"
        s = (f"{_g(f['s_deg'])} deg" if name == "angle" else f"{_g(f['s_mps2'])} m/s2")
        d = cmp["delta_aic"].get(name, float("nan"))
        lines.append(f"{name:9} {k:28} {thr:34} {s:>12} {f['loglik']:8.2f} "
                     f"{f['aic']:8.2f} {d:6.2f} {len(f['misclassified'])} of {f['n']}")
    lines.append(f"verdict: {cmp['verdict']}")
    if cmp.get("peak_or_time_course"):
        lines.append(f"peak or time course: {cmp['peak_or_time_course']['verdict']}")
    for name, f in cmp["criteria"].items():
        if f["status"] != "too_few" and f["message"] != "maximum likelihood":
            lines.append(f"note: {name}: {f['message']}")
    return lines


def next_shots_text(design: dict) -> list[str]:
    """The suggested next shots (labkit.model.design) as the lines the terminal prints."""
    shots = design["shots"]
    if not shots:
        return [f"next shots: {design['verdict']}"]
    names = list(shots[0]["p_collapse"])
    lines = [f"next shots: {design['verdict']}; an adaptive design (Box & Hill 1967: where "
             "the criteria fitted so far, weighted by their AIC, disagree most; drawn with "
             f"probability ~ score^{design['power']:g}, seed {design['seed']}). Each repeats "
             "a recorded shot's water content and projectile at a new inclination; "
             "P(collapse) averaged over the campaign's amplitudes:",
             f"{'like':12} {'W':>7} {'theta [deg]':>11} {'below theta_m':>13} "
             f"{'pulse [ms]':>10}  P(collapse) {' / '.join(names):31} {'score':>8}"]
    for r in shots:
        p = " / ".join(f"{r['p_collapse'][c]:.2f}" for c in names)
        lines.append(f"{r['like']:12} {r['W']:7.4g} {r['theta_deg']:11.3f} "
                     f"{r['below_theta_m_deg']:13.3f} {r['duration_s'] * 1e3:10.3g}  "
                     f"{p:43} {r['score']:8.3g}")
    return lines


def _cmd_criteria(a) -> int:
    from .analysis import analyse_campaign, criteria_comparison, criteria_design, json_safe

    an = analyse_campaign(a.campaign, reduction=_reduction_overrides(a), progress=not a.quiet,
                          w_range=tuple(a.w_range), n_draws=2000,
                          theta_m_mode=_theta_m_mode(a), data_roots=a.data_root)
    cmp = criteria_comparison(an)
    if a.next:
        cmp["next_shots"] = criteria_design(an, cmp, a.next, a.seed)
    if a.json:
        print(json.dumps(json_safe(cmp), indent=1, allow_nan=False))
    else:
        d0, d1 = cmp["durations_s"]
        n = next(iter(cmp["criteria"].values()))["n"]
        print(f"labkit criteria: {n} shots of the k fit ({len(an.ingest.shots)} reduced), "
              f"theta_m "
              f"{an.theta_m_mode}; pulse durations {d0 * 1e3:.3g}-{d1 * 1e3:.3g} ms "
              "(full width at half the peak)")
        for line in criteria_text(cmp):
            print(f"  {line}")
        if a.next:
            for line in next_shots_text(cmp["next_shots"]):
                print(f"  {line}")
    for n in an.notes:
        print(f"  note: {n}", file=sys.stderr)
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
    an = analyse_campaign(camp, progress=not a.quiet, w_range=tuple(a.w_range),
                          theta_m_mode=_theta_m_mode(a))
    paths = write_report(an, a.out, title="labkit demo: a synthetic campaign with known truth",
                         command=command)
    dt = time.perf_counter() - t0
    print(f"labkit demo: {len(truth['shots'])} synthetic shots (true k = {truth['k']}), "
          f"{len(an.ingest.shots)} reduced, {an.ingest.n_rejected} rejected, in {dt:.1f} s")
    _print_analysis(an, "")
    print(f"  theta_m plateau: {an.plateau['mean_deg']:.2f} +/- {an.plateau['sem_deg']:.2f} deg "
          f"(true {truth['theta_m_plateau_deg']})")
    print(f"  report: {paths['index.html'].resolve()}")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``labkit`` command; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    args = _parser(_command_of(argv)).parse_args(argv)
    command = "labkit " + " ".join(shlex.quote(x) for x in argv)
    from .errors import LabkitError

    try:
        if args.cmd == "pick":
            return _cmd_pick(args)
        if args.cmd == "ingest":
            return _cmd_ingest(args)
        if args.cmd == "k":
            return _cmd_k(args)
        if args.cmd == "report":
            return _cmd_report(args, command)
        if args.cmd == "criteria":
            return _cmd_criteria(args)
        if args.cmd == "synth":
            return _cmd_synth(args)
        if args.cmd == "demo":
            return _cmd_demo(args, command)
    except _UsageError as exc:
        print(f"labkit {args.cmd}: error: {exc}", file=sys.stderr)
        return 2
    except LabkitError as exc:
        print(f"labkit: error: {exc}", file=sys.stderr)
        return 2
    except (ValueError, OSError) as exc:
        print(f"labkit: error: {exc}", file=sys.stderr)
        return 2
    return 2  # pragma: no cover


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
