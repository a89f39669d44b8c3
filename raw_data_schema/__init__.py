"""The raw-data formats of a campaign folder, as data files, plus the smallest loader.

Files shipped here (inside the installed package):

- ``campaign.schema.json``: JSON Schema (draft 2020-12) of ``campaign.toml``;
- ``runs.schema.json`` and ``theta_m.schema.json``: Frictionless Table Schemas of the CSVs;
- ``lab_csv.schema.json``: what a lab CSV waveform export may look like.

This module knows nothing of physics. It reports violations as :class:`Violation` records
(file, 1-based line, field, message); the caller decides what a violation means.
"""

from __future__ import annotations

import difflib
import json
import math
from dataclasses import dataclass
from functools import cache
from importlib import resources

import jsonschema

__all__ = ["Violation", "load_schema", "validate_document", "validate_table", "SCHEMA_NAMES"]

SCHEMA_NAMES = ("campaign", "runs", "theta_m", "lab_csv")


@dataclass(frozen=True)
class Violation:
    """One broken rule: where it is and what was expected."""

    path: str
    line: int | None
    field: str | None
    message: str

    def __str__(self) -> str:
        where = [self.path]
        if self.line is not None:
            where.append(f"line {self.line}")
        if self.field is not None:
            where.append(f"field '{self.field}'")
        return ", ".join(where) + ": " + self.message


@cache
def load_schema(name: str) -> dict:
    """Return the schema ``name`` (one of :data:`SCHEMA_NAMES`) as a dict."""
    if name not in SCHEMA_NAMES:
        raise KeyError(f"unknown schema {name!r}; expected one of {SCHEMA_NAMES}")
    text = resources.files(__package__).joinpath(f"{name}.schema.json").read_text("utf-8")
    return json.loads(text)


def validate_document(doc: dict, name: str, path: str) -> list[Violation]:
    """Validate a parsed document (e.g. a TOML file) against JSON Schema ``name``.

    An unknown key is reported as one violation per key, ``field`` the key's dotted path,
    with the nearest allowed key of its table ("did you mean") when there is a close one.
    """
    schema = load_schema(name)
    validator = jsonschema.Draft202012Validator(schema)
    out = []
    for err in sorted(validator.iter_errors(doc), key=lambda e: list(e.absolute_path)):
        key = ".".join(str(p) for p in err.absolute_path) or None
        msg = err.message
        if err.validator == "additionalProperties":
            allowed = sorted(err.schema.get("properties", {}))
            table = f"[{key}]" if key else "the top level"
            for extra in sorted(set(err.instance) - set(allowed)):
                near = difflib.get_close_matches(extra, allowed, n=1, cutoff=0.6)
                hint = (f"; did you mean '{near[0]}'?" if near
                        else f"; allowed keys: {', '.join(allowed)}")
                out.append(Violation(path, None, f"{key}.{extra}" if key else extra,
                                     f"unknown key '{extra}' in {table}{hint}"))
            continue
        if err.validator == "required":
            table = f"[{key}]" if key else "the top level"
            missing = [r for r in err.validator_value if r not in err.instance]
            msg = f"{table} needs the key(s) {', '.join(repr(m) for m in missing)}"
        out.append(Violation(path, None, key, msg))
    return out


def _is_missing(value, missing_values) -> bool:
    if value is None:
        return True
    if isinstance(value, float) and math.isnan(value):
        return True
    return isinstance(value, str) and value.strip() in missing_values


def _cast(value: str, ftype: str):
    if ftype in ("number", "integer") and "_" in str(value):
        raise ValueError("'_' in a number")  # Python reads 1_5 as 15: a typo, not a digit group
    if ftype == "number":
        v = float(str(value).strip())
        if not math.isfinite(v):
            raise ValueError("not a finite number")
        return v
    if ftype == "integer":
        return int(str(value).strip())
    return str(value).strip()


def validate_table(header: list[str], rows: list[list[str]], name: str, path: str,
                   first_data_line: int = 2):
    """Check a CSV table (as strings) against Table Schema ``name``.

    Parameters
    ----------
    header : list of str
        Column names as read.
    rows : list of list of str
        The data rows, as strings, in file order.
    name : str
        Schema name.
    path : str
        File name used in messages.
    first_data_line : int
        1-based line number of ``rows[0]`` in the file.

    Returns
    -------
    records : list of (line, dict)
        The rows that satisfy every rule, cast to their types; optional fields absent -> None.
    row_violations : list of Violation
        One per broken rule, naming the line and field. A row with a violation is not in
        ``records``. Rows that share a value of a ``unique`` field are all rejected.
    table_violations : list of Violation
        Problems with the table itself (missing required columns, unknown columns, no rows).
    """
    schema = load_schema(name)
    fields = {f["name"]: f for f in schema["fields"]}
    missing_values = set(schema.get("missingValues", [""]))
    table_v: list[Violation] = []
    clean_header = [h.strip() for h in header]
    required_cols = [n for n, f in fields.items() if f.get("constraints", {}).get("required")]
    absent = [c for c in required_cols if c not in clean_header]
    if absent:
        table_v.append(Violation(path, first_data_line - 1, None,
                                 f"missing required column(s) {absent}; header is {clean_header}, "
                                 f"expected columns {list(fields)}"))
    unknown = [c for c in clean_header if c not in fields]
    if unknown:
        import difflib

        # a misspelt column: the nearest allowed name (missing, or not in the header)
        free = [f for f in fields if f not in clean_header]
        lower = {f.lower(): f for f in free}
        hints = [f"'{c}' -> did you mean '{m[0]}'?" for c in unknown
                 if (m := [lower[c.lower()]] if c.lower() in lower else
                     difflib.get_close_matches(c, free, n=1, cutoff=0.6))]
        table_v.append(Violation(path, first_data_line - 1, None,
                                 f"unknown column(s) {unknown}"
                                 + (f" ({'; '.join(hints)})" if hints else "")
                                 + f"; allowed columns are {list(fields)}"))
    dup_cols = sorted({c for c in clean_header if clean_header.count(c) > 1})
    if dup_cols:
        table_v.append(Violation(path, first_data_line - 1, None, f"repeated column(s) {dup_cols}"))
    if not rows:
        table_v.append(Violation(path, None, None, "the table has no data rows"))
    if table_v:
        return [], [], table_v

    col_index = {c: i for i, c in enumerate(clean_header)}
    row_v: list[Violation] = []
    records = []
    for k, raw in enumerate(rows):
        line = first_data_line + k
        bad = False
        if len(raw) != len(clean_header):
            row_v.append(Violation(path, line, None,
                                   f"{len(raw)} values for {len(clean_header)} columns"))
            continue
        rec = {}
        for fname, f in fields.items():
            cons = f.get("constraints", {})
            value = raw[col_index[fname]] if fname in col_index else None
            if _is_missing(value, missing_values):
                if cons.get("required"):
                    row_v.append(Violation(path, line, fname, "a value is required"))
                    bad = True
                rec[fname] = None
                continue
            try:
                v = _cast(value, f.get("type", "string"))
            except ValueError:
                row_v.append(Violation(path, line, fname,
                                       f"expected a {f.get('type')}, found {value!r}"))
                bad = True
                continue
            problems = []
            if "enum" in cons and v not in cons["enum"]:
                problems.append(f"expected one of {cons['enum']}, found {v!r}")
            if "minimum" in cons and v < cons["minimum"]:
                problems.append(f"expected >= {cons['minimum']}, found {v!r}")
            if "maximum" in cons and v > cons["maximum"]:
                problems.append(f"expected <= {cons['maximum']}, found {v!r}")
            if "exclusiveMinimum" in cons and v <= cons["exclusiveMinimum"]:
                problems.append(f"expected > {cons['exclusiveMinimum']}, found {v!r}")
            if "exclusiveMaximum" in cons and v >= cons["exclusiveMaximum"]:
                problems.append(f"expected < {cons['exclusiveMaximum']}, found {v!r}")
            for p in problems:
                row_v.append(Violation(path, line, fname, p))
            bad = bad or bool(problems)
            rec[fname] = v
        if not bad:
            records.append((line, rec))

    for fname, f in fields.items():
        if not f.get("constraints", {}).get("unique") or fname not in col_index:
            continue
        lines_by_value: dict = {}
        for k, raw in enumerate(rows):
            if len(raw) == len(clean_header):
                val = raw[col_index[fname]].strip()
                if val:
                    lines_by_value.setdefault(val, []).append(first_data_line + k)
        dup_lines = {}
        for val, lines in lines_by_value.items():
            if len(lines) > 1:
                for ln in lines:
                    dup_lines[ln] = (val, lines)
        if dup_lines:
            for ln, (val, lines) in sorted(dup_lines.items()):
                row_v.append(Violation(path, ln, fname,
                                       f"duplicated value {val!r} (lines {lines}); expected unique"))
            records = [(ln, r) for ln, r in records if ln not in dup_lines]
    return records, row_v, []
