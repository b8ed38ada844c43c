"""Configuration of ``nanodrum analyze``: schema, validation, defaults, resolved config.

A configuration is a YAML mapping; every path in it is relative to the folder
of the configuration file.  Validation happens before any work starts and
raises :class:`nanodrum.errors.ConfigError` with a one-line message that names
the key (``inputs[1].pore_radius_m: ...``); an unknown key suggests the nearest
valid one (difflib).

Schema (``*`` = required; quantities are SI numbers or strings with a unit,
e.g. ``90e-9``, ``"90 nm"``, ``"1e-19 J"``, ``"1.1 mN/m"``)::

    inputs:*                      # list of groups of curves
      - name:* pore90             # unique group name
        files:* [curves/*.csv]    # file, folder or glob (or a list of them)
        pore_radius_m:* 90 nm     # > 0
        tip_radius_m:* 20 nm      # > 0
        pore_radius_rel_uncertainty: 0.05   # relative 1-sigma, for the systematic MC
        tip_radius_rel_uncertainty: 0.1
        calibration:              # overrides of the file's calibration
          spring_constant_N_per_m: null
          sensitivity_m_per_V: null
          spring_constant_rel_uncertainty: 0.1
        reader: {}                # generic text reader options (merged over the top-level reader)
    reader: {}                    # generic text reader options (pipeline.io_text), for .csv/.tsv/.txt/.dat
    preprocessing:
      contact_method: piecewise   # threshold | piecewise | gradient
      k_sigma: 5.0
      min_points: 10
      correct_drag: false
      event_window_points: 5
      dwell_tolerance_m: 0
      max_indentation_m: null     # fit window end (null: 90 % of the theory's domain)
      pre_contact_m: null         # fit window before the contact (null: automatic)
    fits:*                        # list of fits
      - name: sigma               # default: the strategy
        strategy:* tension        # tension | kappa | both | slope | multi_pore | adhesive_tip
        groups: [pore90]          # default: all groups
        model: auto               # auto | linear | nonlinear
        nonlinear_method: table   # table | mesh | branch | collocation | fast (the exact theory used by "nonlinear"/"auto")
        bending_rigidity_J: 1e-19 J   # fixed κ (required by "tension"; adhesive_tip: omit for κ free,
                                      #   allowed with >= 2 different pore or tip radii in its groups)
        tension_N_per_m: null     # fixed σ (required by "kappa")
        start_tension_N_per_m: null    # adhesive_tip: start value of σ (null: coarse start search)
        start_adhesion_J_per_m2: null  # adhesive_tip: start value of w, e.g. '0.3 mJ/m^2' (null: search)
        start_bending_rigidity_J: null # adhesive_tip with κ free: start value of κ (null: 20 k_BT)
        adhesive_fit: joint       # adhesive_tip: joint (one fit of all curves sharing σ, w, κ; each curve its
                                  #   own contact height and force offset) | per_curve (one fit per curve,
                                  #   combined by an inverse-variance weighted mean)
        adhesion: auto            # adhesive_tip: auto (w fitted when the pooled pull-off statistic exceeds 5;
                                  #   else both theories fitted, w kept when chi2(w=0) - chi2(w free) > 9)
                                  #   | fit | none (w = 0)
        fit_force_offset: null    # a constant force offset per curve (null: true for adhesive_tip, else false)
        intervals: auto           # profile-likelihood intervals: auto | always | never
        systematic_draws: 0       # Monte-Carlo draws over the calibration uncertainties (0: off)
        seed: 0
    output:
      folder: report              # the report folder (refused if it exists, unless --force)
      curve_figures: 24           # at most this many per-curve figures
      dpi: 90
    run:
      workers: auto               # auto (all cores) or a number
      progress: auto              # auto (when stderr is a terminal) | true | false
"""

from __future__ import annotations

import copy
from decimal import Decimal
import difflib
import glob as _glob
import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from nanodrum.errors import ConfigError

__all__ = ["ConfigError", "load_config", "validate_config", "ResolvedConfig", "resolved_to_yaml", "parse_quantity",
           "STRATEGIES", "MODELS"]

STRATEGIES = ("tension", "kappa", "both", "slope", "multi_pore", "adhesive_tip")
MODELS = ("auto", "linear", "nonlinear")
NONLINEAR_METHODS = ("table", "collocation", "fast", "branch", "mesh")
CONTACT_METHODS = ("threshold", "piecewise", "gradient")

# --- quantities with units ---------------------------------------------------------------------------------

_UNITS = {
    "length": ({"m": 1.0, "mm": 1e-3, "um": 1e-6, "µm": 1e-6, "nm": 1e-9, "pm": 1e-12, "A": 1e-10, "Å": 1e-10},
               "a length in m (a number, or a string like '90 nm')"),
    "energy": ({"J": 1.0, "aJ": 1e-18, "zJ": 1e-21, "pN nm": 1e-21, "pN*nm": 1e-21, "pNnm": 1e-21},
               "an energy in J (a number, or a string like '1e-19 J' or '100 zJ')"),
    "tension": ({"N/m": 1.0, "mN/m": 1e-3, "uN/m": 1e-6, "µN/m": 1e-6, "J/m^2": 1.0, "J/m2": 1.0,
                 "mJ/m^2": 1e-3, "mJ/m2": 1e-3, "pN/nm": 1e-3},
                "a tension in N/m (a number, or a string like '1.1 mN/m')"),
    "stiffness": ({"N/m": 1.0, "mN/m": 1e-3, "pN/nm": 1e-3},
                  "a spring constant in N/m (a number, or a string like '10 mN/m')"),
    "sensitivity": ({"m/V": 1.0, "nm/V": 1e-9, "um/V": 1e-6, "µm/V": 1e-6},
                    "a sensitivity in m/V (a number, or a string like '50 nm/V')"),
}
_NUM = re.compile(r"^\s*([-+]?(?:\d+\.?\d*|\.\d+)(?:[eE][-+]?\d+)?)\s*(.*?)\s*$")


def parse_quantity(key: str, value, kind: str) -> float:
    """SI float of ``value`` (number or 'number unit') of the dimension ``kind``; ConfigError names ``key``."""
    units, form = _UNITS[kind]
    if isinstance(value, bool) or value is None:
        raise ConfigError(f"{key}: expected {form}, got {value!r}")
    if isinstance(value, (int, float)):
        x = float(value)
    elif isinstance(value, str):
        m = _NUM.match(value)
        if not m:
            raise ConfigError(f"{key}: expected {form}, got {value!r}")
        unit = m.group(2)
        if unit == "":
            factor = 1.0
        elif unit in units:
            factor = units[unit]
        else:
            raise ConfigError(f"{key}: unit {unit!r} is not {form.split(' (')[0]}; known units: "
                              f"{', '.join(units)} (got {value!r})")
        x = float(Decimal(m.group(1)) * Decimal(repr(factor)))  # exact decimal: '60 nm' -> 6e-08
    else:
        raise ConfigError(f"{key}: expected {form}, got {value!r} ({type(value).__name__})")
    if not math.isfinite(x):
        raise ConfigError(f"{key}: expected a finite value, got {value!r}")
    return x


# --- schema -----------------------------------------------------------------------------------------------

# field spec: (kind, default, required); kind: a quantity kind, "pos_float", "nonneg_float", "int", "bool",
# "str", ("choice", (...)), "files", "mapping", "str_list"
_REQ = object()

_GROUP = {
    "name": ("str", _REQ),
    "files": ("files", _REQ),
    "pore_radius_m": ("length+", _REQ),
    "tip_radius_m": ("length+", _REQ),
    "pore_radius_rel_uncertainty": ("nonneg_float", 0.05),
    "tip_radius_rel_uncertainty": ("nonneg_float", 0.1),
    "calibration": ("calibration", {}),
    "reader": ("reader", None),
}
_CALIBRATION = {
    "spring_constant_N_per_m": ("stiffness+?", None),
    "sensitivity_m_per_V": ("sensitivity+?", None),
    "spring_constant_rel_uncertainty": ("nonneg_float", 0.1),
}
_PREPROCESSING = {
    "contact_method": (("choice", CONTACT_METHODS), "piecewise"),
    "k_sigma": ("pos_float", 5.0),
    "min_points": ("pos_int", 10),
    "correct_drag": ("bool", False),
    "event_window_points": ("pos_int", 5),
    "dwell_tolerance_m": ("length0", 0.0),
    "max_indentation_m": ("length+?", None),
    "pre_contact_m": ("length0?", None),
}
_FIT = {
    "name": ("str?", None),
    "strategy": (("choice", STRATEGIES), _REQ),
    "groups": ("str_list?", None),
    "model": (("choice", MODELS), "auto"),
    "nonlinear_method": (("choice", NONLINEAR_METHODS), "table"),
    "bending_rigidity_J": ("energy+?", None),
    "tension_N_per_m": ("tension0?", None),
    "start_tension_N_per_m": ("tension0?", None),
    "start_adhesion_J_per_m2": ("tension0?", None),
    "start_bending_rigidity_J": ("energy+?", None),
    "adhesive_fit": (("choice", ("joint", "per_curve")), "joint"),
    "adhesion": (("choice", ("auto", "fit", "none")), "auto"),
    "fit_force_offset": ("bool?", None),
    "intervals": (("choice", ("auto", "always", "never")), "auto"),
    "systematic_draws": ("nonneg_int", 0),
    "seed": ("nonneg_int", 0),
}
_OUTPUT = {
    "folder": ("str", "report"),
    "curve_figures": ("nonneg_int", 24),
    "dpi": ("pos_int", 90),
}
_RUN = {
    "workers": ("workers", "auto"),
    "progress": (("choice", ("auto", True, False)), "auto"),
}
_TOP = {
    "inputs": ("groups", _REQ),
    "reader": ("reader", None),
    "preprocessing": ("section", {}),
    "fits": ("fits", _REQ),
    "output": ("section", {}),
    "run": ("section", {}),
}
_SECTIONS = {"preprocessing": _PREPROCESSING, "output": _OUTPUT, "run": _RUN}


def _reader_keys():
    from dataclasses import fields
    from ..io_text import TextFormat
    return [f.name for f in fields(TextFormat)]


def _suggest(key, valid) -> str:
    near = difflib.get_close_matches(str(key), list(valid), n=1, cutoff=0.5)
    return f"; did you mean {near[0]!r}?" if near else f"; valid keys: {', '.join(valid)}"


def _check_keys(where: str, d: dict, spec) -> None:
    for k in d:
        if k not in spec:
            raise ConfigError(f"{_join(where, k)}: unknown key{_suggest(k, spec)}")
    for k, (_, default) in (spec.items() if isinstance(spec, dict) else []):
        if default is _REQ and k not in d:
            raise ConfigError(f"{where or 'config'}: missing required key {k!r}")


def _join(where, k):
    return f"{where}.{k}" if where else str(k)


def _mapping(where, v) -> dict:
    if v is None:
        return {}
    if not isinstance(v, dict):
        raise ConfigError(f"{where}: expected a mapping (key: value lines), got {_short(v)}")
    return v


def _short(v) -> str:
    s = repr(v)
    return (s[:60] + "...") if len(s) > 60 else s + f" ({type(v).__name__})"


def _value(where: str, kind, v, base: Path):
    opt = isinstance(kind, str) and kind.endswith("?")
    if opt:
        kind = kind[:-1]
        if v is None:
            return None
    if isinstance(kind, tuple):
        choices = kind[1]
        if v not in choices or isinstance(v, bool) != any(isinstance(c, bool) and c == v for c in choices):
            near = difflib.get_close_matches(str(v), [str(c) for c in choices], n=1, cutoff=0.5)
            hint = f"; did you mean {near[0]!r}?" if near else ""
            raise ConfigError(f"{where}: expected one of {', '.join(str(c) for c in choices)}, got {v!r}{hint}")
        return v
    m = re.match(r"^(length|energy|tension|stiffness|sensitivity)([+0]?)$", kind)
    if m:
        x = parse_quantity(where, v, m.group(1))
        if m.group(2) == "+" and not x > 0:
            raise ConfigError(f"{where}: must be positive, got {v!r}")
        if m.group(2) == "0" and x < 0:
            raise ConfigError(f"{where}: must not be negative, got {v!r}")
        return x
    if kind in ("pos_float", "nonneg_float"):
        if isinstance(v, bool) or not isinstance(v, (int, float, str)):
            raise ConfigError(f"{where}: expected a number, got {_short(v)}")
        try:
            x = float(v)
        except ValueError:
            raise ConfigError(f"{where}: expected a number, got {v!r}") from None
        if not math.isfinite(x) or (kind == "pos_float" and not x > 0) or x < 0:
            raise ConfigError(f"{where}: expected a {'positive' if kind == 'pos_float' else 'non-negative'} "
                              f"number, got {v!r}")
        return x
    if kind in ("pos_int", "nonneg_int"):
        if isinstance(v, bool) or not isinstance(v, int):
            raise ConfigError(f"{where}: expected an integer, got {_short(v)}")
        if v < (1 if kind == "pos_int" else 0):
            raise ConfigError(f"{where}: expected a {'positive' if kind == 'pos_int' else 'non-negative'} "
                              f"integer, got {v!r}")
        return v
    if kind == "bool":
        if not isinstance(v, bool):
            raise ConfigError(f"{where}: expected true or false, got {_short(v)}")
        return v
    if kind == "str":
        if not isinstance(v, str) or not v.strip():
            raise ConfigError(f"{where}: expected a non-empty string, got {_short(v)}")
        return v
    if kind == "str_list":
        if isinstance(v, str):
            v = [v]
        if not isinstance(v, list) or not v or not all(isinstance(x, str) for x in v):
            raise ConfigError(f"{where}: expected a list of names, got {_short(v)}")
        return list(v)
    if kind == "workers":
        if v == "auto":
            return v
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise ConfigError(f"{where}: expected 'auto' or a positive integer, got {v!r}")
        return v
    if kind == "files":
        return _files(where, v, base)
    if kind == "calibration":
        return _section(where, _mapping(where, v), _CALIBRATION, base)
    if kind == "reader":
        return _reader(where, v)
    raise AssertionError(kind)  # pragma: no cover


def _files(where, v, base: Path) -> list[dict]:
    """Each entry: {'pattern': as written, 'paths': [relative-to-base posix paths, sorted]}."""
    from ..reading import supported_suffixes
    items = [v] if isinstance(v, str) else v
    if not isinstance(items, list) or not items or not all(isinstance(x, str) and x for x in items):
        raise ConfigError(f"{where}: expected a file, folder or glob pattern, or a list of them, got {_short(v)}")
    out = []
    for i, pat in enumerate(items):
        w = f"{where}[{i}]" if isinstance(v, list) else where
        p = Path(pat)
        full = p if p.is_absolute() else base / p
        if any(ch in pat for ch in "*?["):
            found = sorted(Path(f) for f in _glob.glob(str(full), recursive=True) if Path(f).is_file())
            if not found:
                raise ConfigError(f"{w}: the pattern {pat!r} matches no file (relative to {base})")
        elif full.is_dir():
            suff = set(supported_suffixes())
            found = sorted(f for f in full.iterdir() if f.is_file() and f.suffix in suff)
            if not found:
                raise ConfigError(f"{w}: the folder {pat!r} holds no file with a supported suffix")
        elif full.is_file():
            found = [full]
        else:
            raise ConfigError(f"{w}: no such file: {pat!r} (looked for {full})")
        out.append({"pattern": pat, "paths": [_rel(f, base) for f in found]})
    return out


def _rel(f: Path, base: Path) -> str:
    try:
        return f.resolve().relative_to(base.resolve()).as_posix()
    except ValueError:
        return str(f.resolve())


def _reader(where, v):
    if v is None:
        return None
    d = _mapping(where, v)
    keys = _reader_keys()
    for k in d:
        if k not in keys:
            raise ConfigError(f"{_join(where, k)}: unknown reader key{_suggest(k, keys)}")
    return dict(d)


def _section(where, d: dict, spec: dict, base: Path) -> dict:
    _check_keys(where, d, spec)
    out = {}
    for k, (kind, default) in spec.items():
        if k in d:
            out[k] = _value(_join(where, k), kind, d[k], base)
        else:
            out[k] = copy.deepcopy(default)
    return out


@dataclass(frozen=True)
class ResolvedConfig:
    """The validated configuration with defaults (``data``), its file and its folder (paths' base)."""

    data: dict
    path: Path
    base: Path

    @property
    def output_folder(self) -> Path:
        p = Path(self.data["output"]["folder"])
        return p if p.is_absolute() else self.base / p

    def input_files(self) -> list[Path]:
        """Every input file once, in config order."""
        seen, out = set(), []
        for g in self.data["inputs"]:
            for entry in g["files"]:
                for rel in entry["paths"]:
                    if rel not in seen:
                        seen.add(rel)
                        out.append(self.abspath(rel))
        return out

    def abspath(self, rel: str) -> Path:
        p = Path(rel)
        return p if p.is_absolute() else self.base / p


def validate_config(raw: Any, base: Path, path: Path | None = None) -> ResolvedConfig:
    """Validate a parsed YAML document; return the resolved configuration (raises ConfigError)."""
    base = Path(base)
    if not isinstance(raw, dict):
        raise ConfigError(f"config: expected a mapping at the top level, got {_short(raw)}")
    _check_keys("", raw, _TOP)
    out: dict = {}
    top_reader = _reader("reader", raw.get("reader"))
    out["reader"] = top_reader
    groups = raw["inputs"]
    if not isinstance(groups, list) or not groups:
        raise ConfigError(f"inputs: expected a list of groups (each with name, files, pore_radius_m, "
                          f"tip_radius_m), got {_short(groups)}")
    res_groups, names = [], set()
    for i, g in enumerate(groups):
        where = f"inputs[{i}]"
        g = _mapping(where, g)
        rg = _section(where, g, _GROUP, base)
        if rg["name"] in names:
            raise ConfigError(f"{where}.name: duplicate group name {rg['name']!r}")
        names.add(rg["name"])
        if not rg["pore_radius_m"] > rg["tip_radius_m"]:
            raise ConfigError(f"{where}: pore_radius_m ({rg['pore_radius_m']:.4g} m) must exceed tip_radius_m "
                              f"({rg['tip_radius_m']:.4g} m)")
        merged = {**(top_reader or {}), **(rg["reader"] or {})} if (top_reader or rg["reader"]) else None
        if merged is not None:
            from ..io_text import TextFormat
            try:
                TextFormat(**merged)
            except TypeError as exc:
                raise ConfigError(f"{where}.reader: {exc}") from None
            except ConfigError as exc:
                raise ConfigError(f"{where}.reader: {exc}") from None
        rg["reader"] = merged
        res_groups.append(rg)
    out["inputs"] = res_groups
    for sec, spec in _SECTIONS.items():
        out[sec] = _section(sec, _mapping(sec, raw.get(sec)), spec, base)
    fits = raw["fits"]
    if isinstance(fits, dict):
        fits = [fits]
    if not isinstance(fits, list) or not fits:
        raise ConfigError(f"fits: expected a list of fits (each with a strategy), got {_short(fits)}")
    res_fits, fit_names = [], set()
    for i, f in enumerate(fits):
        where = f"fits[{i}]"
        fraw = _mapping(where, f)
        rf = _section(where, fraw, _FIT, base)
        rf["name"] = rf["name"] or rf["strategy"]
        if rf["name"] in fit_names:
            raise ConfigError(f"{where}.name: duplicate fit name {rf['name']!r}")
        fit_names.add(rf["name"])
        rf["groups"] = rf["groups"] or [g["name"] for g in res_groups]
        for gname in rf["groups"]:
            if gname not in names:
                raise ConfigError(f"{where}.groups: no input group named {gname!r}{_suggest(gname, sorted(names))}")
        s = rf["strategy"]
        if rf["fit_force_offset"] is None:  # the adhesive fit pins its offset on the free parts of both segments
            rf["fit_force_offset"] = s == "adhesive_tip"
        if s == "adhesive_tip":
            if rf["bending_rigidity_J"] is None:
                gs = [g for g in res_groups if g["name"] in rf["groups"]]
                n_pore = len({round(g["pore_radius_m"], 15) for g in gs})
                n_tip = len({round(g["tip_radius_m"], 15) for g in gs})
                if n_pore < 2 and n_tip < 2:
                    raise ConfigError(f"{where}: strategy 'adhesive_tip' needs a fixed bending_rigidity_J (e.g. "
                                      f"'82 zJ') unless its groups have at least two different pore_radius_m or "
                                      f"tip_radius_m (κ free; got one pore and one tip radius)")
                if rf["adhesive_fit"] != "joint":
                    raise ConfigError(f"{where}.adhesive_fit: κ free (no bending_rigidity_J) needs the joint fit "
                                      f"of all curves (adhesive_fit: joint); one curve does not separate σ, κ, w")
            elif rf["start_bending_rigidity_J"] is not None:
                raise ConfigError(f"{where}.start_bending_rigidity_J: κ is fixed by bending_rigidity_J (remove one "
                                  f"of them)")
            if rf["tension_N_per_m"] is not None:
                raise ConfigError(f"{where}.tension_N_per_m: strategy 'adhesive_tip' fits it (use "
                                  f"start_tension_N_per_m for a start value)")
            if rf["model"] == "linear":
                raise ConfigError(f"{where}.model: strategy 'adhesive_tip' needs the nonlinear theory (the linear "
                                  f"theory has no adhesion peak on this branch); use auto or nonlinear")
        elif rf["start_tension_N_per_m"] is not None or rf["start_adhesion_J_per_m2"] is not None or \
                rf["start_bending_rigidity_J"] is not None:
            raise ConfigError(f"{where}: start_tension_N_per_m/start_adhesion_J_per_m2/start_bending_rigidity_J "
                              f"belong to strategy 'adhesive_tip' (got strategy {s!r})")
        elif "adhesive_fit" in fraw or "adhesion" in fraw:
            key = "adhesive_fit" if "adhesive_fit" in fraw else "adhesion"
            raise ConfigError(f"{where}.{key}: belongs to strategy 'adhesive_tip' (got strategy {s!r})")
        if s == "tension" and rf["bending_rigidity_J"] is None:
            raise ConfigError(f"{where}: strategy 'tension' needs a fixed bending_rigidity_J (e.g. '1e-19 J')")
        if s == "kappa" and rf["tension_N_per_m"] is None:
            raise ConfigError(f"{where}: strategy 'kappa' needs a fixed tension_N_per_m (e.g. '1 mN/m')")
        if s in ("both", "multi_pore", "slope"):
            for k in ("bending_rigidity_J", "tension_N_per_m"):
                if rf[k] is not None:
                    raise ConfigError(f"{where}.{k}: strategy {s!r} fits it (remove the fixed value)")
        if s == "tension" and rf["tension_N_per_m"] is not None:
            raise ConfigError(f"{where}.tension_N_per_m: strategy 'tension' fits it (remove the fixed value)")
        if s == "kappa" and rf["bending_rigidity_J"] is not None:
            raise ConfigError(f"{where}.bending_rigidity_J: strategy 'kappa' fits it (remove the fixed value)")
        if s == "multi_pore":
            radii = {round(g["pore_radius_m"] / g["tip_radius_m"], 9) for g in res_groups if g["name"] in rf["groups"]}
            if len(radii) < 2:
                raise ConfigError(f"{where}: strategy 'multi_pore' needs groups with at least two different "
                                  f"pore_radius_m/tip_radius_m ratios (got {len(radii)})")
        if s == "slope" and rf["model"] != "auto":
            raise ConfigError(f"{where}.model: strategy 'slope' has no theory model (leave model out)")
        res_fits.append(rf)
    out["fits"] = res_fits
    return ResolvedConfig(out, Path(path) if path else base / "<config>", base)


def load_config(path) -> ResolvedConfig:
    """Read and validate a YAML configuration file (raises ConfigError, one line)."""
    import yaml
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: no such configuration file")
    try:
        raw = yaml.safe_load(path.read_text(encoding="utf-8"))
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" (line {mark.line + 1}, column {mark.column + 1})" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise ConfigError(f"{path}: not valid YAML{where}: {problem}") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"{path}: cannot read: {exc}") from None
    return validate_config(raw, path.parent.resolve(), path.resolve())


def resolved_to_yaml(cfg: ResolvedConfig) -> str:
    """The resolved configuration (defaults filled in, files expanded) as YAML."""
    import yaml
    doc = copy.deepcopy(cfg.data)
    return ("# resolved nanodrum analyze configuration (defaults filled in; SI units; paths relative to "
            f"{cfg.base})\n" + yaml.safe_dump(doc, sort_keys=False, allow_unicode=True))
