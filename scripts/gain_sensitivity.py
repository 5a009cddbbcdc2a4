#!/usr/bin/env python
"""Gain sensitivity (thesis Fig. 4.5): sweep the CPG's position_gain (and, with --checkpoint, a learned
policy's torque scale) relative to its optimized value; writes sensitivity.csv, sensitivity.png, summary.json."""

from __future__ import annotations

import argparse
import os

from cpgbench_scripts._cli import (
    CommandParser,
    HelpFormatter,
    add_episode_flags,
    entry_name,
    load_controller,
    progress_bar,
    run,
)

DEFAULT_CPG = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "zoo", "cpg-thesis", "cpg.json")


def make_parser() -> argparse.ArgumentParser:
    from cpgbench.sensitivity import default_scales

    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--cpg", default=None, help="the CPG's cpg.json (default: this checkout's zoo/cpg-thesis)")
    ap.add_argument("--checkpoint", default=None, help="also sweep a learned policy's torque scale")
    ap.add_argument("--scales", type=float, nargs="*", default=default_scales(),
                    help="multiples of the optimized position gain (and of the learned policy's torque scale)")
    add_episode_flags(ap, [10.0, 15.0, 20.0, 25.0], seeds=3)
    ap.add_argument("--quick", action="store_true", help="3 scales, 1 omega, 1 seed, 300 steps")
    ap.add_argument("--out", default="runs/sensitivity", help="the study's folder")
    ap.add_argument("--replot", action="store_true", help="redraw sensitivity.png from OUT/sensitivity.csv")
    return ap


def _stored_sweep(path: str, out: str) -> list[dict]:
    """``--replot``'s records: ``path``'s rows, or a one-line error when it is missing, unreadable, empty or
    lacks a column the plot needs (or holds a non-number in one)."""
    import csv

    from cpgbench.errors import CpgbenchError
    from cpgbench.evaluator import read_csv
    from cpgbench.schema import is_number

    if not os.path.isfile(path):
        raise CpgbenchError(f"--replot: no {path} to redraw (run the study into {out} first, without --replot)")
    try:
        recs = read_csv(path)
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise CpgbenchError(f"--replot: {path} cannot be read ({type(exc).__name__})") from None
    need = ("controller", "omega", "gain_scale", "relative_progress", "mean_abs_torque")
    if not recs:
        raise CpgbenchError(f"--replot: {path} holds no rows")
    lacks = [c for c in need if c not in recs[0]]
    if lacks:
        raise CpgbenchError(f"--replot: {path} is not a sensitivity CSV (no column {', '.join(lacks)})")
    for i, r in enumerate(recs):
        bad = [c for c in need[1:] if not is_number(r[c])]
        if bad:
            raise CpgbenchError(f"--replot: {path} row {i + 1}: {bad[0]} must be a number, got {r[bad[0]]!r}")
    return recs


def main(argv: list[str] | None = None) -> None:
    from cpgbench import plots
    from cpgbench.evaluator import write_csv
    from cpgbench.executor import make_executor
    from cpgbench.io import atomic_write_json, provenance, repo_relative
    from cpgbench.sensitivity import summarize, sweep

    a = make_parser().parse_args(argv)
    if a.replot:
        recs = _stored_sweep(os.path.join(a.out, "sensitivity.csv"), a.out)
        groups: dict = {}
        for r in recs:
            groups.setdefault(r["controller"], []).append(r)
        plots.sensitivity_plot(groups, os.path.join(a.out, "sensitivity.png"))
        print(f"wrote {a.out}/sensitivity.png")
        return
    if a.quick:
        a.scales, a.omegas, a.seeds, a.steps = [0.3, 1.0, 3.0], a.omegas[:1], 1, 300
    ctrls = [load_controller("cpg", a.cpg or os.path.normpath(DEFAULT_CPG))]
    if a.checkpoint:
        ctrls.append(load_controller("learned", a.checkpoint, env_id=ctrls[0].env_id, name=entry_name(a.checkpoint)))
    os.makedirs(a.out, exist_ok=True)
    groups, all_recs, summary = {}, [], {"provenance": provenance(), "controllers": {}}
    with make_executor(a.executor, a.workers) as ex:
        for c in ctrls:
            bar, cb = progress_bar(len(a.scales) * len(a.omegas) * a.seeds, f"sweep {c.name}")
            recs = sweep(c, a.scales, a.omegas, range(a.seeds), a.steps, executor=ex, progress=cb)
            bar.close()
            groups[c.name] = recs
            all_recs += recs
            describe = c.describe()
            if "file" in describe:  # stored relative to the repository: the summary names it on any checkout
                describe["file"] = repo_relative(describe["file"])
            summary["controllers"][c.name] = {"describe": describe, "gain_kind": recs[0]["gain_kind"],
                                              "by_omega": summarize(recs)}
    write_csv(all_recs, os.path.join(a.out, "sensitivity.csv"),
              extra_columns=("gain_kind", "gain_scale", "torque_limit", "relative_progress"))
    plots.sensitivity_plot(groups, os.path.join(a.out, "sensitivity.png"))
    atomic_write_json(os.path.join(a.out, "summary.json"), summary)
    for name, s in summary["controllers"].items():
        print(f"{name} ({s['gain_kind']}):")
        for w, d in s["by_omega"].items():
            lo, hi = d["scales_keeping_80pct"]
            print(f"  omega {w}: relative progress {d['relative_progress_min']:.2f}..{d['relative_progress_max']:.2f}"
                  f" over the sweep; >= 80 % for scales {lo:g}..{hi:g}")
    print(f"wrote {a.out}/sensitivity.csv, sensitivity.png, summary.json")


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
