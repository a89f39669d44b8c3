"""Campaign workflow: every shot of a campaign folder reduced into one pandas table.

``ingest_campaign`` never stops on a bad input and never drops one silently: every input
(the tables, each run-sheet row, each waveform file, files nobody refers to) gets a row in the
manifest, accepted, rejected (with the reason) or ignored.
"""

from __future__ import annotations

import io
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from .atomic import atomic_write_text
from .errors import InputError, LabkitError, ReductionError
from .io.campaign import (
    CAMPAIGN_FILE,
    RUNS_FILE,
    THETA_M_FILE,
    Campaign,
    load_campaign,
    sha256_file,
)
from .io.waveform import read_waveform
from .model.criteria import pulse_features
from .pool import available_cpus, process_pool
from .reduce import ReductionParams, _time_column_name, params_from_setup, reduce_trace

__all__ = ["IngestResult", "ingest_campaign", "write_ingest", "check_out_dir", "SHOT_COLUMNS",
           "MANIFEST_COLUMNS", "PARALLEL_MIN_SHOTS"]

SHOT_COLUMNS = ["run_id", "W", "theta_deg", "outcome", "waveform", "thickness_mm", "speed_mps",
                "theta_m_deg", "date", "notes", "alpha_peak_mps2", "t_peak_s", "onset_s", "baseline_mps2",
                "noise_rms_mps2", "snr", "polarity", "flags", "first_pulse_mps2",
                "opposite_peak_mps2", "late_excursion_mps2", "late_excursion_s", "sampling_rate_hz", "n_samples",
                "format", "sha256", "exclude"]
MANIFEST_COLUMNS = ["input", "kind", "run_id", "line", "status", "reason"]

#: Batches with fewer shots are reduced in this process (starting workers costs ~0.1 s).
PARALLEL_MIN_SHOTS = 64


@dataclass
class IngestResult:
    """Output of :func:`ingest_campaign`."""

    campaign: Campaign
    shots: pd.DataFrame
    manifest: pd.DataFrame
    theta_m: pd.DataFrame
    params: ReductionParams
    examples: dict = field(default_factory=dict)  # run_id -> (Trace, PeakResult)
    #: what the run sheet's values say in words (W beyond the pendular regime, W in percent)
    notes: list = field(default_factory=list)
    #: run_id -> what the collapse criteria read of its record (labkit.model.criteria)
    pulses: dict = field(default_factory=dict)

    @property
    def n_rejected(self) -> int:
        return int((self.manifest["status"] == "rejected").sum())


#: Water contents the run sheet's W is checked against [-]: the pendular regime (isolated
#: bridges) holds to W ~ 0.025 (bridge volume ~0.02-0.03 of a grain's: Scheel et al. 2008,
#: Nature Materials 7, 189); above 0.1 a W is more likely a percentage than a fraction.
PENDULAR_W_MAX = 0.025
PERCENT_W_MIN = 0.1


def water_content_notes(runs: pd.DataFrame) -> list[str]:
    """Notes on the run sheet's water contents: W written in percent (above
    :data:`PERCENT_W_MIN`), W beyond the pendular regime (above :data:`PENDULAR_W_MAX`)."""
    if runs is None or "W" not in runs or not len(runs):
        return []
    w = pd.to_numeric(runs["W"], errors="coerce").dropna()
    out = []
    pct = sorted(set(w[w > PERCENT_W_MIN]))
    if pct:
        out.append(f"W = {', '.join(f'{v:g}' for v in pct)} in runs.csv: above "
                   f"{PERCENT_W_MIN:g}; did you write W in percent? W is the water's volume "
                   "over the layer's, a fraction (the paper's 0 to 0.020)")
    wet = sorted(set(w[(w > PENDULAR_W_MAX) & (w <= PERCENT_W_MIN)]))
    if wet:
        out.append(f"W = {', '.join(f'{v:g}' for v in wet)}: beyond the pendular regime "
                   f"(W > {PENDULAR_W_MAX:g}: the bridges merge), where the block model's "
                   "cohesion and theta_m plateau were measured (the paper: W <= 0.020)")
    return out


#: Angles the run sheet and theta_m.csv are checked against [deg]: where every angle of a
#: table lies at or below pi/2 (1.5708, written as 1.6 with its rounding), the table most
#: likely holds radians; a granular layer's theta_m is 20 to 90 deg (its angle of repose and
#: above), and a campaign tilts its layer up to about theta_m.
RADIANS_MAX = 1.6


def angle_unit_notes(runs: pd.DataFrame, theta_m: pd.DataFrame) -> list[str]:
    """Notes on angles written in radians: every theta_deg of the run sheet, or every
    theta_m_deg of theta_m.csv, at or below :data:`RADIANS_MAX` with one above 0."""
    out = []
    for name, df, col, what in ((RUNS_FILE, runs, "theta_deg", "the inclinations"),
                                (THETA_M_FILE, theta_m, "theta_m_deg",
                                 "the angles of maximal stability (20 to 90 deg for a "
                                 "granular layer)")):
        if df is None or col not in df or not len(df):
            continue
        v = pd.to_numeric(df[col], errors="coerce").dropna()
        if len(v) and v.max() > 0 and v.max() <= RADIANS_MAX:
            out.append(f"every {col} in {name} is between {v.min():g} and {v.max():g}: "
                       f"did you write them in radians? {col} holds {what} in degrees "
                       f"({v.max():g} rad would be "
                       f"{np.degrees(v.max()):.4g} deg); the phase diagram and k read them as "
                       "degrees")
    return out


def _manifest_row(input_, kind, status, reason="", run_id="", line=None):
    return {"input": str(input_), "kind": kind, "run_id": run_id,
            "line": "" if line is None else int(line), "status": status, "reason": reason}


def ingest_campaign(root, *, reduction: dict | None = None, progress: bool = True,
                    keep_examples: int = 0, workers: int | None = None,
                    data_roots=(), criteria_features: bool = True) -> IngestResult:
    """Read, check and reduce every shot of the campaign folder ``root``.

    Parameters
    ----------
    root : str or Path
        Campaign folder (campaign.toml, runs.csv, theta_m.csv, waveform files).
    reduction : dict, optional
        Overrides of :class:`labkit.reduce.ReductionParams` (on top of campaign.toml's
        ``[reduction]`` table).
    progress : bool
        Show a progress bar on a terminal.
    keep_examples : int
        Keep this many (Trace, PeakResult) pairs in ``examples`` for figures, chosen to cover
        both outcomes.
    workers : int, optional
        Processes reducing shots in parallel (default: one per core this process may run
        on, :func:`labkit.pool.available_cpus`); they end with this process. Batches smaller than
        :data:`PARALLEL_MIN_SHOTS` run in this process. Results do not depend on it.
    data_roots : sequence of paths
        Folders besides the campaign folder where waveforms may lie. A campaign is
        self-contained by default: a waveform path that resolves outside the campaign folder
        (``../x.csv``, an absolute path, a symbolic link that points out) is rejected with its
        run_id and line, and nothing outside is opened.
    criteria_features : bool
        Tabulate each accepted shot's pulse features for the criteria
        (:func:`labkit.model.pulse_features`: the Newmark slide and the impulse above 96
        levels, Arias intensity) in the workers, from the record they reduced, into
        ``pulses``. False where nothing compares criteria (``labkit ingest``): ``pulses`` is
        then empty.

    Returns
    -------
    IngestResult

    Raises
    ------
    InputError
        When the campaign as a whole cannot be read (campaign.toml invalid, a table missing or
        with a wrong header).
    """
    camp = load_campaign(root)
    root = camp.root
    setup = camp.setup
    try:
        params = params_from_setup(setup, reduction)
    except (TypeError, ValueError) as exc:
        raise InputError(root / CAMPAIGN_FILE, f"[reduction]: {exc}") from None
    manifest = [_manifest_row(CAMPAIGN_FILE, "campaign", "accepted")]
    n_bad_runs = len(camp.run_violations)
    manifest.append(_manifest_row(RUNS_FILE, "run_sheet", "accepted",
                                  f"{len(camp.runs)} rows accepted, "
                                  f"{len({v.line for v in camp.run_violations})} rejected"
                                  if n_bad_runs else f"{len(camp.runs)} rows accepted"))
    manifest.append(_manifest_row(THETA_M_FILE, "theta_m_sheet", "accepted",
                                  f"{len(camp.theta_m)} rows accepted"))
    # rejected run-sheet rows, one manifest row per line with every broken rule
    by_line: dict[int, list] = {}
    for v in camp.run_violations:
        by_line.setdefault(v.line, []).append(v)
    raw_ids = camp.runs.attrs.get("raw_run_id", {})
    for line, vs in sorted(by_line.items()):
        reason = "; ".join((f"field '{v.field}': " if v.field else "") + v.message for v in vs)
        rid = raw_ids.get(line, "")
        who = f" (run_id {rid!r})" if rid else ""
        manifest.append(_manifest_row(f"{RUNS_FILE}:{line}", "run", "rejected",
                                      f"{RUNS_FILE}, line {line}{who}: {reason}", run_id=rid,
                                      line=line))
    for v in camp.theta_m_violations:
        manifest.append(_manifest_row(f"{THETA_M_FILE}:{v.line}", "theta_m", "rejected",
                                      str(v), line=v.line))

    roots = [root.resolve()] + [Path(d).resolve() for d in (data_roots or ())]
    runs = [run._asdict() for run in camp.runs.itertuples(index=False)]
    shared = _shared_waveforms(root, runs)
    for run in runs:
        if run["line"] in shared:
            manifest.append(_manifest_row(run["waveform"], "waveform", "rejected",
                                          f"{RUNS_FILE} line {run['line']} (run_id "
                                          f"{run['run_id']!r}): {shared[run['line']]}",
                                          run["run_id"], run["line"]))
    tasks = [(str(root), run, setup, params, roots, criteria_features) for run in runs
             if run["line"] not in shared]
    referenced = {os.path.abspath(root / r["waveform"]) for r in runs}
    n_workers = _n_workers(workers, len(tasks))
    bar = tqdm(total=len(tasks), desc="ingest", unit="shot", disable=not progress, leave=False)
    rows = []
    if n_workers > 1:
        with process_pool(n_workers) as ex:
            results = []
            for r in ex.map(_reduce_one, tasks, chunksize=max(1, len(tasks) // (8 * n_workers))):
                results.append(r)
                bar.update()
    else:
        results = []
        for t in tasks:
            results.append(_reduce_one(t))
            bar.update()
    bar.close()
    pulses = {}
    for row, mrow, feats in results:
        if row is not None:
            rows.append(row)
            if feats is not None:
                pulses[row["run_id"]] = feats
        manifest.append(mrow)
    examples = _pick_examples(root, rows, setup, params, keep_examples)
    # files in the folder that nobody refers to
    known = {os.path.abspath(root / n) for n in (CAMPAIGN_FILE, RUNS_FILE, THETA_M_FILE)}
    for p in sorted(root.rglob("*")):
        ap = os.path.abspath(p)
        if p.is_file() and ap not in referenced and ap not in known \
                and not p.name.startswith("."):
            manifest.append(_manifest_row(p.relative_to(root), "file", "ignored",
                                          "not referenced by runs.csv"))
    shots = pd.DataFrame(rows, columns=SHOT_COLUMNS)
    theta_m = camp.theta_m[["W", "theta_m_deg"]].copy()
    notes = water_content_notes(camp.runs) + angle_unit_notes(camp.runs, camp.theta_m)
    return IngestResult(camp, shots, pd.DataFrame(manifest, columns=MANIFEST_COLUMNS),
                        theta_m, params, examples, notes=notes, pulses=pulses)


def _shared_waveforms(root: Path, runs: list[dict]) -> dict[int, str]:
    """Run-sheet rows whose waveform file another row names too (after following links and
    ``..``): line -> the reason, naming every shot that shares it. One file records one shot;
    two shots on one record would be one impact counted twice (or a copy-paste slip)."""
    by_file: dict[str, list[dict]] = {}
    for run in runs:
        key = os.path.normcase(os.path.realpath(root / str(run["waveform"])))
        by_file.setdefault(key, []).append(run)
    out = {}
    for group in by_file.values():
        if len(group) < 2:
            continue
        names = ", ".join(f"{r['run_id']!r} (line {r['line']}, as {r['waveform']!r})"
                          if r["waveform"] != group[0]["waveform"] else
                          f"{r['run_id']!r} (line {r['line']})" for r in group)
        for r in group:
            out[r["line"]] = (f"{r['waveform']}: the same file is the waveform of "
                              f"{len(group)} shots, {names}; one file records one shot: give "
                              "each shot its own record (or delete the repeated rows)")
    return out


def _n_workers(workers: int | None, n_tasks: int) -> int:
    """Processes for a batch: serial for small batches, where starting workers costs more."""
    if workers is None:
        workers = available_cpus()  # (the affinity mask, where taskset or a scheduler set one)
    return 1 if n_tasks < PARALLEL_MIN_SHOTS else max(1, min(workers, n_tasks))


def _inside(path: Path, roots) -> bool:
    """Whether ``path`` (resolved: symbolic links followed) lies inside one of ``roots``."""
    real = path.resolve()
    return any(real == r or r in real.parents for r in roots)


def _read_one(root: Path, rel: str, setup, roots=None):
    path = root / rel
    if roots is not None and not _inside(path, roots):
        where = "the campaign folder" + (" or a data root" if len(roots) > 1 else "")
        raise InputError(path, f"resolves outside {where} (to {path.resolve()}); a campaign "
                         "is self-contained: keep its waveforms inside its folder, or name "
                         "their folder with --data-root", display=rel)
    try:
        size_mb = path.stat().st_size / 1e6
    except OSError:
        size_mb = 0.0  # (read_waveform names a missing file)
    limit = getattr(setup, "max_record_mb", 256.0)
    if size_mb > limit:
        raise InputError(path, f"{size_mb:.4g} MB, over the {limit:g} MB a record may have "
                         "(accelerometer.max_record_mb in campaign.toml): a shot's record is "
                         "read whole into memory, about three times its size; one impact is "
                         "~0.1 MB at the paper's rate. Raise the limit if this is one record",
                         display=rel)
    st = read_waveform(path, accel_unit=setup.accel_unit, time_unit=setup.time_unit,
                       sensitivity_mV_per_mps2=setup.sensitivity_mV_per_mps2,
                       channel=setup.channel)
    if len(st) != 1:
        raise InputError(path, f"holds {len(st)} traces; expected one per shot")
    tr = st[0]
    fs = tr.stats.sampling_rate
    rate = setup.sampling_rate_hz
    if abs(fs - rate) > setup.sampling_rate_rtol * rate:
        raise InputError(path, f"sampling rate {fs:.6g} Hz, expected {rate:.6g} Hz "
                         "(campaign.toml accelerometer.sampling_rate_hz)"
                         + _time_unit_hint(fs / rate, tr))
    return path, tr


def _time_unit_hint(ratio: float, tr) -> str:
    """Where a record's rate is the campaign's times 1000 or a millionth, the likely cause:
    its time column in another unit than its header (or accelerometer.time_unit) says."""
    name = _time_column_name(tr)
    for factor, larger in ((1e3, "1000x larger"), (1e6, "a million times larger"),
                           (1e-3, "1000x smaller"), (1e-6, "a million times smaller")):
        if abs(ratio / factor - 1) < 0.01:
            example = " (seconds read as ms?)" if factor == 1e3 else \
                " (ms read as seconds?)" if factor == 1e-3 else ""
            return (f"; that is {ratio:.4g}x the campaign's rate, as if {name!r} held values "
                    f"in a unit {larger} than it is read in{example}: check its header's "
                    "unit, or accelerometer.time_unit")
    return ""


def _text(v) -> str:
    """A run-sheet cell as text: '' where it is empty (None or NaN)."""
    return "" if v is None or (isinstance(v, float) and v != v) else str(v).strip()


def _check_finite(res) -> None:
    """A shot's numbers must be finite to enter the tables and the fits: one bad shot is
    rejected with its reason, and never costs the report."""
    bad = {n: getattr(res, n) for n in ("alpha_peak_mps2", "t_peak_s", "onset_s",
                                         "baseline_mps2", "noise_rms_mps2")
           if not np.isfinite(getattr(res, n))}
    if bad:
        raise ReductionError("the reduction gave non-finite numbers ("
                             + ", ".join(f"{n} = {v}" for n, v in bad.items())
                             + "): the record's values overflow the arithmetic")


def _reduce_one(task):
    """Read, check and reduce one run-sheet row: (shot row or None, manifest row)."""
    root, run, setup, params, roots, with_features = task
    root = Path(root)
    rel = Path(run["waveform"])
    try:
        path, tr = _read_one(root, run["waveform"], setup, roots)
        res = reduce_trace(tr, params)
        _check_finite(res)
    except LabkitError as exc:
        # every message names the file one way, relative to the campaign, after the run
        if isinstance(exc, InputError) and exc.path is not None:
            msg = str(exc.shown_as(str(rel)))
        else:
            msg = f"{rel}: {exc}"
        msg = f"{RUNS_FILE} line {run['line']} (run_id {run['run_id']!r}): {msg}"
        why = _text(run.get("exclude"))
        if why:  # excluded by the run sheet anyway: said, not rejected
            return None, _manifest_row(rel, "waveform", "excluded",
                                       f"excluded: {why} (its record could not be reduced "
                                       f"either: {msg})", run["run_id"], run["line"]), None
        if "non-finite" in msg:
            msg += (f"; repair those rows of the file, or give the shot a reason in "
                    f"{RUNS_FILE}'s exclude column to leave it out with the reason recorded")
        return None, _manifest_row(rel, "waveform", "rejected", msg, run["run_id"],
                                   run["line"]), None
    th = run.get("thickness_mm")
    thickness = th if th is not None and not pd.isna(th) else setup.layer_thickness_m * 1e3
    sp = run.get("speed_mps")
    speed = sp if sp is not None and not pd.isna(sp) else setup.impact_speed_mps
    row = {
        "run_id": run["run_id"], "W": run["W"], "theta_deg": run["theta_deg"],
        "outcome": run["outcome"], "waveform": str(rel), "thickness_mm": thickness,
        "speed_mps": speed,
        "theta_m_deg": run.get("theta_m_deg", float("nan")),
        "date": run.get("date") or "", "notes": run.get("notes") or "",
        "alpha_peak_mps2": res.alpha_peak_mps2, "t_peak_s": res.t_peak_s,
        "onset_s": res.onset_s, "baseline_mps2": res.baseline_mps2,
        "noise_rms_mps2": res.noise_rms_mps2, "snr": res.snr,
        "polarity": "negative" if res.polarity < 0 else "positive",
        "flags": ";".join(res.flags), "first_pulse_mps2": res.extra.get("first_pulse_mps2"),
        # with peak_sign = 'declared': the other side's largest excursion (else empty)
        "opposite_peak_mps2": res.extra.get("opposite_peak_mps2"),
        "late_excursion_mps2": res.extra.get("late_excursion_mps2"),
        "late_excursion_s": res.extra.get("late_excursion_s"),
        "sampling_rate_hz": tr.stats.sampling_rate,
        "n_samples": tr.stats.npts, "format": tr.stats.labkit.format,
        "sha256": sha256_file(path),
        "exclude": _text(run.get("exclude")),
    }
    pulse = res.extra.pop("pulse_mps2", None)
    feats = (pulse_features(pulse, tr.stats.sampling_rate, setup.gravity_mps2)
             if with_features and pulse is not None and len(pulse) else None)
    if feats is not None:  # the peak criterion reads alpha_peak as the reduction picked it
        feats.alpha_peak_mps2 = res.alpha_peak_mps2
    if row["exclude"]:
        mrow = _manifest_row(rel, "waveform", "excluded", f"excluded: {row['exclude']}",
                             run["run_id"], run["line"])
    else:
        mrow = _manifest_row(rel, "waveform", "accepted",
                             ("flags: " + ", ".join(res.flags)) if res.flags else "",
                             run["run_id"], run["line"])
    return row, mrow, feats


def _pick_examples(root, rows, setup, params, n):
    """Up to n accepted shots for the waveform figure, both outcomes represented."""
    if n <= 0 or not rows:
        return {}
    chosen = []
    for outcome in ("collapse", "crater"):
        chosen += [r for r in rows if r["outcome"] == outcome][: max(1, n // 2)]
    chosen += [r for r in rows if r not in chosen]
    examples = {}
    for r in chosen[:n]:
        _, tr = _read_one(root, r["waveform"], setup)
        examples[r["run_id"]] = _Example(tr, reduce_trace(tr, params), r["outcome"])
    return examples


@dataclass
class _Example:
    trace: object
    result: object
    outcome: str


def _csv_text(df: pd.DataFrame) -> str:
    buf = io.StringIO()
    df.to_csv(buf, index=False, float_format="%.10g")
    return buf.getvalue()


def check_out_dir(out_dir, campaign, option: str = "--out") -> Path:
    """Refuse an output folder that would write among a campaign's raw files: the campaign
    folder itself (outputs share names with raw files: theta_m.csv, manifest.csv), or a folder
    inside it that holds one of its inputs (its waveforms' folder). A fresh folder inside the
    campaign (``runs/wet/labkit``, as dem's guide writes) is allowed: it holds no input, and a
    later ingest lists its files as ignored.

    ``campaign``: a :class:`~labkit.io.campaign.Campaign`, or its folder (then read only when
    ``out_dir`` lies inside it). Returns ``out_dir`` as a Path."""
    out = Path(out_dir)
    camp = campaign if isinstance(campaign, Campaign) else None
    root_given = camp.root if camp is not None else Path(campaign)
    real, root = out.resolve(), root_given.resolve()
    if real == root:
        raise InputError(out, f"{option} is the campaign folder {str(root_given)!r}: labkit "
                         "never writes into a campaign (shots.csv, manifest.csv and theta_m.csv "
                         "would overwrite or sit among its raw files); choose a folder outside "
                         "it")
    if root not in real.parents:
        return out
    if camp is None:
        camp = load_campaign(root_given)
    inputs = [root / n for n in (CAMPAIGN_FILE, RUNS_FILE, THETA_M_FILE)] + \
        [root / str(w) for w in camp.runs["waveform"]]
    held = [p for p in inputs if real in Path(os.path.abspath(p)).parents
            or real in p.resolve().parents]
    if held:
        rel = os.path.relpath(held[0], root)
        raise InputError(out, f"{option} lies inside the campaign folder {str(root_given)!r} "
                         f"and holds {len(held)} of its inputs (e.g. {rel!r}): labkit never "
                         "writes among a campaign's raw files; choose a folder that holds none "
                         "(outside the campaign, or a new one such as "
                         f"{str(Path(root_given) / 'labkit')!r})")
    return out


def write_ingest(result: IngestResult, out_dir) -> dict:
    """Write shots.csv, manifest.csv and theta_m.csv into ``out_dir`` (atomically).

    Returns the paths written. An ``out_dir`` that is the campaign folder, or inside it, is
    refused (:func:`check_out_dir`).
    """
    out = check_out_dir(out_dir, result.campaign)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"shots": out / "shots.csv", "manifest": out / "manifest.csv",
             "theta_m": out / "theta_m.csv"}
    atomic_write_text(paths["shots"], _csv_text(result.shots))
    atomic_write_text(paths["manifest"], _csv_text(result.manifest))
    atomic_write_text(paths["theta_m"], _csv_text(result.theta_m))
    return paths


def has_flag(shots: pd.DataFrame, flag: str) -> np.ndarray:
    """Boolean mask of the shots carrying ``flag``."""
    flags = shots["flags"].fillna("").astype(str)
    return flags.str.split(";").apply(lambda fl: flag in fl).to_numpy(dtype=bool)


def late_peak_lines(shots: pd.DataFrame) -> list[str]:
    """What the CLI and the report say of late peaks, shot by shot: the shots whose alpha_peak
    is a later, larger excursion after their impact's pulse had decayed (flag ``late_peak``),
    with the first pulse's peak beside it; and the shots whose record holds such an excursion
    beyond the search window (their alpha_peak is the pulse's)."""
    out = []
    late = shots[has_flag(shots, "late_peak")] if len(shots) else shots
    if len(late):
        each = "; ".join(
            f"{r.run_id} (alpha_peak {r.alpha_peak_mps2:.4g} m/s2 at {r.t_peak_s - r.onset_s:.4g}"
            f" s after the onset; first pulse {r.first_pulse_mps2:.4g})"
            for r in late.itertuples())
        out.append(f"{len(late)} shot(s) flagged late_peak: the largest excursion of the record "
                   "came after the impact's pulse had decayed, so it is not the impact's: "
                   f"{each}. They are left out of the k fit; a search window "
                   "([reduction] search_window_s, or --search-window-ms) reads the pulse.")
    if "late_excursion_mps2" in shots and len(shots):
        beyond = shots[shots["late_excursion_mps2"].notna() & ~has_flag(shots, "late_peak")]
        if len(beyond):
            top = beyond.sort_values("late_excursion_mps2", ascending=False)
            shown = ", ".join(f"{r.run_id} ({r.late_excursion_mps2:.4g} m/s2 at "
                              f"{r.late_excursion_s - r.onset_s:.4g} s)"
                              for r in top.head(LATE_NAMED).itertuples())
            more = (f", and {len(beyond) - LATE_NAMED} more (every one in shots.csv, "
                    "late_excursion_mps2)" if len(beyond) > LATE_NAMED else "")
            out.append(f"{len(beyond)} shot(s) whose record holds a larger excursion after "
                       "the impact's pulse had decayed, beyond the search window (alpha_peak "
                       f"is the pulse's; they stay in the fit), the largest first: {shown}"
                       f"{more}.")
    return out


#: Shots named in the note on late excursions beyond the search window (the rest are in
#: shots.csv); the shots flagged late_peak, left out of the fit, are all named.
LATE_NAMED = 10


def fit_mask(shots: pd.DataFrame, exclude_flags=("clipped", "late_peak")) -> np.ndarray:
    """Boolean mask of shots usable in fits: none of ``exclude_flags`` set (clipped: alpha_peak
    a lower bound; late_peak: alpha_peak not the impact's)."""
    keep = np.ones(len(shots), dtype=bool)
    for f in exclude_flags:
        keep &= ~has_flag(shots, f)
    return keep
