#!/usr/bin/env python
"""One table over runs of `scripts/select_checkpoint.py` (e.g. the seeds of one arm): per run, how many
candidates pass on the selection reset seeds, the chosen one and its held-out verdict; and how many runs pass
held-out; and why the stage-1 cells that miss the walk bar miss it (fell / veered / short / other, at the
trained omegas and between them: learned.selection.failure_modes).  Reads each DIR/selection.json and
DIR/check.json, re-evaluates nothing; writes OUT.md and OUT.json.

  python research/scripts/summarize_selections.py --selection runs/select-a runs/select-b --out runs/summary
  python research/scripts/summarize_selections.py --arm default runs/select-a-s* --arm gain runs/select-b-s* --out OUT

With --arm NAME DIR... in place of --selection (repeated, one per arm: e.g. the runs of one recipe) it also writes
a table by arm: runs passing held-out, the pass rate's exact 95 % interval (learned.selection.clopper_pearson) and the
chance that three runs of the arm all pass at the measured rate; the failure table then pools runs per arm.
"""

from __future__ import annotations

import argparse
import json
import os

from cpgbench_scripts._cli import run


def table(sels: list[dict], names: list[str], totals: bool = True) -> str:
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
    if not totals:  # runs of different arms (or one run under two windows): counted by arm instead
        return "\n".join(lines) + "\n"
    n = sum(s["passes_heldout"] for s in sels)
    last = sum(bool(s["candidates"]) and s["candidates"][-1]["passes"] for s in sels)
    return ("\n".join(lines) + f"\n\n**{n} of {len(sels)} runs pass on held-out reset seeds** with the chosen "
            f"checkpoint; the last checkpoint alone passes on the selection reset seeds in {last} of {len(sels)}.\n")


def arms_table(sel_by_name: dict[str, dict], members: dict[str, list[str]]) -> tuple[str, dict]:
    """Per arm (``members``: arm -> its runs' names, in order): how many of its runs pass held-out, which, the pass
    rate's exact 95 % interval and the chance that 3 runs all pass at the measured rate; as markdown and as a
    dict."""
    from learned.selection import clopper_pearson

    head = ["arm", "runs", "pass held-out", "passing runs", "pass rate (95 % interval)", "3 of 3 at that rate"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    out = {}
    for arm, runs in members.items():
        passing = [r for r in runs if sel_by_name[r]["passes_heldout"]]
        k, n = len(passing), len(runs)
        lo, hi = clopper_pearson(k, n)
        out[arm] = o = {"runs": runs, "passes_heldout": k, "of": n, "ci95": [lo, hi], "all_3_pass": (k / n) ** 3}
        lines.append("| " + " | ".join([
            arm, ", ".join(map(os.path.basename, runs)), f"{k} of {n}",
            ", ".join(map(os.path.basename, passing)) or "none",
            f"{k / n:.0%} ({lo:.0%}-{hi:.0%})", f"{o['all_3_pass']:.2f}"]) + " |")
    return "\n".join(lines) + "\n", out


def _groups(rows: list[dict], sel: dict, after: int, omegas=None) -> dict[str, list[dict]]:
    """A run's stage-1 rows (reset seeds from 0) past ``after`` steps, cut to its trained walk omegas and to the
    walk omegas between them (``omegas`` in place of the check's walk omegas, when given): {"trained": rows,
    "between": rows}, each row's per_omega only those omegas.  The trained omegas are the candidates' configs'
    (or, in selections from before configs were stored, the omegas the check measured the encoded rotation at:
    the trained ones)."""
    rows = [r for r in rows if r["first_seed"] == 0 and r["timesteps"] > after]
    trained = ({float(w) for c in sel["configs"].values() for w in c["omegas"]} if "configs" in sel
               else {float(w) for r in rows for w in r["rotation"]})  # older selections: the check's trained omegas
    return {k: [{"per_omega": {w: v for w, v in r["per_omega"].items()
                               if w in (omegas or r["criteria"]["walk_omegas"])
                               and (w in trained) == (k == "trained")}}
                for r in rows] for k in ("trained", "between")}


def failures(checks: list[list[dict]], sels: list[dict], names: list[str], after: int,
             min_progress: float, members: dict[str, list[str]] | None = None, omegas=None) -> tuple[str, dict]:
    """The failure-mode table (learned.selection.failure_modes) of each run's stage-1 cells past ``after`` steps,
    at its trained walk omegas and between them, with a line over all runs when there are several (over each
    arm's runs instead, with ``members``: arm -> its runs' names), at ``omegas`` if given (else the checks' walk
    omegas); and the same as a dict."""
    from learned.selection import FAILURE_MODES, SHORT_PATH, VEER_TURN, failure_modes

    per_run = {n: _groups(rows, s, after, omegas) for n, rows, s in zip(names, checks, sels)}
    pools = ({f"arm {arm}": runs for arm, runs in members.items()} if members
             else {f"all {len(names)} runs": list(names)} if len(names) > 1 else {})
    for pool, members in pools.items():
        per_run[pool] = {k: [r for m in members for r in per_run[m][k]] for k in ("trained", "between")}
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


def main(argv: list[str] | None = None) -> None:
    from cpgbench.errors import CpgbenchError
    from cpgbench.io import argv_line, atomic_write_json, atomic_write_text

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--selection", nargs="+", help="output folders of select_checkpoint.py")
    src.add_argument("--arm", nargs="+", action="append", metavar=("NAME", "DIR"),
                     help="an arm's name and its runs' select_checkpoint.py folders (repeat per arm): adds a table "
                          "by arm and pools the failure table per arm")
    ap.add_argument("--after", type=int, default=0, metavar="STEPS",
                    help="failure modes: only the candidates trained past STEPS steps (e.g. a continued run's "
                         "new ones; default 0, all)")
    ap.add_argument("--omegas", nargs="+", type=float, metavar="W",
                    help="failure modes: judge the walk bar at these checked omegas (e.g. the untrained 12.5 17.5 "
                         "22.5; default: the checks' walk omegas)")
    ap.add_argument("--out", required=True, help="path prefix: writes OUT.md and OUT.json")
    a = ap.parse_args(argv)
    bad = [arm[0] for arm in a.arm or () if len(arm) < 2]
    if bad:
        raise CpgbenchError(f"--arm {bad[0]!r} names no folder: give --arm NAME DIR [DIR ...]")
    dirs = a.selection or [d for arm in a.arm for d in arm[1:]]
    from learned.analysis import row_from_json

    sels, checks = [], []
    for d in dirs:
        for fname, into in (("selection.json", sels), ("check.json", checks)):
            p = os.path.join(d, fname)
            if not os.path.exists(p):
                raise CpgbenchError(f"no {fname} in {d}")
            with open(p) as f:
                into.append(json.load(f))
    checks = [[row_from_json(r) for r in c["runs"]] for c in checks]
    missing = sorted({w for c in checks for r in c for w in a.omegas or () if w not in r["per_omega"]})
    if missing:
        raise CpgbenchError(f"--omegas {', '.join(f'{w:g}' for w in missing)}: not among the checked omegas")
    names = [os.path.basename(os.path.normpath(d)) for d in dirs]
    if len(set(names)) < len(names):  # the same run selected twice (e.g. two windows): name it by its parent too
        names = ["/".join(os.path.normpath(d).split(os.sep)[-2:]) for d in dirs]
    if len(set(names)) < len(names):  # the same folder twice: number them
        names = [f"{n} [{i + 1}]" for i, n in enumerate(names)]
    members, it = ({} if a.arm else None), iter(names)  # arm -> its runs' names, in order (a repeated arm adds)
    for arm in a.arm or ():
        members.setdefault(arm[0], []).extend(next(it) for _ in arm[1:])
    seeds = sorted({(tuple(s["selection_reset_seeds"]), tuple(s["heldout_reset_seeds"])) for s in sels})
    md = (f"Generated by `python {argv_line()}`\n\nRule: {sels[0]['rule']}.\n\n"
          + "".join(f"Selection reset seeds {', '.join(map(str, sel_s))}; held-out {', '.join(map(str, ho_s))}.\n\n"
                    for sel_s, ho_s in seeds) + table(sels, names, totals=not members))
    arms_md, arms = arms_table(dict(zip(names, sels)), members) if members else ("", None)
    if arms:
        md += "\nBy arm:\n\n" + arms_md
    bars = {r["criteria"]["min_progress"] for c in checks for r in c}  # the walk bar the checks were scored by
    if len(bars) > 1:
        raise CpgbenchError(f"the selections were checked with different walk bars ({sorted(bars)}): summarize "
                            f"them apart")
    fail_md, fail = failures(checks, sels, names, a.after, bars.pop() if bars else 500.0,
                              members, a.omegas)
    md += "\nWhy stage-1 cells miss the walk bar:\n\n" + fail_md
    os.makedirs(os.path.dirname(os.path.abspath(a.out)), exist_ok=True)
    atomic_write_text(a.out + ".md", md)
    # by arm, each run is named by its folder (its selection.json is there), not copied: a scoreboard spans many
    runs = {"runs": dict(zip(names, dirs)), "arms": arms} if arms else {
        "runs": dict(zip(names, sels)), "passes_heldout": sum(s["passes_heldout"] for s in sels), "of": len(sels)}
    atomic_write_json(a.out + ".json", {"command": argv_line(), **runs, "failure_modes": fail})
    print(md)


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
