"""Reader for lab CSV waveform exports (oscilloscopes, DAQ software, our own files).

What is accepted is described in ``raw_data_schema/lab_csv.schema.json``: metadata lines above
a header row that names a time and an acceleration column; ``,`` ``;`` or tab separators;
decimal comma; UTF-8 with or without BOM; units in the header (``time [s]``, ``t_ms``,
``Time (us)``, ``accel [m/s^2]``, ``acc_g``, ``(mV)``) or in a separate units row (PicoScope);
time in s, ms or us with any origin (a pre-trigger export starts at negative time).

The form labkit writes itself is ``time_s,accel_mps2`` (:func:`write_lab_csv`).
"""

from __future__ import annotations

import io
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from obspy import Trace, UTCDateTime
from obspy.core.util import AttribDict

from ..atomic import atomic_write_text
from ..constants import ACCEL_UNITS_TO_MPS2, TIME_UNITS_TO_S, VOLTAGE_UNITS_TO_V
from ..errors import InputError
from ..provenance import record

__all__ = ["read_lab_csv", "write_lab_csv", "sniff_lab_csv", "CsvLayout"]

#: Relative deviation of a time step from the median step beyond which time is non-uniform.
UNIFORM_TIME_RTOL = 1e-2
#: Lines searched for the header row.
MAX_HEADER_LINES = 200
#: Bytes read to find the header and the layout.
HEAD_BYTES = 16 * 1024

_TIME_NAME = re.compile(r"^(time|t)(\b|_|\s|\[|\(|$)", re.IGNORECASE)
_ACCEL_NAME = re.compile(
    r"^(acc|accel|acceleration|alpha|a|ch\s*\d|channel|signal|voltage|amplitude|sensor)"
    r"(\b|_|\s|\[|\(|$)",
    re.IGNORECASE,
)
_UNIT_BRACKET = re.compile(r"[\[(]\s*([^\])]+?)\s*[\])]")


def _split(line: str, sep: str) -> list[str]:
    return [f.strip().strip('"').strip("'").strip() for f in line.split(sep)]


def _unit_from_name(name: str, kind: str) -> str | None:
    """Unit written in a column name: ``time [s]``, ``Time (us)``, ``t_ms``, ``acc_g``."""
    m = _UNIT_BRACKET.search(name)
    if m:
        return m.group(1).strip()
    base = name.strip()
    if "_" in base:
        suffix = base.rsplit("_", 1)[1]
        table = TIME_UNITS_TO_S if kind == "time" else {**ACCEL_UNITS_TO_MPS2,
                                                         **VOLTAGE_UNITS_TO_V}
        if suffix.lower() in {k.lower() for k in table}:
            return suffix
    return None


def _time_factor(unit: str, path) -> float:
    u = unit.strip()
    for name, f in TIME_UNITS_TO_S.items():
        if u == name or u.lower() == name.lower():
            return f
    raise InputError(path, f"unknown time unit {unit!r}; expected one of s, ms, us",
                     field="time")


def _accel_factor(unit: str, sensitivity_mV_per_mps2: float | None, path) -> float:
    """Factor from file samples to m/s2."""
    u = unit.strip()
    for name, f in ACCEL_UNITS_TO_MPS2.items():
        if u.lower() == name.lower():
            return f
    volts = VOLTAGE_UNITS_TO_V.get(u.lower())
    if volts is not None:
        if not sensitivity_mV_per_mps2:
            raise InputError(path, f"samples are in {unit} but no sensitivity is given; set "
                             "accelerometer.sensitivity_mV_per_mps2 in campaign.toml "
                             "(or --sensitivity-mv-per-mps2)", field="accel")
        # volts -> mV, then mV / (mV per m/s2)
        return volts * 1e3 / sensitivity_mV_per_mps2
    raise InputError(path, f"unknown acceleration unit {unit!r}; expected m/s^2, g, V or mV",
                     field="accel")


@dataclass(frozen=True)
class CsvLayout:
    """Where the data of a lab CSV are and how they are written."""

    header_line: int  # 1-based
    data_line: int  # 1-based line of the first data row
    sep: str
    decimal: str
    time_col: int
    accel_col: int
    time_name: str
    accel_name: str
    time_unit: str | None
    accel_unit: str | None
    encoding: str


def _decode(raw: bytes) -> tuple[str, str]:
    enc = "utf-8-sig" if raw.startswith(b"\xef\xbb\xbf") else "utf-8"
    try:
        return raw.decode(enc, errors="strict"), enc
    except UnicodeDecodeError as exc:
        if exc.start >= len(raw) - 3:  # a multi-byte character cut by the partial read
            return raw[:exc.start].decode(enc), enc
        return raw.decode("latin-1"), "latin-1"


def _looks_numeric(s: str) -> bool:
    try:
        float(s.replace(",", "."))
        return True
    except ValueError:
        return False


def _bare_name(name: str) -> str:
    """A column name without its unit: ``acc_z [m/s^2]`` -> ``acc_z``."""
    return _UNIT_BRACKET.sub("", name).strip().lower()


def _accel_column(path, fields: list[str], t_idx: int, channel: str | None,
                  line: int) -> int | None:
    """The acceleration column of a header: the one named ``channel`` (with or without its
    unit), else the only column named like an acceleration; several such columns (``acc_x``,
    ``acc_y``, ``acc_z``; ``Channel A``, ``Channel B``) are an error that names them."""
    if channel is not None:
        want = channel.strip().lower()
        hits = [j for j, f in enumerate(fields) if j != t_idx
                and (f.strip().lower() == want or _bare_name(f) == _bare_name(want))]
        if len(hits) == 1:
            return hits[0]
        others = [f for j, f in enumerate(fields) if j != t_idx]
        raise InputError(path, f"{'no' if not hits else 'more than one'} column named "
                         f"{channel!r} (accelerometer.channel); the header's columns besides "
                         f"time are {others}", row=line, field=channel)
    cands = [j for j, f in enumerate(fields) if j != t_idx and _ACCEL_NAME.match(f)]
    if len(cands) > 1:
        names = [fields[j] for j in cands]
        raise InputError(path, f"{len(cands)} columns could be the acceleration: {names}; "
                         "name the one to read (the vertical axis, the container's "
                         "accelerometer) with accelerometer.channel in campaign.toml (e.g. "
                         f"channel = {_UNIT_BRACKET.sub('', names[-1]).strip()!r}; "
                         "--channel for labkit pick)",
                         row=line)
    return cands[0] if cands else None


def sniff_lab_csv(path, head: bytes | None = None, channel: str | None = None) -> CsvLayout:
    """Find the header row, separator, decimal mark, columns and units of a lab CSV.

    ``channel``: the name of the acceleration column to read, where a file has several."""
    path = Path(path)
    if head is None:
        with open(path, "rb") as fh:
            head = fh.read(HEAD_BYTES)
    if not head.strip():
        raise InputError(path, "empty file; expected a header row and data rows")
    text, encoding = _decode(head)
    lines = text.splitlines()
    if len(head) == HEAD_BYTES and lines:
        lines = lines[:-1]  # the last one may be cut by the read
    for i, line in enumerate(lines[:MAX_HEADER_LINES]):
        seps = ["\t", ";", ","]
        for sep in seps:
            if sep not in line:
                continue
            fields = _split(line, sep)
            t_idx = next((j for j, f in enumerate(fields) if _TIME_NAME.match(f)), None)
            if t_idx is None or not any(j != t_idx and _ACCEL_NAME.match(f)
                                        for j, f in enumerate(fields)):
                continue
            a_idx = _accel_column(path, fields, t_idx, channel, i + 1)
            t_unit = _unit_from_name(fields[t_idx], "time")
            a_unit = _unit_from_name(fields[a_idx], "accel")
            data_i = i + 1
            # a separate units row (PicoScope): non-numeric values right under the header
            if data_i < len(lines):
                nxt = _split(lines[data_i], sep)
                if (len(nxt) > max(t_idx, a_idx) and not _looks_numeric(nxt[t_idx])
                        and nxt[t_idx] != ""):
                    t_unit = t_unit or nxt[t_idx].strip("()[] ")
                    a_unit = a_unit or nxt[a_idx].strip("()[] ")
                    data_i += 1
            # blank lines between the header (or units row) and the data (PicoScope writes
            # one); a blank line inside the data is still an error with its line
            while data_i < len(lines) and not lines[data_i].strip(" \t,;\r"):
                data_i += 1
            decimal = "."
            if sep != ",":
                for row in lines[data_i:data_i + 50]:
                    vals = _split(row, sep)
                    if len(vals) > max(t_idx, a_idx) and any(
                            "," in vals[j] and "." not in vals[j] for j in (t_idx, a_idx)):
                        decimal = ","
                        break
            return CsvLayout(header_line=i + 1, data_line=data_i + 1, sep=sep, decimal=decimal,
                             time_col=t_idx, accel_col=a_idx, time_name=fields[t_idx],
                             accel_name=fields[a_idx], time_unit=t_unit or None,
                             accel_unit=a_unit or None, encoding=encoding)
    first = lines[0][:80] if lines else ""
    raise InputError(path, "no header row naming a time column and an acceleration column "
                     f"in the first {MAX_HEADER_LINES} lines (first line: {first!r}); expected "
                     "e.g. 'time_s,accel_mps2' or 'Time (ms);Channel A (mV)'", row=1)


def _first_bad_line(path, layout: CsvLayout, col: int) -> tuple[int, str] | None:
    """Locate the first value of column ``col`` that is not a number (slow path)."""
    df = pd.read_csv(path, sep=layout.sep, header=None, skiprows=layout.data_line - 1,
                     usecols=[col], dtype=str, encoding=layout.encoding, engine="python",
                     skip_blank_lines=False, keep_default_na=False)
    values = df.iloc[:, 0].astype(str)
    if layout.decimal == ",":
        values = values.str.replace(",", ".", regex=False)
    num = pd.to_numeric(values, errors="coerce")
    nan_words = {"nan", "-nan", "+nan", "inf", "-inf", "+inf", "infinity", "-infinity"}
    bad = num.isna() & ~values.str.strip().str.lower().isin(nan_words)
    if bad.any():
        k = int(np.argmax(bad.to_numpy()))
        return layout.data_line + k, str(df.iloc[k, 0])
    return None


def _time_too_coarse(t_raw: np.ndarray) -> bool:
    """Whether float64 resolves the time column's steps poorly: stamps so large (Unix-epoch
    seconds, ~1.7e9) that their spacing is over 1e-4 of a step, so that the uniformity test
    would see rounding as jitter."""
    step = abs(t_raw[-1] - t_raw[0]) / max(len(t_raw) - 1, 1)
    return bool(step > 0 and np.spacing(max(abs(t_raw[0]), abs(t_raw[-1]))) > 1e-4 * step)


def _exact_time_offsets(path, layout: CsvLayout, n: int) -> np.ndarray:
    """Each time stamp minus the first, computed on the text (decimal arithmetic), in the
    file's time unit: exact where the stamps themselves exceed float64's resolution."""
    from decimal import Decimal, InvalidOperation

    df = pd.read_csv(path, sep=layout.sep, header=None, skiprows=layout.data_line - 1,
                     usecols=[layout.time_col], dtype=str, encoding=layout.encoding,
                     engine="c", skip_blank_lines=False, keep_default_na=False, nrows=n)
    text = df.iloc[:, 0].astype(str).str.strip()
    if layout.decimal == ",":
        text = text.str.replace(",", ".", regex=False)
    try:
        vals = [Decimal(v) for v in text]
    except InvalidOperation:  # (cannot be: the column parsed as numbers)
        raise InputError(path, "cannot read the time column as decimals",
                         field=layout.time_name) from None
    v0 = vals[0]
    return np.array([float(v - v0) for v in vals], dtype=np.float64)


def read_lab_csv(path, *, accel_unit: str | None = None, time_unit: str | None = None,
                 sensitivity_mV_per_mps2: float | None = None,
                 channel: str | None = None) -> Trace:
    """Read a lab CSV export into an ObsPy Trace in m/s2.

    Parameters
    ----------
    path : str or Path
        The file.
    accel_unit : str, optional
        Unit of the acceleration samples when the file does not say (``m/s^2``, ``g``, ``V``,
        ``mV``). A unit written in the file wins.
    time_unit : str, optional
        Unit of the time column when the file does not say (``s``, ``ms``, ``us``).
    sensitivity_mV_per_mps2 : float, optional
        Sensor sensitivity [mV/(m/s2)], needed when samples are voltages.
    channel : str, optional
        Name of the acceleration column to read (with or without its unit: ``acc_z``,
        ``Channel B``). Required where the header names several acceleration-like columns;
        when given, a file without that column is an error.

    Returns
    -------
    obspy.Trace
        ``data`` in m/s2 (float64); ``stats.starttime`` is the file's first time value as seconds
        from the epoch (negative for a pre-trigger export), ``stats.labkit.time_origin_s`` holds
        that value and ``stats.labkit.first_data_line`` the 1-based line of sample 0.

    Raises
    ------
    InputError
        Naming the file, line and field: no header, unknown unit, text in a numeric column,
        non-monotonic or non-uniform time, no data, a truncated last row.
    """
    path = Path(path)
    with open(path, "rb") as fh:
        head = fh.read(HEAD_BYTES)
    layout = sniff_lab_csv(path, head, channel=channel)
    t_unit = layout.time_unit or time_unit
    a_unit = layout.accel_unit or accel_unit
    if t_unit is None:
        raise InputError(path, f"the time column {layout.time_name!r} has no unit; write it in "
                         "the header (e.g. 'time [s]', 't_ms') or set accelerometer.time_unit",
                         row=layout.header_line, field=layout.time_name)
    if a_unit is None:
        raise InputError(path, f"the acceleration column {layout.accel_name!r} has no unit; "
                         "write it in the header (e.g. 'accel [m/s^2]', 'acc_g', '(mV)') or set "
                         "accelerometer.unit", row=layout.header_line, field=layout.accel_name)
    tf = _time_factor(t_unit, path)
    af = _accel_factor(a_unit, sensitivity_mV_per_mps2, path)
    cols = sorted((layout.time_col, layout.accel_col))
    # the header row itself is parsed by pandas (its fastest path); metadata lines above it and
    # a units row under it are skipped by index
    skip = list(range(layout.header_line - 1))
    if layout.data_line > layout.header_line + 1:
        skip += list(range(layout.header_line, layout.data_line - 1))
    try:
        df = pd.read_csv(path, sep=layout.sep, decimal=layout.decimal, header=0,
                         skiprows=skip or None, usecols=cols, engine="c",
                         encoding=layout.encoding, skip_blank_lines=False)
        if len(df) == 0:
            raise pd.errors.EmptyDataError
        if not all(dt.kind in "fi" for dt in df.dtypes):
            raise ValueError("non-numeric values")
        arr = df.to_numpy(dtype=np.float64)
    except pd.errors.EmptyDataError:
        raise InputError(path, "no data rows under the header", row=layout.header_line) from None
    except (ValueError, pd.errors.ParserError) as exc:
        for col, name in ((layout.time_col, layout.time_name),
                          (layout.accel_col, layout.accel_name)):
            try:
                bad = _first_bad_line(path, layout, col)
            except Exception:  # noqa: BLE001 - fall through to the generic message
                bad = None
            if bad is not None:
                raise InputError(path, f"expected a number, found {bad[1]!r}", row=bad[0],
                                 field=name) from None
        raise InputError(path, f"cannot parse the data rows: {exc}",
                         row=layout.data_line) from None
    t_raw = arr[:, cols.index(layout.time_col)]
    a_raw = arr[:, cols.index(layout.accel_col)]
    # trailing blank lines
    n = len(t_raw)
    while n > 0 and np.isnan(t_raw[n - 1]) and np.isnan(a_raw[n - 1]):
        n -= 1
    t_raw, a_raw = t_raw[:n], a_raw[:n]
    if n == 0:
        raise InputError(path, "no data rows under the header", row=layout.header_line)
    if n < 3:
        raise InputError(path, f"only {n} data rows; expected a waveform",
                         row=layout.data_line)
    bad_t = ~np.isfinite(t_raw)
    if bad_t.any():
        k = int(np.argmax(bad_t))
        if np.isnan(t_raw[k]) and np.isnan(a_raw[k]):  # (skip_blank_lines=False: kept as NaN)
            raise InputError(path, "a blank line among the data rows (delete it, or end the "
                             "data there)", row=layout.data_line + k)
        raise InputError(path, "time is missing or not finite", row=layout.data_line + k,
                         field=layout.time_name)
    if np.isnan(a_raw[-1]):
        raise InputError(path, "the last row has no acceleration value (truncated file?)",
                         row=layout.data_line + n - 1, field=layout.accel_name)
    t = t_raw * tf
    t_off = None
    if _time_too_coarse(t_raw):  # Unix-epoch stamps: float64 keeps only ~0.2 us of them
        t_off = _exact_time_offsets(path, layout, n)
    dt = np.diff(t) if t_off is None else np.diff(t_off * tf)
    nonpos = dt <= 0
    if nonpos.any():
        k = int(np.argmax(nonpos))
        raise InputError(path, f"time is not increasing: {float(t_raw[k + 1])!r} after "
                         f"{float(t_raw[k])!r}",
                         row=layout.data_line + k + 1, field=layout.time_name)
    span = (t[-1] - t[0]) if t_off is None else float(t_off[-1] * tf)
    step = span / (n - 1)  # fast check against the mean step...
    dev = np.abs(dt - step) > UNIFORM_TIME_RTOL * step
    if dev.any():  # ...and the culprit found against the median step
        step = float(np.median(dt))
        dev = np.abs(dt - step) > UNIFORM_TIME_RTOL * step
        k = int(np.argmax(dev))
        raise InputError(path, f"time is not uniformly sampled: step {dt[k]:.6g} s against the "
                         f"median step {step:.6g} s", row=layout.data_line + k + 1,
                         field=layout.time_name)
    fs = (n - 1) / span
    tr = Trace(data=np.ascontiguousarray(a_raw * af if af != 1.0 else a_raw, dtype=np.float64))
    tr.stats.sampling_rate = fs
    tr.stats.starttime = UTCDateTime(float(t[0]))
    tr.stats.labkit = AttribDict({
        "source": str(path), "format": "LABCSV", "time_origin_s": float(t[0]),
        "first_data_line": layout.data_line, "accel_name": layout.accel_name,
        "time_name": layout.time_name,
    })
    record(tr,
        f"labkit.io.labcsv.read_lab_csv(path={path.name!r}, sep={layout.sep!r}, "
        f"decimal={layout.decimal!r}, time_unit={t_unit!r}, accel_unit={a_unit!r}, "
        f"factor_to_mps2={af:.9g})")
    return tr


def write_lab_csv(path, time_s: np.ndarray, accel_mps2: np.ndarray) -> Path:
    """Write the canonical ``time_s,accel_mps2`` form, atomically."""
    path = Path(path)
    buf = io.StringIO()
    buf.write("time_s,accel_mps2\n")
    np.savetxt(buf, np.column_stack([time_s, accel_mps2]), fmt=["%.9g", "%.9g"], delimiter=",")
    atomic_write_text(path, buf.getvalue())
    return path
