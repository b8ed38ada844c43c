"""Entry points ``nanodrum analyze CONFIG [--force] [--print-config] [--out DIR] [--workers N] [--progress|--no-progress]``
and ``nanodrum validate CONFIG``.

Exit codes: 0 all well; 1 the report was written but some curves or fits
failed (listed in the report); 2 configuration or usage error (one line on
stderr, no traceback), including an existing report folder without ``--force``.
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from datetime import datetime, timezone
from pathlib import Path

from nanodrum.errors import ConfigError, NanodrumError

__all__ = ["analyze_main", "validate_main", "analyze"]


def _utc():
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def analyze(config_path, force: bool = False, out=None, workers=None, progress=None, log=None, command=None):
    """Run the whole job; returns (exit code, report folder, AnalysisResult).  Raises ConfigError."""
    from .config import load_config
    from .report import ReportExistsError, package_versions, sha256_file, write_report
    from .run import run_analysis

    log = log or (lambda msg: print(msg, file=sys.stderr))
    cfg = load_config(config_path)
    final = Path(out) if out is not None else cfg.output_folder
    final = final if final.is_absolute() else Path.cwd() / final
    if final.exists() and not force:
        raise ReportExistsError(f"{final}: the report folder exists (use --force to replace it)")
    started, t0 = _utc(), time.perf_counter()
    files = cfg.input_files()
    hashes = {_rel(p, cfg.base): sha256_file(p) for p in files}
    result = run_analysis(cfg, workers=workers, progress=progress, log=log)
    after = {_rel(p, cfg.base): sha256_file(p) for p in files}
    changed = sorted(k for k in hashes if hashes[k] != after.get(k))
    prov = {"started_utc": started, "finished_utc": _utc(), "elapsed_s": time.perf_counter() - t0,
            "config_file": str(cfg.path), "config_sha256": sha256_file(cfg.path), "resolved_config": cfg.data,
            "versions": package_versions(), "platform": platform.platform(), "cpu_count": os.cpu_count(),
            "workers": result.workers, "command": command or ["nanodrum", "analyze", str(config_path)],
            "inputs": hashes, "inputs_changed_during_run": changed, "timings": result.timings}
    folder = write_report(result, cfg, prov, force=force, folder=final)
    return result.exit_code, folder, result


def _rel(p: Path, base: Path) -> str:
    try:
        return p.resolve().relative_to(base.resolve()).as_posix()
    except ValueError:
        return str(p.resolve())


def _parse(prog, argv, analyze_opts):
    desc = ("Load, preprocess and fit the curves named by a YAML configuration and write a report folder "
            "(exit 0 ok, 1 some curves or fits failed, 2 configuration or usage error)." if analyze_opts else
            "Check a YAML configuration of nanodrum analyze without running (exit 0 valid, 2 invalid).")
    ap = argparse.ArgumentParser(prog=prog, description=desc)
    ap.add_argument("config", help="YAML configuration file")
    if analyze_opts:
        ap.add_argument("--force", action="store_true", help="replace an existing report folder")
        ap.add_argument("--print-config", action="store_true",
                        help="print the resolved configuration (defaults filled in) and exit")
        ap.add_argument("--out", help="report folder (overrides output.folder; relative to the current folder)")
        ap.add_argument("--workers", type=int, help="number of worker processes (default: run.workers)")
        g = ap.add_mutually_exclusive_group()
        g.add_argument("--progress", dest="progress", action="store_const", const=True, default=None,
                       help="draw the progress bar on stderr even when it is not a terminal")
        g.add_argument("--no-progress", dest="progress", action="store_const", const=False, help="no progress bar")
    try:
        return ap.parse_args(argv)
    except SystemExit as exc:
        return int(exc.code or 0)


def analyze_main(argv=None) -> int:
    """``nanodrum analyze CONFIG [--force] [--print-config] [--out DIR] [--workers N]``."""
    argv_list = list(sys.argv[1:] if argv is None else argv)
    a = _parse("nanodrum analyze", argv_list, True)
    if isinstance(a, int):
        return 0 if a == 0 else 2
    try:
        if a.print_config:
            from .config import load_config, resolved_to_yaml
            print(resolved_to_yaml(load_config(a.config)), end="")
            return 0
        if a.workers is not None and a.workers < 1:
            raise ConfigError(f"--workers: expected a positive integer, got {a.workers}")
        code, folder, result = analyze(a.config, force=a.force, out=a.out, workers=a.workers, progress=a.progress,
                                       command=["nanodrum", "analyze", *argv_list])
    except ConfigError as exc:
        print(f"nanodrum analyze: error: {exc}", file=sys.stderr)
        return 2
    except (NanodrumError, OSError) as exc:
        print(f"nanodrum analyze: processing error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("nanodrum analyze: interrupted; no report written", file=sys.stderr)
        return 130
    from .report import headline
    for r in headline(result):
        from .report import _QUANT
        sym, unit, fac = _QUANT[r["quantity"]]
        v = "—" if r["value"] is None else f"{r['value'] * fac:.4g}"
        e = "" if r["stderr"] is None else f" ± {r['stderr'] * fac:.2g}"
        print(f"{r['fit']}: {sym} = {v}{e} {unit} ({r['status']}, {r['n_curves']} curve(s), {r['model']})")
    print(f"report: {folder / 'report.html'}")
    if code:
        print(f"nanodrum analyze: {result.n_failed_curves} curve(s) and {result.n_failed_fits} fit(s) failed; "
              f"see the report", file=sys.stderr)
    return code


def validate_main(argv=None) -> int:
    """``nanodrum validate CONFIG``: check the configuration without running; exit 0 valid, 2 invalid."""
    a = _parse("nanodrum validate", list(sys.argv[1:] if argv is None else argv), False)
    if isinstance(a, int):
        return 0 if a == 0 else 2
    from .config import load_config
    try:
        cfg = load_config(a.config)
    except ConfigError as exc:
        print(f"nanodrum validate: error: {exc}", file=sys.stderr)
        return 2
    n = len(cfg.input_files())
    print(f"{a.config}: valid ({len(cfg.data['inputs'])} group(s), {n} input file(s), "
          f"{len(cfg.data['fits'])} fit(s); report folder {cfg.output_folder})")
    return 0
