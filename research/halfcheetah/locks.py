#!/usr/bin/env python
"""At what frequency do the HalfCheetah gaits that leave the clock step?  From every per-episode eval CSV under the
given folders (``eval_<run>-<steps>M[-r2|-ho].csv``: the selections' candidates and stages, the early checks'
checkpoints), each off-cycle episode (observed gait frequency more than 10 % from the oscillator's cycle) is placed
by its ratio r = observed / cycle: *locked p:q* where r is within TOL of a fraction p/q with q <= 4 (1/4, 1/3,
1/2, 2/3, 3/4: a stride that repeats with the clock every q turns), and, separately, *at another trained omega's
cycle* where the observed frequency is within TOL (relative) of the cycle of one of omega 10, 15, 20, 25 other
than its own.  Where the two overlap (at omega 20, half and three quarters of the cycle are 3.4 % and 1.6 % from
omega 10's and 15's; at omega 15, two thirds is 1.8 % from omega 10's) an episode can be counted in both; the
omegas where they part tell them apart.  If the ratios were spread evenly, the share within TOL of one of the five
fractions would be the fractions' share of the range (printed as *chance*, over the slower strides' 0.2-0.9 of
the cycle, where the fractions lie).  Episodes with no stride (observed 0) are left out.  The strides at 9.0-10.2
rad/s, the one gait near omega 10's cycle that the one-gait runs keep at every omega, are counted apart as well:
at some omegas that speed is itself near a fraction (half of omega 20's cycle, two thirds of omega 15's).  The
measure is a frequency ratio (the evaluator's stride frequency, from each foot's contact autocorrelation); no
phase relation to the clock is measured.  Writes OUT.md, OUT.json and OUT.png.

  python research/halfcheetah/locks.py --evals research/halfcheetah/seeds --out research/halfcheetah/seeds/locks
"""

from __future__ import annotations

import argparse
import csv
import glob
import hashlib
import os
import re
from fractions import Fraction

import numpy as np

from learned.screen import ON_CYCLE  # |observed / cycle - 1| at most this: on the cycle (the screen's rule)

TOL = 0.02  # |r - p/q| at most this: locked p:q; and |observed / other cycle - 1| at most this
FRACTIONS = tuple(sorted({Fraction(p, q) for q in range(2, 5) for p in range(1, q)}))  # 1/4 1/3 1/2 2/3 3/4
TRAINED = (10.0, 15.0, 20.0, 25.0)
SLOWER = (0.2, 0.9)  # the ratios of the slower strides, where the fractions lie: the range the chance level is for
PREFERRED = (9.0, 10.2)  # rad/s: the one gait near omega 10's cycle (9.6) that the one-gait runs keep at every omega
NAME = re.compile(r"eval_(?P<run>.+?)-(?P<steps>\d+\.\d+)M(?:-(?:r2|ho))?\.csv$")


def episodes(folders: list[str]) -> list[dict]:
    """Every learned-controller episode of every eval CSV under the folders, with the run it came from; a file
    that repeats an earlier one byte for byte (a checkpoint's early check stored again under the name of a run
    continued from it) is read once."""
    rows, seen = [], set()
    for folder in folders:
        for path in sorted(glob.glob(os.path.join(folder, "**", "eval_*.csv"), recursive=True)):
            m = NAME.search(os.path.basename(path))
            if m is None:
                continue
            with open(path, "rb") as f:
                digest = hashlib.sha256(f.read()).hexdigest()
            if digest in seen:
                continue
            seen.add(digest)
            with open(path, newline="") as f:
                for r in csv.DictReader(f):
                    if r["controller"] == "cpg":
                        continue
                    rows.append({"run": m["run"], "omega": float(r["omega"]), "cycle": float(r["cycle_omega"]),
                                 "observed": float(r["observed_omega"])})
    return rows


def nearest_fraction(r: float) -> Fraction:
    return min(FRACTIONS, key=lambda f: abs(r - float(f)))


def classify(row: dict, cycles: dict[float, float]) -> dict:
    """An off-cycle episode: its ratio, the fraction it is locked at (None: none within TOL), and the other trained
    omega whose cycle it steps at (None: none within TOL)."""
    r = row["observed"] / row["cycle"]
    f = nearest_fraction(r)
    other = [w for w, c in cycles.items() if w != row["omega"] and abs(row["observed"] / c - 1.0) <= TOL]
    return {"ratio": r, "locked": str(f) if abs(r - float(f)) <= TOL else None,
            "other_cycle": other[0] if other else None}


def chance(lo: float = SLOWER[0], hi: float = SLOWER[1]) -> float:
    """The share of [lo, hi] within TOL of a fraction: where evenly spread ratios would be locked by chance."""
    covered = sum(max(0.0, min(hi, float(f) + TOL) - max(lo, float(f) - TOL)) for f in FRACTIONS)
    return covered / (hi - lo)


def summarize(rows: list[dict]) -> dict:
    cycles = {w: float(np.median([r["cycle"] for r in rows if r["omega"] == w])) for w in TRAINED
              if any(r["omega"] == w for r in rows)}
    off = [dict(r, **classify(r, cycles)) for r in rows if abs(r["observed"] / r["cycle"] - 1.0) > ON_CYCLE
           and r["observed"] > 0]
    per_omega = {}
    for w in sorted({r["omega"] for r in rows}):
        at = [r for r in off if r["omega"] == w]
        per_omega[f"{w:g}"] = {
            "episodes": sum(r["omega"] == w for r in rows), "off": len(at),
            "locked": {str(f): sum(r["locked"] == str(f) for r in at) for f in FRACTIONS},
            "locked_runs": {str(f): len({r["run"] for r in at if r["locked"] == str(f)}) for f in FRACTIONS},
            "locked_any": sum(r["locked"] is not None for r in at),
            "other_cycle": sum(r["other_cycle"] is not None for r in at),
            "locked_not_other": sum(r["locked"] is not None and r["other_cycle"] is None for r in at),
            "other_not_locked": sum(r["locked"] is None and r["other_cycle"] is not None for r in at),
            "neither": sum(r["locked"] is None and r["other_cycle"] is None for r in at)}
    ratios = np.array([r["ratio"] for r in off])
    slower = [r for r in off if SLOWER[0] <= r["ratio"] <= SLOWER[1]]
    preferred = [r for r in off if PREFERRED[0] <= r["observed"] <= PREFERRED[1]]
    others = [r for r in slower if not PREFERRED[0] <= r["observed"] <= PREFERRED[1]]
    return {"runs": len({r["run"] for r in rows}), "episodes": len(rows), "off": len(off),
            "locked_any": sum(r["locked"] is not None for r in off), "slower": len(slower),
            "slower_locked": sum(r["locked"] is not None for r in slower), "chance": chance(),
            "preferred": len(preferred), "preferred_runs": len({r["run"] for r in preferred}),
            "preferred_locked": sum(r["locked"] is not None for r in preferred),
            "slower_not_preferred": len(others), "slower_not_preferred_locked": sum(r["locked"] is not None
                                                                                     for r in others),
            "cycles": {f"{w:g}": c for w, c in cycles.items()}, "per_omega": per_omega,
            "ratios": sorted(float(x) for x in ratios)}


def figure(s: dict, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.0, 3.2))
    ax.hist(s["ratios"], bins=np.arange(0.0, 1.3001, 0.0125), color="0.35")
    for f in FRACTIONS:
        ax.axvspan(float(f) - TOL, float(f) + TOL, color="tab:orange", alpha=0.25, lw=0)
        ax.text(float(f), 1.0, str(f), transform=ax.get_xaxis_transform(), ha="center", va="bottom", fontsize=8)
    ax.axvspan(1 - ON_CYCLE, 1 + ON_CYCLE, color="tab:blue", alpha=0.12, lw=0)
    ax.text(1.0, 0.5, f"on the cycle\n(+-{ON_CYCLE:.0%}, not counted)", transform=ax.get_xaxis_transform(),
            ha="center", fontsize=7)
    above = sum(r > 1.3 for r in s["ratios"])
    if above:
        ax.text(1.29, 0.9, f"{above} above 1.3 not shown", transform=ax.get_xaxis_transform(), ha="right",
                fontsize=7)
    ax.set_xlabel("observed gait frequency / cycle frequency (off-cycle episodes)")
    ax.set_ylabel("episodes")
    ax.set_title(f"{s['off']} off-cycle episodes of {s['runs']} runs; shaded: within {TOL} of p/q, q <= 4 "
                 f"({s['locked_any']} episodes; {s['chance']:.0%} of {SLOWER[0]}-{SLOWER[1]})", fontsize=8, pad=14)
    fig.tight_layout()
    fig.savefig(path, dpi=150)
    plt.close(fig)


def main(argv=None) -> None:
    from cpgbench.io import argv_line, atomic_path, atomic_write_json, atomic_write_text

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--evals", nargs="+", required=True, help="folders searched (recursively) for eval_*.csv")
    ap.add_argument("--out", required=True, help="OUT.md, OUT.json and OUT.png")
    a = ap.parse_args(argv)
    rows = episodes(a.evals)
    if not rows:
        raise SystemExit(f"error: no eval_<run>-<steps>M.csv under {' '.join(a.evals)}")
    s = summarize(rows)
    fr = [str(f) for f in FRACTIONS]
    md = [f"Generated by `python {argv_line()}`", "",
          f"{s['episodes']} episodes of {s['runs']} runs (every stored selection's candidates and stages, every "
          f"early check). Off the cycle: observed gait frequency more than {ON_CYCLE:.0%} from the cycle "
          f"frequency. Locked p:q: observed / cycle within {TOL} of p/q; at another cycle: within {TOL:.0%} of "
          f"the cycle of another of omega 10, 15, 20, 25 (cycles "
          f"{' / '.join(f'{c:.1f}' for c in s['cycles'].values())} rad/s).", "",
          f"**{s['locked_any']} of the {s['off']} off-cycle episodes ({s['locked_any'] / s['off']:.0%}) are "
          f"locked at one of {', '.join(fr)}. Of the {s['slower']} that step at {SLOWER[0]}-{SLOWER[1]} of the "
          f"cycle, {s['slower_locked']} ({s['slower_locked'] / s['slower']:.0%}); ratios spread evenly over "
          f"{SLOWER[0]}-{SLOWER[1]} would put {s['chance']:.0%} there.**", "",
          f"{s['preferred']} off-cycle episodes ({s['preferred_runs']} runs) step at {PREFERRED[0]}-{PREFERRED[1]} "
          f"rad/s, the one gait near omega 10's cycle, whatever omega ({s['preferred_locked']} of them within "
          f"{TOL} of a fraction, as that speed happens to be at some omegas). Of the other "
          f"{s['slower_not_preferred']} at {SLOWER[0]}-{SLOWER[1]} of the cycle, {s['slower_not_preferred_locked']} "
          f"({s['slower_not_preferred_locked'] / s['slower_not_preferred']:.0%}) are locked.", "",
          "| omega | episodes | off the cycle | locked " + " / ".join(fr) + " (runs) | locked, not at another cycle | "
          "at another cycle, not locked | neither |", "|---|---|---|---|---|---|---|"]
    for w, p in s["per_omega"].items():
        locked = " / ".join(f"{p['locked'][f]} ({p['locked_runs'][f]})" for f in fr)
        md.append(f"| {w} | {p['episodes']} | {p['off']} | {locked} | {p['locked_not_other']} | "
                  f"{p['other_not_locked']} | {p['neither']} |")
    md.append("")
    atomic_write_text(a.out + ".md", "\n".join(md))
    atomic_write_json(a.out + ".json", {"command": argv_line(), "on_cycle": ON_CYCLE, "tol": TOL,
                                        "fractions": fr, **s})
    with atomic_path(a.out + ".png") as tmp:
        figure(s, tmp)
    print("\n".join(md))


if __name__ == "__main__":
    main()
