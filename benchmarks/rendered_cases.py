"""The command line shared by the benchmarks that render named cases and tabulate them.

``accuracy_oblique.py`` and ``accuracy_tilt.py``: choose cases (``--only``), keep the
renders between runs (``--cache DIR``, so that two versions of the analysis are
compared on the same videos), print the table and write it as JSON (``--json``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import pandas as pd


def run_cases(description: str, names: list[str], measure: Callable[[str, Path], dict], argv: list[str] | None = None) -> pd.DataFrame:
    """Parse the command line, measure each chosen case (its renders in the cache), print and save the table."""
    parser = argparse.ArgumentParser(description=description)
    parser.add_argument("--only", nargs="+", choices=sorted(names), help="cases to run (default all)")
    parser.add_argument("--cache", type=Path, help="folder that keeps the renders between runs")
    parser.add_argument("--json", type=Path, help="also write the table as JSON")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as scratch:
        folder = args.cache or Path(scratch)
        folder.mkdir(parents=True, exist_ok=True)
        rows = []
        for name in args.only or names:
            rows.append(measure(name, folder))
            print(f"{name}: done", file=sys.stderr, flush=True)
    table = pd.DataFrame(rows)
    with pd.option_context("display.width", 180, "display.max_columns", 20, "display.max_colwidth", 60):
        print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if args.json:
        from wormtrack.outputs import save_json

        save_json(args.json, {"cases": table.to_dict(orient="records")})
    return table
