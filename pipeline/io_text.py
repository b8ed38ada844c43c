"""Generic delimited-text reader (CSV/TSV with a header line), configured by a dict.

Scope: one curve per file.  The configuration (a dict, or a few lines of YAML
parsed by :func:`load_text_config`) says which columns hold what::

    height_column: "Z (nm)"       # header name or 0-based column number
    height_unit: nm               # m, mm, um, nm, pm
    height_sign: 1                # -1 if the file's height grows toward the sample
    signal_column: "Defl (V)"     # deflection or force
    signal_unit: V                # V, mV, uV -> deflection_V; m..pm -> deflection_m; N..pN -> force_N
    segment_column: null          # e.g. "segment"; null: split at the turning point
    time_column: null             # optional, with time_unit: s, ms, us
    spring_constant_N_per_m: 0.05 # optional (needed for V/m signals, by calibrate)
    sensitivity_m_per_V: 5.0e-8   # optional (needed for V signals)
    pore_radius_m: null           # optional
    tip_radius_m: null            # optional
    delimiter: null               # null: sniff among , ; TAB and whitespace
    comment: "#"                  # lines starting with it are skipped
    skip_rows: 0                  # lines before the header line

Values of the segment column may be numbers or strings; they are numbered in
order of first appearance (approach first).  Bad configuration raises
:class:`TextFormatError` (a ConfigError); unreadable data :class:`ReadError`.
"""

from __future__ import annotations

import csv
import io
from operator import itemgetter
from dataclasses import asdict, dataclass, fields
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from .curve import Curve, CurveMetadata
from .errors import ReadError, TextFormatError

__all__ = ["LENGTH_UNITS", "VOLTAGE_UNITS", "FORCE_UNITS", "TIME_UNITS", "TextFormat", "load_text_config",
           "read_text"]

LENGTH_UNITS = {"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "nm": 1e-9, "pm": 1e-12}
VOLTAGE_UNITS = {"V": 1.0, "mV": 1e-3, "uV": 1e-6, "µV": 1e-6}
FORCE_UNITS = {"N": 1.0, "mN": 1e-3, "uN": 1e-6, "µN": 1e-6, "nN": 1e-9, "pN": 1e-12}
TIME_UNITS = {"s": 1.0, "ms": 1e-3, "us": 1e-6, "µs": 1e-6}


@dataclass(frozen=True)
class TextFormat:
    """Validated configuration of :func:`read_text` (see the module docstring)."""

    height_column: str | int
    signal_column: str | int
    height_unit: str = "m"
    signal_unit: str = "V"
    height_sign: int = 1
    segment_column: str | int | None = None
    time_column: str | int | None = None
    time_unit: str = "s"
    spring_constant_N_per_m: float | None = None
    sensitivity_m_per_V: float | None = None
    pore_radius_m: float | None = None
    tip_radius_m: float | None = None
    delimiter: str | None = None
    comment: str = "#"
    skip_rows: int = 0

    def __post_init__(self):
        if self.height_unit not in LENGTH_UNITS:
            raise TextFormatError(f"height_unit {self.height_unit!r} not in {sorted(LENGTH_UNITS)}")
        if self.signal_unit not in {**LENGTH_UNITS, **VOLTAGE_UNITS, **FORCE_UNITS}:
            raise TextFormatError(f"signal_unit {self.signal_unit!r} is not a voltage, length or force unit")
        if self.time_unit not in TIME_UNITS:
            raise TextFormatError(f"time_unit {self.time_unit!r} not in {sorted(TIME_UNITS)}")
        if self.height_sign not in (1, -1):
            raise TextFormatError(f"height_sign must be 1 or -1, got {self.height_sign!r}")
        for name in ("spring_constant_N_per_m", "sensitivity_m_per_V", "pore_radius_m", "tip_radius_m"):
            v = getattr(self, name)
            if v is not None:
                try:
                    ok = float(v) > 0 and np.isfinite(float(v))
                except (TypeError, ValueError):
                    ok = False
                if not ok:
                    raise TextFormatError(f"{name} must be a positive number, got {v!r}")
        if not isinstance(self.skip_rows, int) or self.skip_rows < 0:
            raise TextFormatError(f"skip_rows must be an integer >= 0, got {self.skip_rows!r}")

    @property
    def signal_column_name(self) -> str:
        """Raw column the signal goes to: deflection_V, deflection_m or force_N."""
        if self.signal_unit in VOLTAGE_UNITS:
            return "deflection_V"
        if self.signal_unit in LENGTH_UNITS:
            return "deflection_m"
        return "force_N"

    @property
    def signal_scale(self) -> float:
        return {**LENGTH_UNITS, **VOLTAGE_UNITS, **FORCE_UNITS}[self.signal_unit]

    def to_dict(self) -> dict:
        return asdict(self)


def load_text_config(source: Mapping[str, Any] | str | Path) -> TextFormat:
    """Build a :class:`TextFormat` from a dict, a YAML string or a YAML file path."""
    if isinstance(source, TextFormat):
        return source
    if isinstance(source, Path) or (isinstance(source, str) and "\n" not in source and source.endswith((".yaml", ".yml"))):
        try:
            source = Path(source).read_text(encoding="utf-8")
        except OSError as exc:
            raise TextFormatError(f"cannot read reader configuration {source}: {exc}") from None
    if isinstance(source, str):
        import yaml

        try:
            source = yaml.safe_load(source)
        except yaml.YAMLError as exc:
            raise TextFormatError(f"invalid YAML in reader configuration: {exc}") from None
    if not isinstance(source, Mapping):
        raise TextFormatError(f"reader configuration must be a mapping, got {type(source).__name__}")
    known = {f.name for f in fields(TextFormat)}
    unknown = sorted(set(source) - known)
    if unknown:
        raise TextFormatError(f"unknown reader configuration key(s) {unknown}; known: {sorted(known)}")
    for req in ("height_column", "signal_column"):
        if source.get(req) is None:
            raise TextFormatError(f"reader configuration needs {req!r}")
    try:
        return TextFormat(**dict(source))
    except TypeError as exc:
        raise TextFormatError(str(exc)) from None


def _split_rows(text: str, cfg: TextFormat, path) -> tuple[list[str], list[list[str]]]:
    lines = [ln for ln in text.splitlines()[cfg.skip_rows:]
             if ln.strip() and not (cfg.comment and ln.lstrip().startswith(cfg.comment))]
    if len(lines) < 2:
        raise ReadError(path, "no header line and data rows")
    delim = cfg.delimiter
    if delim is None:
        head = lines[0]
        delim = next((d for d in ("\t", ",", ";") if d in head), None)
    if delim is None:
        rows = [ln.split() for ln in lines]
        return [h.strip() for h in rows[0]], rows[1:]  # split() leaves no surrounding whitespace
    body = "\n".join(lines)
    if '"' in body or "\x00" in body:  # quoted fields (or a NUL, which csv rejects): the csv module
        rows = list(csv.reader(io.StringIO(body), delimiter=delim))
    else:  # no quote character: csv's split is the plain split at the delimiter
        rows = [ln.split(delim) for ln in lines]
    header = [h.strip() for h in rows[0]]
    spaces = _ASCII_SPACE.replace(delim, "")
    if body.isascii() and not any(ch in body for ch in spaces):  # no cell has whitespace to strip
        return header, rows[1:]
    return header, [[c.strip() for c in r] for r in rows[1:]]


#: the ASCII characters str.strip() removes (line breaks never reach a row: the lines are split first)
_ASCII_SPACE = " \t\x0b\x0c\r\x1c\x1d\x1e\x1f"


def _col(header: list[str], key, what: str, path) -> int:
    if isinstance(key, int) and not isinstance(key, bool):
        if not 0 <= key < len(header):
            raise TextFormatError(f"{path}: {what} = {key} is out of range (file has {len(header)} columns)")
        return key
    if key not in header:
        raise TextFormatError(f"{path}: {what} {key!r} not in the header {header}")
    return header.index(key)


def _floats(rows, j, name, path) -> np.ndarray:
    try:  # float() of cell j of every row (the same conversion, looped in C)
        return np.fromiter(map(float, map(itemgetter(j), rows)), dtype=float, count=len(rows))
    except (ValueError, IndexError) as exc:
        raise ReadError(path, f"column {name!r}: {exc}") from None


def read_text(path, config: Mapping[str, Any] | str | TextFormat) -> Curve:
    """Read one curve from a delimited text file described by ``config``."""
    cfg = load_text_config(config)
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8", errors="strict")
    except (OSError, UnicodeDecodeError) as exc:
        raise ReadError(path, str(exc)) from None
    header, rows = _split_rows(text, cfg, path)
    jh = _col(header, cfg.height_column, "height_column", path)
    js = _col(header, cfg.signal_column, "signal_column", path)
    raw = {
        "height_m": cfg.height_sign * LENGTH_UNITS[cfg.height_unit] * _floats(rows, jh, header[jh], path),
        cfg.signal_column_name: cfg.signal_scale * _floats(rows, js, header[js], path),
    }
    if cfg.segment_column is not None:
        jg = _col(header, cfg.segment_column, "segment_column", path)
        try:
            labels = list(map(itemgetter(jg), rows))
        except IndexError:
            raise ReadError(path, "a row is shorter than the header") from None
        # numbered in order of first appearance
        number = {v: i for i, v in enumerate(dict.fromkeys(labels))}
        raw["segment_file"] = np.fromiter(map(number.__getitem__, labels), dtype=np.int64, count=len(labels))
    if cfg.time_column is not None:
        jt = _col(header, cfg.time_column, "time_column", path)
        raw["time_s"] = TIME_UNITS[cfg.time_unit] * _floats(rows, jt, header[jt], path)
    for name, arr in raw.items():
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise ReadError(path, f"column {name} has non-finite values")
    prov = {k: ("file-config" if getattr(cfg, k) is not None else "unknown")
            for k in ("spring_constant_N_per_m", "sensitivity_m_per_V")}
    meta = CurveMetadata(
        source_path=str(path),
        curve_index=0,
        spring_constant_N_per_m=cfg.spring_constant_N_per_m,
        sensitivity_m_per_V=cfg.sensitivity_m_per_V,
        pore_radius_m=cfg.pore_radius_m,
        tip_radius_m=cfg.tip_radius_m,
        format="delimited text",
        height_channel=str(header[jh]),
        provenance=prov,
        instrument={"signal column": header[js], "signal unit": cfg.signal_unit},
    )
    return Curve(raw=raw, metadata=meta)
