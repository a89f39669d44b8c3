"""Campaign workflow: every shot of a campaign folder reduced into one pandas table.

``ingest_campaign`` never stops on a bad input and never drops one silently: every input
(the tables, each run-sheet row, each waveform file, files nobody refers to) gets a row in the
manifest, accepted, rejected (with the reason) or ignored.
"""

from __future__ import annotations

import io
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from tqdm.auto import tqdm

from .atomic import atomic_write_text
from .errors import InputError, LabkitError
from .io.campaign import (CAMPAIGN_FILE, RUNS_FILE, THETA_M_FILE, Campaign, load_campaign,
                          sha256_file)
from .io.waveform import read_waveform
from .reduce import ReductionParams, params_from_setup, reduce_trace

__all__ = ["IngestResult", "ingest_campaign", "write_ingest", "SHOT_COLUMNS",
           "MANIFEST_COLUMNS", "FATAL_FLAGS"]

SHOT_COLUMNS = ["run_id", "W", "theta_deg", "outcome", "waveform", "thickness_mm", "date",
                "notes", "alpha_peak_mps2", "t_peak_s", "onset_s", "baseline_mps2",
                "noise_rms_mps2", "snr", "polarity", "flags", "sampling_rate_hz", "n_samples",
                "format", "sha256"]
MANIFEST_COLUMNS = ["input", "kind", "run_id", "line", "status", "reason"]

#: Flags that keep a shot out of fits by default (it stays in shots.csv, flagged).
FATAL_FLAGS: frozenset = frozenset()


@dataclass
class IngestResult:
    """Output of :func:`ingest_campaign`."""

    campaign: Campaign
    shots: pd.DataFrame
    manifest: pd.DataFrame
    theta_m: pd.DataFrame
    params: ReductionParams
    examples: dict = field(default_factory=dict)  # run_id -> (Trace, PeakResult)

    @property
    def n_rejected(self) -> int:
        return int((self.manifest["status"] == "rejected").sum())


def _manifest_row(input_, kind, status, reason="", run_id="", line=None):
    return {"input": str(input_), "kind": kind, "run_id": run_id,
            "line": "" if line is None else int(line), "status": status, "reason": reason}


def ingest_campaign(root, *, reduction: dict | None = None, progress: bool = True,
                    keep_examples: int = 0) -> IngestResult:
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
    for line, vs in sorted(by_line.items()):
        reason = "; ".join((f"field '{v.field}': " if v.field else "") + v.message for v in vs)
        manifest.append(_manifest_row(f"{RUNS_FILE}:{line}", "run", "rejected",
                                      f"{RUNS_FILE}, line {line}: {reason}", line=line))
    for v in camp.theta_m_violations:
        manifest.append(_manifest_row(f"{THETA_M_FILE}:{v.line}", "theta_m", "rejected",
                                      str(v), line=v.line))

    rows = []
    examples: dict = {}
    referenced = set()
    it = camp.runs.itertuples(index=False)
    bar = tqdm(it, total=len(camp.runs), desc="ingest", unit="shot", disable=not progress,
               leave=False)
    rate = setup.sampling_rate_hz
    for run in bar:
        rel = Path(run.waveform)
        path = (root / rel)
        referenced.add(path.resolve())
        try:
            st = read_waveform(path, accel_unit=setup.accel_unit, time_unit=setup.time_unit,
                               sensitivity_mV_per_mps2=setup.sensitivity_mV_per_mps2)
            if len(st) != 1:
                raise InputError(path, f"holds {len(st)} traces; expected one per shot")
            tr = st[0]
            fs = tr.stats.sampling_rate
            if abs(fs - rate) > setup.sampling_rate_rtol * rate:
                raise InputError(path, f"sampling rate {fs:.6g} Hz, expected {rate:.6g} Hz "
                                 "(campaign.toml accelerometer.sampling_rate_hz)")
            res = reduce_trace(tr, params)
        except LabkitError as exc:
            msg = str(exc)
            if not msg.startswith(str(path)):
                msg = f"{path}: {msg}"
            manifest.append(_manifest_row(rel, "waveform", "rejected", msg, run.run_id,
                                          run.line))
            continue
        thickness = run.thickness_mm if run.thickness_mm is not None and \
            not pd.isna(run.thickness_mm) else setup.layer_thickness_m * 1e3
        rows.append({
            "run_id": run.run_id, "W": run.W, "theta_deg": run.theta_deg,
            "outcome": run.outcome, "waveform": str(rel), "thickness_mm": thickness,
            "date": run.date or "", "notes": run.notes or "",
            "alpha_peak_mps2": res.alpha_peak_mps2, "t_peak_s": res.t_peak_s,
            "onset_s": res.onset_s, "baseline_mps2": res.baseline_mps2,
            "noise_rms_mps2": res.noise_rms_mps2, "snr": res.snr,
            "polarity": "negative" if res.polarity < 0 else "positive",
            "flags": ";".join(res.flags), "sampling_rate_hz": fs, "n_samples": tr.stats.npts,
            "format": tr.stats.labkit.format, "sha256": sha256_file(path),
        })
        manifest.append(_manifest_row(rel, "waveform", "accepted",
                                      ("flags: " + ", ".join(res.flags)) if res.flags else "",
                                      run.run_id, run.line))
        if len(examples) < keep_examples:
            have = {r.outcome for r in examples.values()} if examples else set()
            if run.outcome not in have or len(examples) < keep_examples - 1:
                examples[run.run_id] = _Example(tr, res, run.outcome)
    bar.close()
    # files in the folder that nobody refers to
    known = {(root / n).resolve() for n in (CAMPAIGN_FILE, RUNS_FILE, THETA_M_FILE)}
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.resolve() not in referenced and p.resolve() not in known \
                and not p.name.startswith("."):
            manifest.append(_manifest_row(p.relative_to(root), "file", "ignored",
                                          "not referenced by runs.csv"))
    shots = pd.DataFrame(rows, columns=SHOT_COLUMNS)
    theta_m = camp.theta_m[["W", "theta_m_deg"]].copy()
    return IngestResult(camp, shots, pd.DataFrame(manifest, columns=MANIFEST_COLUMNS),
                        theta_m, params, examples)


@dataclass
class _Example:
    trace: object
    result: object
    outcome: str


def _csv_text(df: pd.DataFrame) -> str:
    buf = io.StringIO()
    df.to_csv(buf, index=False, float_format="%.10g")
    return buf.getvalue()


def write_ingest(result: IngestResult, out_dir) -> dict:
    """Write shots.csv, manifest.csv and theta_m.csv into ``out_dir`` (atomically).

    Returns the paths written.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = {"shots": out / "shots.csv", "manifest": out / "manifest.csv",
             "theta_m": out / "theta_m.csv"}
    atomic_write_text(paths["shots"], _csv_text(result.shots))
    atomic_write_text(paths["manifest"], _csv_text(result.manifest))
    atomic_write_text(paths["theta_m"], _csv_text(result.theta_m))
    return paths


def fit_mask(shots: pd.DataFrame, exclude_flags=("clipped",)) -> np.ndarray:
    """Boolean mask of shots usable in fits: none of ``exclude_flags`` set."""
    flags = shots["flags"].fillna("").astype(str)
    keep = np.ones(len(shots), dtype=bool)
    for f in exclude_flags:
        keep &= ~flags.str.split(";").apply(lambda fl, f=f: f in fl).to_numpy()
    return keep
