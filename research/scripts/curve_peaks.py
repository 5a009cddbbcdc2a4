#!/usr/bin/env python
"""Peak and final of a training-curve column (default: training progress per episode) for each run directory,
with the step and intrinsic weight at the peak — e.g. whether a run lost its walking once the intrinsic term
reached full weight.  Reads each run's progress.csv.

  python research/scripts/curve_peaks.py --runs runs/a runs/b --window 5 --out peaks.json
"""

from __future__ import annotations

import argparse

from cpgbench_scripts._cli import run


def main(argv: list[str] | None = None) -> None:
    from cpgbench.io import argv_line, atomic_write_json
    from learned.curves import peak_and_final, read_curve

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", nargs="+", required=True)
    ap.add_argument("--column", default="ep_progress")
    ap.add_argument("--window", type=int, default=5, help="mean over this many consecutive logged updates")
    ap.add_argument("--out", default=None, help="also write the numbers to this JSON file")
    a = ap.parse_args(argv)
    res = {}
    print(f"{'run':<40} {'peak':>8} {'at':>10} {'weight':>6} {'final':>8} {'at':>10} {'final/peak':>10}")
    for d in a.runs:
        r = peak_and_final(read_curve(d, a.column), a.window)
        res[d] = r
        print(f"{d:<40} {r['peak']:8.1f} {r['peak_at']:10,d} {r['weight_at_peak']:6.2f} {r['final']:8.1f} "
              f"{r['final_at']:10,d} {r['final_over_peak']:10.2f}")
    if a.out:
        atomic_write_json(a.out, {"command": argv_line(), "column": a.column, "window": a.window,
                                  "runs": res})


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
