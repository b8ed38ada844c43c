"""``nanodrum analyze CONFIG.yaml``: from a folder of raw files to a report of σ, κ (and w).

Modules: :mod:`.config` (YAML schema, validation, defaults), :mod:`.run`
(parallel load/preprocess/fit), :mod:`.report` (the report folder), :mod:`.cli`
(``analyze_main``, ``validate_main``).
"""

from .cli import analyze, analyze_main, validate_main

__all__ = ["analyze", "analyze_main", "validate_main"]
