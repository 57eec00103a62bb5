"""``python -m benchmarks [--quick] [STAGE ...]``: run the stage benchmarks and
rewrite docs/benchmarks.md as one table from benchmarks/results/*.json."""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from pathlib import Path

from ._harness import COLUMNS, ROOT, RESULTS, save_rows

STAGES = sorted(p.stem[len("bench_"):] for p in Path(__file__).parent.glob("bench_*.py"))


def write_table() -> Path:
    lines = ["# Benchmarks", "",
             "Written by `python -m benchmarks` (`make bench`) from `benchmarks/results/*.json`. "
             "Times are medians over repeats on a shared 2-core machine; ratios compare our "
             "implementation with the simple reference run in the same process.", "",
             "| " + " | ".join(COLUMNS) + " | machine |", "|" + "---|" * (len(COLUMNS) + 1)]
    for path in sorted(RESULTS.glob("*.json")):
        doc = json.loads(path.read_text())
        for r in doc["rows"]:
            cells = [str(r.get(c, "")).replace("|", "/") for c in COLUMNS]
            lines.append("| " + " | ".join(cells) + f" | {doc['machine']}, {doc['date']} |")
    out = ROOT / "docs" / "benchmarks.md"
    out.parent.mkdir(exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m benchmarks")
    ap.add_argument("stages", nargs="*", choices=STAGES + [[]], help="default: all")
    ap.add_argument("--quick", action="store_true", help="smaller workloads, for a smoke run")
    args = ap.parse_args(argv)
    for stage in args.stages or STAGES:
        print(f"== {stage}", flush=True)
        rows = importlib.import_module(f"benchmarks.bench_{stage}").run(quick=args.quick)
        for r in rows:
            print("   ", r, flush=True)
        if not args.quick:
            save_rows(stage, rows)
    print(f"wrote {write_table()}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
