"""``dem``: check and run scenes. ``main(argv=None)`` returns the exit status (2: bad input)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .scene import SceneError, load_scene
from .simulation import DemInstability, WallBreach

__all__ = ["main"]


def _parser():
    p = argparse.ArgumentParser(prog="dem", description="A compact numba DEM for granular impacts")
    sub = p.add_subparsers(dest="cmd", required=True, metavar="COMMAND")
    c = sub.add_parser("check", help="validate a scene; print contact time, dt, steps, run time")
    c.add_argument("scene", type=Path)
    c.add_argument("--json", action="store_true")
    c.add_argument("--no-calibrate", action="store_true", help="skip the timing sample")
    r = sub.add_parser("run", help="run a scene's stages into a run folder")
    r.add_argument("scene", type=Path)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--from", dest="from_", type=Path, default=None, help="checkpoint to resume")
    r.add_argument("--threads", type=int, default=None)
    r.add_argument("--quiet", action="store_true")
    q = sub.add_parser("reproduce", help="the paper's DEM: bed, impacts on Dask, fits, report")
    q.add_argument("--preset", default="quick", help="quick, paper, or a preset TOML file")
    q.add_argument("--out", type=Path, required=True, help="run folder (resumable)")
    q.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    q.add_argument("--workers", type=int, default=None, help="local workers (default: cores)")
    q.add_argument("--report", type=Path, default=None, help="report folder (default reports/dem_PRESET)")
    q.add_argument("--beds", type=int, default=1,
                   help="independent beds (Dask tasks too); the law's error then includes the "
                        "scatter between beds (default 1)")
    q.add_argument("--quiet", action="store_true")
    w = sub.add_parser("campaign", help="a simulated lab campaign on wet inclined layers: tilt "
                       "tests and impacts on Dask, written for labkit ingest / report")
    w.add_argument("--preset", default="wet_quick",
                   help="wet_quick, wet, wet_depth (the depth study), or a preset TOML file")
    w.add_argument("--out", type=Path, required=True, help="campaign folder (resumable)")
    w.add_argument("--scheduler", default=None, help="address of an existing Dask scheduler")
    w.add_argument("--workers", type=int, default=None, help="local workers (default: cores)")
    w.add_argument("--report", type=Path, default=None,
                   help="the DEM side's report folder (default OUT/report)")
    w.add_argument("--quiet", action="store_true")
    cr = sub.add_parser("campaign-report", help="rebuild a campaign's DEM report, with labkit's "
                        "k from the shots when given labkit's report folder")
    cr.add_argument("campaign", type=Path)
    cr.add_argument("--out", type=Path, required=True)
    cr.add_argument("--labkit", type=Path, default=None,
                    help="folder of `labkit report CAMPAIGN` (its k.json)")
    e = sub.add_parser("export", help="write a run's stage checkpoints and snapshots in "
                       "files OVITO and ParaView open (extended XYZ, LAMMPS dump, VTU)")
    e.add_argument("run_dir", type=Path, help="a folder written by 'dem run'")
    e.add_argument("--format", required=True, choices=["extxyz", "lammps-dump", "vtu"])
    e.add_argument("--out", type=Path, required=True)
    e.add_argument("--stage", type=int, default=None, help="only this stage's frames")
    f = sub.add_parser("fit", help="refit the stored impacts of a run folder")
    f.add_argument("run_dir", type=Path)
    f.add_argument("--out", type=Path, required=True, help="attenuation.json to write")
    return p


def _print_flags(summary: dict):
    """The fit's failed validity checks, and a smoke test's notice, on stderr."""
    if summary.get("smoke_test"):
        print(f"dem: note: {summary['smoke_test']}", file=sys.stderr)
    for msg in summary.get("flags", []):
        print(f"dem: warning: {msg}", file=sys.stderr)


def _print_depth_study(summary: dict):
    """Each depth's campaign as :func:`_print_campaign` prints it, its cost, and what to run
    next (labkit on each depth's folder, then the study's report)."""
    out = Path(summary["out"])
    for r in summary["depths"]:
        sub = json.loads((out / r["folder"] / "dem" / "summary.json").read_text())
        grains = sorted({lay["grains"] for lay in r["layers"]})
        print(f"== {r['folder']}: {r['thickness_nominal_d']:g} grains deep, "
              f"{r['layer']['length_d']:g} x {r['layer']['width_d']:g} d, Bond number "
              f"{r['layer'].get('bond', 'slab')}, {'-'.join(map(str, grains))} grains; "
              f"{r['wall_s']:.0f} s wall, {r['task_wall_s']:.0f} core-s of tasks")
        _print_campaign(sub, hint=False)
    print(f"depth study: {summary['out']} ({len(summary['depths'])} depths) in "
          f"{summary['wall_s']:.0f} s\nnext:")
    for r in summary["depths"]:
        print(f"  labkit report {out / r['folder']} --out {out / r['folder'] / 'labkit'}")
    print(f"  dem campaign-report {out} --out {out / 'report'}")


def _print_campaign(summary: dict, hint: bool = True):
    """theta_m per W, the shots, the checks; warnings on stderr."""
    if summary.get("smoke_test"):
        print("dem: note: smoke-test preset: one small layer and a few shots check the "
              "pipeline; too few for theta_m(W) or k", file=sys.stderr)
    print("theta_m (slip angle of the tilt test) per W:")
    for r in summary["theta_m"]:
        if r["n"]:
            sd = f" +/- {r['theta_m_sd_deg']:.2f} (sd)" if r["theta_m_sd_deg"] is not None else ""
            print(f"  W = {r['W']:g}: {r['theta_m_mean_deg']:.2f} deg{sd}, {r['n']} layer(s), "
                  f"slip mode {', '.join(r['modes'])}")
        if r["never_slipped_seeds"]:
            print(f"dem: warning: W = {r['W']:g}: layer(s) {r['never_slipped_seeds']} did not "
                  "slip below the largest angle: theta_m above it, not in theta_m.csv",
                  file=sys.stderr)
    for r in summary["rate_check"]:
        if r["theta_slip_deg"] is not None and r["at_plan_rate_deg"] is not None:
            print(f"  rate check W = {r['W']:g}: {r['theta_slip_deg']:.2f} deg at "
                  f"{r['rate_deg_per_s']:g} deg/s against {r['at_plan_rate_deg']:.2f}")
    sh = summary["shots"]
    print(f"impacts: {sh['impacts']} ({sh['collapse']} collapse, {sh['crater']} crater)")
    mo = sh.get("max_overlap")
    if mo:
        some = ("" if mo["recorded"] == mo["impacts"] else
                f" of the {mo['recorded']} of {mo['impacts']} shots that record it (the others "
                "were written by an earlier version)")
        print(f"impacts: largest grain overlap {mo['overlap_d']:.3g} d{some} ({mo['run_id']}, "
              f"{mo['speed_mps']:.2f} m/s; the shots' stability limit {mo['limit_d']:g} d, "
              "0.1 elsewhere: the layer's soft spring)")
    ho = sh.get("holds")
    if ho:
        some = ("" if ho["recorded"] == ho["impacts"] else
                f" (of the {ho['recorded']} of {ho['impacts']} shots that record it)")
        n_long = len(ho["held_longer"])
        longer = (f"; {n_long} held longer until quiet (longest {ho['longest_hold_s']:.2g} s, "
                  f"{ho['longest_run_id']})" if n_long else "")
        print(f"impacts: baselines quiet (every sample within {ho['quiet_sigma']:g} robust sd) "
              f"after the {ho['creep_s']:g} s hold at the angle in "
              f"{ho['recorded'] - n_long} of {ho['recorded']}{longer}{some}")
        if ho["not_quiet"]:
            print(f"dem: warning: the baseline of {', '.join(ho['not_quiet'])} was still not "
                  f"quiet after the longest hold (departures up to "
                  f"{ho['max_departure_sigma']:.3g} sd): labkit may find its onset in the "
                  "baseline and reject the record", file=sys.stderr)
    for c in summary["controls"]:
        if c["outcome"] == "collapse":
            print(f"dem: warning: control {c['run_id']} (the projectile at rest) collapsed at "
                  f"{c['theta_deg']:g} deg: the layer fails there on its own", file=sys.stderr)
    noise = [c["noise_peak_mps2"] for c in summary["controls"]]
    if noise:
        worst = max(summary["controls"], key=lambda c: abs(c["mean_downslope_d"]))
        print(f"controls (the projectile placed at rest): largest excursion of the base record "
              f"{max(noise):.3g} m/s2; largest mean downslope motion "
              f"{worst['mean_downslope_d']:.3g} d ({worst['run_id']} at {worst['theta_deg']:g} deg)")
        threshold = worst.get("collapse_d") or 0.5
        if abs(worst["mean_downslope_d"]) > 0.2 * threshold:
            print(f"dem: note: control {worst['run_id']} crept {worst['mean_downslope_d']:.2f} d "
                  f"on its own at {worst['theta_deg']:g} deg (the outcome threshold is "
                  f"{threshold:g} d): shots that close to that layer's slip angle are helped by "
                  "creep", file=sys.stderr)
    for fl in summary["failed"]:
        print(f"dem: task failed: {fl['task']}: {fl['error']}", file=sys.stderr)
    print(f"campaign: {summary['out']} ({summary['files']['runs']} shots in runs.csv, "
          f"{summary['files']['theta_m_rows']} tilt tests in theta_m.csv) in "
          f"{summary['wall_s']:.0f} s")
    if hint:
        print(f"next: labkit report {summary['out']} --out {Path(summary['out']) / 'labkit'}")


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    try:
        scene = load_scene(a.scene) if a.cmd in ("check", "run") else None
        if a.cmd == "check":
            from .run import check_scene

            info = check_scene(scene, calibrate=not a.no_calibrate)
            if a.json:
                print(json.dumps(info, indent=2, default=float))
            else:
                print(f"{a.scene}: valid. contact time {info['contact_time_s']:.4g} s, dt "
                      f"{info['dt_s']:.4g} s ({info['steps_per_contact']:.1f} steps per contact)")
                print(f"  effects: {info['effects']}")
                for s in info["stages"]:
                    steps = s.get("steps", s.get("max_steps"))
                    est = s["estimated_wall_s"]
                    print(f"  {s['kind']}: {steps} steps x {s['particles']} particles"
                          + (f", about {est:.3g} s" if est is not None else ""))
            return 0
        if a.cmd == "reproduce":
            from .bed.reproduce import reproduce

            summary = reproduce(a.preset, a.out, a.scheduler, a.workers, not a.quiet, a.report,
                                beds=a.beds)
            law = summary["law"]["parameters"]
            print("  ".join(f"{k} = {v['value']:.4g} +/- {v['stderr']:.2g}" for k, v in law.items()))
            _print_flags(summary)
            failed = summary["ensemble"]["failed"] + summary["bed_preparation"]["failed"]
            for fl in failed:
                print(f"dem: task failed: {fl['path']}: {fl['error']}", file=sys.stderr)
            if summary.get("beds", 1) > 1:
                comps = summary["law"].get("covariance_components")
                sd = summary["law"].get("between_bed_sd", {})
                print(f"{summary['beds']} beds combined; scatter between beds (sd): "
                      + ", ".join(f"{k} {v:.3g}" for k, v in sd.items()) if comps else "")
            print(f"k for the lab geometry: {summary.get('k_lab', '')}")
            print(f"attenuation: {summary['attenuation']}\nreport: {summary['report']}")
            return 1 if failed else 0
        if a.cmd == "campaign":
            from .wetlayer.campaign import run_campaign
            from .wetlayer.report import write_report

            summary = run_campaign(a.preset, a.out, a.scheduler, a.workers, not a.quiet)
            if summary.get("depth_study"):
                _print_depth_study(summary)
            else:
                _print_campaign(summary)
            print(f"report: {write_report(a.out, a.report or a.out / 'report')}")
            return 1 if summary["failed"] else 0
        if a.cmd == "campaign-report":
            from .wetlayer.report import write_report

            print(f"report: {write_report(a.campaign, a.out, a.labkit)}")
            return 0
        if a.cmd == "export":
            from .export import export_run

            paths = export_run(a.run_dir, a.out, a.format, a.stage)
            print(f"dem export: {len(paths)} file(s) ({a.format}) in {a.out}")
            return 0
        if a.cmd == "fit":
            from .bed.reproduce import refit

            out = refit(a.run_dir, a.out)
            law = out["law"]["parameters"]
            print("  ".join(f"{k} = {v['value']:.4g} +/- {v['stderr']:.2g}" for k, v in law.items()))
            _print_flags(out)
            print(f"attenuation: {out['attenuation']}")
            return 0
        from .run import run_scene

        summary = run_scene(scene, a.out, a.from_, progress=not a.quiet, threads=a.threads)
        for s in summary["stages"]:
            print(f"{s['kind']}: {s['steps']} steps in {s['wall_s']:.2f} s -> {a.out / s['file']}")
        return 0
    except SceneError as exc:
        print(f"dem: error: {exc}", file=sys.stderr)
        return 2
    except (DemInstability, WallBreach) as exc:
        print(f"dem: stopped: {exc}", file=sys.stderr)
        return 3
    except (ValueError, OSError) as exc:
        print(f"dem: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
