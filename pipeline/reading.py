"""Reader dispatch (I/O module): one entry point for every supported file.

Scope: choose the reader for a path --

1. a nanodrum export (magic first line) -> :func:`pipeline.io_export.read_curve`;
2. a generic text config given and the suffix is .csv/.tsv/.txt/.dat ->
   :func:`pipeline.io_text.read_text`;
3. otherwise afmformats -> :func:`pipeline.io_afm.read_afm`.

Always returns a list of curves (a force map holds several).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

from .curve import Curve
from .errors import ReadError, UnsupportedFormatError
from .io_afm import afmformats_suffixes, normalize_overrides, read_afm
from .io_export import is_export, read_curve
from .io_text import read_text

__all__ = ["TEXT_SUFFIXES", "supported_suffixes", "read_curves"]

TEXT_SUFFIXES = (".csv", ".tsv", ".txt", ".dat")


def supported_suffixes() -> tuple[str, ...]:
    """Suffixes a batch looks for in a folder."""
    return tuple(sorted(set(afmformats_suffixes()) | set(TEXT_SUFFIXES)))


def read_curves(path, overrides: Mapping[str, Any] | None = None, text_config=None) -> list[Curve]:
    """Read all curves of ``path`` (see module docstring for the dispatch)."""
    path = Path(path)
    normalize_overrides(overrides)
    if not path.is_file():
        raise ReadError(path, "no such file")
    if is_export(path):
        return [read_curve(path)]
    if text_config is not None and path.suffix.lower() in TEXT_SUFFIXES:
        return [read_text(path, text_config)]
    if path.suffix not in afmformats_suffixes():
        raise UnsupportedFormatError(path, f"no reader for suffix {path.suffix!r}")
    return read_afm(path, overrides)
