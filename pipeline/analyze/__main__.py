"""``python -m pipeline.analyze CONFIG [...]`` (= ``nanodrum analyze``) or ``python -m pipeline.analyze validate CONFIG``."""

import sys

from .cli import analyze_main, validate_main

if __name__ == "__main__":
    argv = sys.argv[1:]
    if argv[:1] == ["validate"]:
        sys.exit(validate_main(argv[1:]))
    sys.exit(analyze_main(argv[1:] if argv[:1] == ["analyze"] else argv))
