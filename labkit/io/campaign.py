"""Campaign folder reader: ``campaign.toml``, ``runs.csv``, ``theta_m.csv``.

The folder layout and every field are documented in ``raw_data_schema/`` and the README.
Whole-file problems (unreadable TOML, a missing required column) raise :class:`InputError`;
problems of single rows are returned as :class:`raw_data_schema.Violation` records so that a
batch can reject those rows and keep the rest.
"""

from __future__ import annotations

import csv
import hashlib
import io
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import pandas as pd

import raw_data_schema

from ..constants import G_TO_KG, MM_TO_M, STANDARD_GRAVITY_MPS2
from ..errors import InputError

__all__ = ["Setup", "Campaign", "read_setup", "load_runs", "load_theta_m", "load_campaign",
           "CAMPAIGN_FILE", "RUNS_FILE", "THETA_M_FILE"]

CAMPAIGN_FILE = "campaign.toml"
RUNS_FILE = "runs.csv"
THETA_M_FILE = "theta_m.csv"


@dataclass(frozen=True)
class Setup:
    """Set-up constants of a campaign, in SI units."""

    grain_diameter_m: float
    container_width_m: float
    container_length_m: float
    layer_thickness_m: float
    projectile_diameter_m: float
    projectile_mass_kg: float
    impact_speed_mps: float
    impact_speed_err_mps: float
    sampling_rate_hz: float
    gravity_mps2: float = STANDARD_GRAVITY_MPS2
    layer_thickness_err_m: float = 0.0
    grain_diameter_err_m: float = 0.0
    sampling_rate_rtol: float = 1e-4
    accel_unit: str = "m/s^2"
    time_unit: str = "s"
    sensitivity_mV_per_mps2: float | None = None
    polarity: int = -1
    clip_level_mps2: float | None = None
    reduction: dict = field(default_factory=dict)
    name: str = ""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_setup(path) -> tuple[Setup, dict]:
    """Parse and validate ``campaign.toml``; return the SI :class:`Setup` and the raw dict."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "missing; every campaign folder needs a campaign.toml "
                         "(see raw_data_schema/campaign.schema.json)")
    try:
        doc = tomllib.loads(path.read_text("utf-8-sig"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise InputError(path, f"not valid TOML: {exc}") from None
    violations = raw_data_schema.validate_document(doc, "campaign", str(path))
    if violations:
        raise InputError(path, "; ".join(
            (f"key '{v.field}': " if v.field else "") + v.message for v in violations))
    s, a = doc["setup"], doc["accelerometer"]
    setup = Setup(
        grain_diameter_m=s["grain_diameter_mm"] * MM_TO_M,
        container_width_m=s["container_width_mm"] * MM_TO_M,
        container_length_m=s["container_length_mm"] * MM_TO_M,
        layer_thickness_m=s["layer_thickness_mm"] * MM_TO_M,
        layer_thickness_err_m=s.get("layer_thickness_err_mm", 0.0) * MM_TO_M,
        grain_diameter_err_m=s.get("grain_diameter_err_mm", 0.0) * MM_TO_M,
        projectile_diameter_m=s["projectile_diameter_mm"] * MM_TO_M,
        projectile_mass_kg=s["projectile_mass_g"] * G_TO_KG,
        impact_speed_mps=float(s["impact_speed_mps"]),
        impact_speed_err_mps=float(s["impact_speed_err_mps"]),
        gravity_mps2=float(s.get("gravity_mps2", STANDARD_GRAVITY_MPS2)),
        sampling_rate_hz=float(a["sampling_rate_hz"]),
        sampling_rate_rtol=float(a.get("sampling_rate_rtol", 1e-4)),
        accel_unit=a.get("unit", "m/s^2"),
        time_unit=a.get("time_unit", "s"),
        sensitivity_mV_per_mps2=a.get("sensitivity_mV_per_mps2"),
        polarity=-1 if a.get("polarity", "negative") == "negative" else 1,
        clip_level_mps2=a.get("clip_level_mps2"),
        reduction=dict(doc.get("reduction", {})),
        name=doc.get("campaign", {}).get("name", path.parent.name),
    )
    return setup, doc


def _read_table(path: Path, name: str):
    if not path.exists():
        raise InputError(path, f"missing; expected the {name} table "
                         f"(see raw_data_schema/{name}.schema.json)")
    text = path.read_text("utf-8-sig")
    if not text.strip():
        raise InputError(path, "empty file; expected a header row and data rows")
    rows = [r for r in csv.reader(io.StringIO(text))]
    # blank lines are allowed anywhere; keep line numbers right
    numbered = [(i + 1, r) for i, r in enumerate(rows) if any(c.strip() for c in r)]
    header_line, header = numbered[0]
    data = [r for _, r in numbered[1:]]
    lines = [ln for ln, _ in numbered[1:]]
    records, row_v, table_v = raw_data_schema.validate_table(header, data, name, str(path),
                                                             first_data_line=header_line + 1)
    if table_v:
        raise InputError(path, "; ".join(v.message for v in table_v), row=table_v[0].line)
    # map positions back to true line numbers when blank lines were skipped
    pos_to_line = {header_line + 1 + k: ln for k, ln in enumerate(lines)}
    records = [(pos_to_line[ln], rec) for ln, rec in records]
    row_v = [raw_data_schema.Violation(v.path, pos_to_line.get(v.line, v.line), v.field,
                                       v.message) for v in row_v]
    return records, row_v


def load_runs(path):
    """Read and validate ``runs.csv``.

    Returns
    -------
    runs : pandas.DataFrame
        Accepted rows with columns run_id, W, theta_deg, outcome, waveform, thickness_mm, date,
        notes and ``line`` (1-based line in runs.csv).
    violations : list of raw_data_schema.Violation
        One per broken rule; the rows concerned are not in ``runs``.
    """
    path = Path(path)
    records, row_v = _read_table(path, "runs")
    cols = [f["name"] for f in raw_data_schema.load_schema("runs")["fields"]]
    df = pd.DataFrame([{**rec, "line": ln} for ln, rec in records], columns=cols + ["line"])
    return df, row_v


def load_theta_m(path):
    """Read and validate ``theta_m.csv``: columns W, theta_m_deg, line."""
    path = Path(path)
    records, row_v = _read_table(path, "theta_m")
    df = pd.DataFrame([{**rec, "line": ln} for ln, rec in records],
                      columns=["W", "theta_m_deg", "line"])
    return df, row_v


@dataclass
class Campaign:
    """A campaign folder, read and validated (waveforms are not read here)."""

    root: Path
    setup: Setup
    toml: dict
    runs: pd.DataFrame
    run_violations: list
    theta_m: pd.DataFrame
    theta_m_violations: list
    hashes: dict  # relative path -> sha256 of the tables and toml


def load_campaign(root) -> Campaign:
    """Read ``campaign.toml``, ``runs.csv`` and ``theta_m.csv`` of the folder ``root``.

    Raises :class:`InputError` when the campaign as a whole is unreadable.
    """
    root = Path(root)
    if not root.is_dir():
        raise InputError(root, "not a folder; expected a campaign folder with campaign.toml, "
                         "runs.csv and theta_m.csv")
    setup, doc = read_setup(root / CAMPAIGN_FILE)
    runs, run_v = load_runs(root / RUNS_FILE)
    theta_m, th_v = load_theta_m(root / THETA_M_FILE)
    hashes = {n: _sha256(root / n) for n in (CAMPAIGN_FILE, RUNS_FILE, THETA_M_FILE)}
    return Campaign(root, setup, doc, runs, run_v, theta_m, th_v, hashes)


sha256_file = _sha256
