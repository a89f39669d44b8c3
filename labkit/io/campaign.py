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
import math
import re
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
    channel: str | None = None
    max_record_mb: float = 256.0
    reduction: dict = field(default_factory=dict)
    name: str = ""


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def read_table_text(path: Path) -> str:
    """The text of a campaign's own file (campaign.toml, runs.csv, theta_m.csv): UTF-8, with or
    without a BOM, or UTF-16 with its BOM (Excel writes both). A file in another encoding is
    refused naming its line; anything but a regular file (a FIFO would block forever, a
    device would never end) is refused unread."""
    if not path.is_file():
        raise InputError(path, "not a regular file; expected a text file")
    raw = path.read_bytes()
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        try:
            return raw.decode("utf-16")
        except UnicodeDecodeError as exc:
            raise InputError(path, f"starts with a UTF-16 mark but is not UTF-16 ({exc.reason} "
                             f"at byte {exc.start})") from None
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw.count(b"\n", 0, exc.start) + 1
        byte = raw[exc.start:exc.start + 1].hex()
        guess = raw[exc.start:exc.start + 1].decode("latin-1")
        raise InputError(path, f"not UTF-8: byte 0x{byte} ({guess!r} in Latin-1); save it as "
                         "UTF-8 (or UTF-16: a spreadsheet's 'CSV UTF-8' or 'Unicode text')",
                         row=line) from None


def read_setup(path) -> tuple[Setup, dict]:
    """Parse and validate ``campaign.toml``; return the SI :class:`Setup` and the raw dict.

    A misspelt key is named with its table and line, and the nearest valid key."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "missing; every campaign folder needs a campaign.toml "
                         "(see raw_data_schema/campaign.schema.json)")
    text = read_table_text(path)
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(path, f"not valid TOML: {exc}") from None
    except RecursionError:
        raise InputError(path, "not valid TOML: its tables or arrays are nested too deeply to "
                         "read") from None
    nonfinite = _non_finite(doc)
    if nonfinite:
        msgs = [f"key '{k}': {v!r} is not a finite number; expected a number (TOML's nan "
                "and inf are not values of a set-up)" for k, v in nonfinite]
        msgs = [m if i == 0 or _toml_line(text, k) is None else
                f"line {_toml_line(text, k)}: {m}"
                for i, (m, (k, _)) in enumerate(zip(msgs, nonfinite, strict=True))]
        raise InputError(path, "; ".join(msgs), row=_toml_line(text, nonfinite[0][0]))
    violations = raw_data_schema.validate_document(doc, "campaign", str(path))
    if violations:
        msgs = []
        for k, v in enumerate(violations):
            named = (v.field is None or f"'{v.field.rsplit('.', 1)[-1]}'" in v.message
                     or f"[{v.field}]" in v.message)
            m = v.message if named else f"key '{v.field}': {v.message}"
            line = _toml_line(text, v.field) if v.field else None
            if k and line is not None:
                m = f"line {line}: {m}"
            msgs.append(m)
        first = violations[0]
        raise InputError(path, "; ".join(msgs),
                         row=_toml_line(text, first.field) if first.field else None)
    s, a = doc["setup"], doc["accelerometer"]
    z_tilde = s["layer_thickness_mm"] / s["grain_diameter_mm"]
    if not Z_TILDE_RANGE[0] <= z_tilde <= Z_TILDE_RANGE[1]:
        raise InputError(path, f"key 'setup.layer_thickness_mm' ({s['layer_thickness_mm']:g}) "
                         f"over 'setup.grain_diameter_mm' ({s['grain_diameter_mm']:g}) is "
                         f"Z/d_g = {z_tilde:.3g} grains: expected {Z_TILDE_RANGE[0]:g} to "
                         f"{Z_TILDE_RANGE[1]:g} (the paper's layer: 70)",
                         row=_toml_line(text, "setup.layer_thickness_mm"))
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
        channel=a.get("channel"),
        max_record_mb=float(a.get("max_record_mb", 256.0)),
        reduction=dict(doc.get("reduction", {})),
        name=doc.get("campaign", {}).get("name", path.parent.name),
    )
    return setup, doc


#: Layer thicknesses a campaign may have, in grains (Z/d_g) [-]: at least one grain, and
#: at most 1e5 (the paper's layer: 70); beyond them the attenuation law's numbers overflow.
Z_TILDE_RANGE = (1.0, 1e5)


def _non_finite(doc, prefix: str = "") -> list[tuple[str, float]]:
    """``(dotted key, value)`` of every nan or inf number in a parsed TOML document (a JSON
    Schema's bounds do not catch NaN: every comparison with it is false)."""
    out = []
    items = doc.items() if isinstance(doc, dict) else enumerate(doc)
    for k, v in items:
        key = f"{prefix}.{k}" if prefix and isinstance(doc, dict) else (
            str(k) if isinstance(doc, dict) else prefix)
        if isinstance(v, float) and not math.isfinite(v):
            out.append((key, v))
        elif isinstance(v, dict | list):
            out += _non_finite(v, key)
    return out


def _toml_line(text: str, dotted: str) -> int | None:
    """1-based line of key ``a.b`` in a TOML text (its table header, then the key), if found."""
    parts = dotted.split(".")
    key = parts[-1]
    table = ".".join(parts[:-1])
    in_table = table == ""
    for i, line in enumerate(text.splitlines(), 1):
        st = line.strip()
        if st.startswith("["):
            in_table = st.strip("[] ").split("#")[0].strip() == table
            if not table and st.strip("[] ") == key:
                return i
            continue
        if in_table and re.match(rf"^\s*['\"]?{re.escape(key)}['\"]?\s*=", line):
            return i
    return None


#: Separators a run sheet may use (a spreadsheet in a European locale writes ';' with a
#: decimal comma), in the order they are tried.
TABLE_SEPARATORS = (",", ";", "\t")


def _sniff_separator(header_line: str, fields: list[str]) -> str | None:
    """The separator that splits the header into the most known column names."""
    best, n_best = None, 0
    for sep in TABLE_SEPARATORS:
        cols = [c.strip().strip('"') for c in header_line.split(sep)]
        n = sum(c in fields for c in cols)
        if n > n_best:
            best, n_best = sep, n
    return best


def _split_header(line: str, sep: str) -> list[str]:
    return next(csv.reader([line], delimiter=sep), [])


def _csv_records(path: Path, text: str, sep: str, n_columns: int):
    """``(line, row)`` of each record of a CSV text, ``line`` the 1-based line it starts on.

    A quoted cell may hold a line break (a spreadsheet writes one for a note on two lines), but
    a quote left open swallows every row after it into one cell: a cell whose lines would
    themselves be rows of the table, or one that runs to the end of the file, is refused with
    the line where its quote opened."""
    reader = csv.reader(io.StringIO(text), delimiter=sep)
    out = []
    start = 1
    while True:
        try:
            row = next(reader)
        except StopIteration:
            break
        except csv.Error as exc:  # e.g. a cell longer than the csv module's 128 KiB limit
            raise InputError(path, f"cannot read the row that starts here ({exc}): a quote "
                             "opened on this line and never closed? Close it (a quote inside "
                             'a cell is written twice: "")', row=start) from None
        end = reader.line_num
        if end > start:
            for j, cell in enumerate(row):
                if "\n" not in cell:
                    continue
                inner = cell.split("\n")[1:]
                rowlike = [k for k, ln in enumerate(inner)
                           if len(_split_header(ln, sep)) >= n_columns > 1]
                unclosed = text.count('"') % 2 == 1  # (a quote in a cell is doubled)
                if rowlike or unclosed:
                    first = start + 1 + (rowlike[0] if rowlike else 0)
                    raise InputError(
                        path, f"a quoted cell (column {j + 1}) opens on this line and is not "
                        f"closed on it: it runs to line {end} and swallows "
                        f"{end - start} line(s) that would be rows of their own, from line "
                        f"{first} ({inner[rowlike[0] if rowlike else 0][:60]!r}); close the "
                        'quote (a quote inside a cell is written twice: "")', row=start)
        out.append((start, row))
        start = end + 1
    return out


def _read_table(path: Path, name: str):
    if not path.exists():
        raise InputError(path, f"missing; expected the {name} table "
                         f"(see raw_data_schema/{name}.schema.json)")
    text = read_table_text(path)
    if not text.strip():
        raise InputError(path, "empty file; expected a header row and data rows")
    fields = [f["name"] for f in raw_data_schema.load_schema(name)["fields"]]
    lines_all = text.splitlines()
    header_idx = next(i for i, ln in enumerate(lines_all) if ln.strip())
    sep = _sniff_separator(lines_all[header_idx], fields)
    if sep is None:
        found = sorted({c for c in lines_all[header_idx] if c in "|:,;\t "},
                       key=lines_all[header_idx].count, reverse=True)
        seen = repr(found[0]) if found else "no separator"
        required = [f["name"] for f in raw_data_schema.load_schema(name)["fields"]
                    if f.get("constraints", {}).get("required")]
        raise InputError(path, f"cannot read the header {lines_all[header_idx][:80]!r}: with "
                         "',', ';' or a tab as the separator it names none of the columns "
                         f"{required} (found {seen}); expected e.g. "
                         f"'{','.join(required)}'", row=header_idx + 1)
    # blank lines are allowed anywhere, and a quoted cell may span lines: each row keeps the
    # line it starts on
    numbered = [(ln, r) for ln, r in _csv_records(path, text, sep, len(_split_header(
        lines_all[header_idx], sep))) if any(c.strip() for c in r)]
    header_line, header = numbered[0]
    data = [r for _, r in numbered[1:]]
    lines = [ln for ln, _ in numbered[1:]]
    decimal = "."
    if sep != ",":  # a decimal comma in the numeric columns (a European spreadsheet)
        numeric = [header.index(f["name"]) for f in raw_data_schema.load_schema(name)["fields"]
                   if f.get("type") == "number" and f["name"] in header]
        if any("," in r[j] for r in data for j in numeric if j < len(r)):
            decimal = ","
            data = [[c.replace(",", ".") if j in numeric else c for j, c in enumerate(r)]
                    for r in data]
    records, row_v, table_v = raw_data_schema.validate_table(header, data, name, str(path),
                                                             first_data_line=header_line + 1)
    if table_v:
        raise InputError(path, "; ".join(v.message for v in table_v), row=table_v[0].line)
    # map positions back to true line numbers when blank lines were skipped
    pos_to_line = {header_line + 1 + k: ln for k, ln in enumerate(lines)}
    records = [(pos_to_line[ln], rec) for ln, rec in records]
    row_v = [raw_data_schema.Violation(v.path, pos_to_line.get(v.line, v.line), v.field,
                                       v.message) for v in row_v]
    # what each line's row said, as written (a rejected row keeps its run_id in the manifest)
    raw_by_line = {ln: dict(zip([h.strip() for h in header], r, strict=False))
                   for ln, r in zip(lines, data, strict=True)}
    return records, row_v, {"separator": sep, "decimal": decimal, "raw": raw_by_line}


#: Values of runs.csv's exclude column that mean "not excluded" (a spreadsheet's boolean
#: column, written FALSE; a 0 or a no), compared without case: any other value is the reason.
NOT_EXCLUDED = frozenset({"false", "no", "0", "n", "f"})


def load_runs(path):
    """Read and validate ``runs.csv``.

    Returns
    -------
    runs : pandas.DataFrame
        Accepted rows with columns run_id, W, theta_deg, outcome, waveform, thickness_mm,
        speed_mps, date, notes and ``line`` (1-based line in runs.csv).
    violations : list of raw_data_schema.Violation
        One per broken rule; the rows concerned are not in ``runs``.
    """
    path = Path(path)
    records, row_v, info = _read_table(path, "runs")
    cols = [f["name"] for f in raw_data_schema.load_schema("runs")["fields"]]
    df = pd.DataFrame([{**rec, "line": ln} for ln, rec in records], columns=cols + ["line"])
    if "exclude" in df:  # a spreadsheet's boolean FALSE is no reason to leave a shot out
        no = df["exclude"].fillna("").astype(str).str.strip().str.lower().isin(NOT_EXCLUDED)
        df.loc[no, "exclude"] = None
    df.attrs.update(separator=info["separator"], decimal=info["decimal"],
                    raw_run_id={ln: r.get("run_id", "").strip() for ln, r in info["raw"].items()})
    return df, row_v


def load_theta_m(path):
    """Read and validate ``theta_m.csv``: columns W, theta_m_deg, line."""
    path = Path(path)
    records, row_v, _ = _read_table(path, "theta_m")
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
