#!/usr/bin/env python
"""One table over runs of `scripts/select_checkpoint.py` (e.g. the seeds of one arm): per run, how many
candidates pass on the selection reset seeds, the chosen one and its held-out verdict; and how many runs pass
held-out; and why the stage-1 cells that miss the walk bar miss it (fell / veered / short / other, at the
trained omegas and between them: learned.selection.failure_modes).  Reads each DIR/selection.json and
DIR/check.json, re-evaluates nothing; writes OUT.md and OUT.json.

  python scripts/summarize_selections.py --selection runs/select-a runs/select-b --out zoo/ablation/selection/summary
"""

from __future__ import annotations

import argparse
import json
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _cli import run  # noqa: E402


def table(sels: list[dict], names: list[str]) -> str:
    head = ["run", "candidates (steps)", "pass on selection seeds", "last passes (selection seeds)", "chosen",
            "held-out worst-case progress", "held-out slope", "passes held-out"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name, s in zip(names, sels):
        c, h = s["candidates"], s["heldout"]
        steps = f"{len(c)} ({c[0]['timesteps'] / 1e6:.2f}-{c[-1]['timesteps'] / 1e6:.2f}M)" if c else "0"
        passing = ", ".join(f"{x['timesteps'] / 1e6:.2f}M" for x in c if x["passes"]) or "none"
        cells = [name, steps, f"{sum(x['passes'] for x in c)} of {len(c)}: {passing}",
                 ("yes" if c[-1]["passes"] else "no") if c else "—",
                 f"{h['timesteps'] / 1e6:.3f}M" if h else "—",
                 " / ".join(f"{v:.0f}" for v in h["min_progress"].values()) if h else "—",
                 f"{h['slope']:.2f}" if h else "—", "**yes**" if s["passes_heldout"] else "no"]
        lines.append("| " + " | ".join(cells) + " |")
    n = sum(s["passes_heldout"] for s in sels)
    last = sum(bool(s["candidates"]) and s["candidates"][-1]["passes"] for s in sels)
    return ("\n".join(lines) + f"\n\n**{n} of {len(sels)} runs pass on held-out reset seeds** with the chosen "
            f"checkpoint; the last checkpoint alone passes on the selection reset seeds in {last} of {len(sels)}.\n")


def _groups(rows: list[dict], sel: dict, after: int) -> dict[str, list[dict]]:
    """A run's stage-1 rows (reset seeds from 0) past ``after`` steps, cut to its trained walk omegas and to the
    walk omegas between them: {"trained": rows, "between": rows}, each row's per_omega only those omegas."""
    rows = [r for r in rows if r["first_seed"] == 0 and r["timesteps"] > after]
    trained = {float(w) for c in sel["configs"].values() for w in c["omegas"]}
    return {k: [{"per_omega": {w: v for w, v in r["per_omega"].items()
                               if w in r["criteria"]["walk_omegas"] and (w in trained) == (k == "trained")}}
                for r in rows] for k in ("trained", "between")}


def failures(checks: list[list[dict]], sels: list[dict], names: list[str], after: int,
             min_progress: float) -> tuple[str, dict]:
    """The failure-mode table (learned.selection.failure_modes) of each run's stage-1 cells past ``after`` steps,
    at its trained walk omegas and between them, with a line over all runs when there are several; and the
    same as a dict."""
    from learned.selection import FAILURE_MODES, SHORT_PATH, VEER_TURN, failure_modes

    per_run = {n: _groups(rows, s, after) for n, rows, s in zip(names, checks, sels)}
    if len(names) > 1:
        per_run[f"all {len(names)} runs"] = {k: [r for g in per_run.values() for r in g[k]]
                                             for k in ("trained", "between")}
    head = ["run", "omegas", "candidates", "cells", "walk", "fail: " + " / ".join(FAILURE_MODES),
            "failing: median path m / abs turn rad", "walking: median path m / abs turn rad"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    med = lambda g: "—" if g["median_path_m"] is None else f"{g['median_path_m']:.1f} / {g['median_abs_turn_rad']:.2f}"  # noqa: E731
    out: dict = {}
    for name, groups in per_run.items():
        out[name] = {}
        for k, rows in groups.items():
            omegas = sorted({w for r in rows for w in r["per_omega"]})
            out[name][k] = f = {"omegas": omegas, "candidates": len(rows), **failure_modes(rows, omegas, min_progress)}
            if omegas:
                lines.append("| " + " | ".join([
                    name, f"{k}: " + ", ".join(f"{w:g}" for w in omegas), str(len(rows)),
                    str(f["fails"]["cells"] + f["walks"]["cells"]), str(f["walks"]["cells"]),
                    " / ".join(str(f["fails"]["modes"][m]) for m in FAILURE_MODES), med(f["fails"]),
                    med(f["walks"])]) + " |")
    note = (f"\nStage-1 cells (one candidate at one omega, reset seeds from 0"
            f"{f', candidates past {after:,} steps' if after else ''}) that miss the walk bar ({min_progress:g} on "
            f"every reset seed, no fall), each counted once in its first mode: fell (a fall on any reset seed), "
            f"veered (mean |net turn| >= {VEER_TURN:.2f} rad), short (mean path < {SHORT_PATH:g} m), other (moved, "
            f"kept the heading, too slowly).\n")
    return "\n".join(lines) + "\n" + note, out


def main() -> None:
    from cpgbench.errors import CpgbenchError
    from cpgbench.io import argv_line, atomic_write_json, atomic_write_text

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--selection", nargs="+", required=True, help="output folders of select_checkpoint.py")
    ap.add_argument("--after", type=int, default=0, metavar="STEPS",
                    help="failure modes: only the candidates trained past STEPS steps (e.g. a continued run's "
                         "new ones; default 0, all)")
    ap.add_argument("--out", required=True, help="path prefix: writes OUT.md and OUT.json")
    a = ap.parse_args()
    from learned.analysis import row_from_json

    sels, checks = [], []
    for d in a.selection:
        for fname, into in (("selection.json", sels), ("check.json", checks)):
            p = os.path.join(d, fname)
            if not os.path.exists(p):
                raise CpgbenchError(f"no {fname} in {d}")
            with open(p) as f:
                into.append(json.load(f))
    checks = [[row_from_json(r) for r in c["runs"]] for c in checks]
    names = [os.path.basename(os.path.normpath(d)) for d in a.selection]
    seeds = sorted({(tuple(s["selection_reset_seeds"]), tuple(s["heldout_reset_seeds"])) for s in sels})
    md = (f"Generated by `python {argv_line()}`\n\nRule: {sels[0]['rule']}.\n\n"
          + "".join(f"Selection reset seeds {', '.join(map(str, a))}; held-out {', '.join(map(str, b))}.\n\n"
                    for a, b in seeds) + table(sels, names))
    bars = {r["criteria"]["min_progress"] for c in checks for r in c}  # the walk bar the checks were scored by
    if len(bars) > 1:
        raise CpgbenchError(f"the selections were checked with different walk bars ({sorted(bars)}): summarize "
                            f"them apart")
    fail_md, fail = failures(checks, sels, names, a.after, bars.pop() if bars else 500.0)
    md += "\nWhy stage-1 cells miss the walk bar:\n\n" + fail_md
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    atomic_write_text(a.out + ".md", md)
    atomic_write_json(a.out + ".json", {"command": argv_line(), "runs": dict(zip(names, sels)),
                                        "passes_heldout": sum(s["passes_heldout"] for s in sels),
                                        "of": len(sels), "failure_modes": fail})
    print(md)


if __name__ == "__main__":
    run(main)
