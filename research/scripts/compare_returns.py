#!/usr/bin/env python
"""Compare two sets of training runs by their mean training episode return (last 100 episodes) at a step count:
per-run values, each set's mean with a 95 % CI, and a two-sided permutation test of equal means — e.g. the MLP
variant's seeds against Stable-Baselines3's.  Reads each run's progress.csv (ours or sb3_reference's).

  python research/scripts/compare_returns.py --runs runs/ant-mlp-s0 runs/ant-mlp-s1 \\
      --reference runs/sb3-ppo-s0 --at 1000000
"""

from __future__ import annotations

import argparse
import csv
import os

from cpgbench_scripts._cli import run


def return_at(run_dir: str, at: int) -> tuple[int, float]:
    """(timesteps, ep_return) of the progress.csv row nearest ``at`` steps."""
    from cpgbench.errors import CpgbenchError

    path = os.path.join(run_dir, "progress.csv")
    if not os.path.exists(path):
        raise CpgbenchError(f"no progress.csv in {run_dir}")
    with open(path) as f:
        rows = [(int(r["timesteps"]), float(r["ep_return"])) for r in csv.DictReader(f) if r["ep_return"] != "nan"]
    if not rows:
        raise CpgbenchError(f"{path} has no episode returns yet")
    return min(rows, key=lambda r: abs(r[0] - at))


def main(argv: list[str] | None = None) -> None:
    from cpgbench.io import argv_line, atomic_write_json
    from cpgbench.stats import mean_ci, permutation_pvalue

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--runs", nargs="+", required=True)
    ap.add_argument("--reference", nargs="+", required=True)
    ap.add_argument("--at", type=int, default=1_000_000)
    ap.add_argument("--out", default=None, help="also write the table's numbers to this JSON file")
    a = ap.parse_args(argv)
    res = {}
    for name, dirs in (("runs", a.runs), ("reference", a.reference)):
        vals = [return_at(d, a.at) for d in dirs]
        for d, (t, v) in zip(dirs, vals):
            print(f"{name:>9}  {d:<32} {t:>9,d} steps  {v:8.1f}")
        m, h = mean_ci([v for _, v in vals])
        res[name] = {"dirs": dirs, "timesteps": [t for t, _ in vals], "returns": [v for _, v in vals],
                     "mean": m, "ci95": h}
        print(f"{name:>9}  mean {m:.1f} ± {h:.1f} (95 % CI, {len(vals)} runs)")
    p = permutation_pvalue(res["runs"]["returns"], res["reference"]["returns"])
    res["permutation_p"] = p
    print(f"difference of means {res['runs']['mean'] - res['reference']['mean']:+.1f}; "
          f"two-sided permutation p = {p:.3f}")
    if a.out:
        atomic_write_json(a.out, {"command": argv_line(), "at": a.at, **res})


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
