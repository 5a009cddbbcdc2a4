#!/usr/bin/env python
"""Evaluate a CPG or a learned policy over omega x seeds with the shared evaluator; writes eval.csv,
frequency.png (thesis Fig. 4.2 / 4.4) and gait diagrams at the lowest and highest omega."""

from __future__ import annotations

import argparse
import os
import sys

from cpgbench_scripts._cli import (
    CommandParser,
    HelpFormatter,
    add_episode_flags,
    add_video_flags,
    check_video_flags,
    default_omegas,
    load_controller,
    progress_bar,
    record_videos,
    run,
)


def make_parser() -> argparse.ArgumentParser:
    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--controller", choices=["cpg", "learned"], required=True, help="which kind of file follows")
    ap.add_argument("--cpg", default=None, help="with --controller cpg: the cpg.json")
    ap.add_argument("--checkpoint", default=None, help="with --controller learned: the checkpoint.pt")
    add_episode_flags(ap, default_omegas(), seeds=3)
    ap.add_argument("--out", required=True, help="the evaluation's folder")
    add_video_flags(ap)
    return ap


def main(argv: list[str] | None = None) -> None:
    from cpgbench.io import check_writable_folder, run_lock

    a = make_parser().parse_args(argv)
    check_video_flags(a)
    ctrl = load_controller(a.controller, a.cpg if a.controller == "cpg" else a.checkpoint)
    trained = set(getattr(ctrl, "trained_omegas", ()))
    in_range = getattr(ctrl, "in_training_range", None)  # learned policies know their p(omega)'s support
    if in_range is None:
        lo, hi = (min(trained), max(trained)) if trained else (-float("inf"), float("inf"))
        in_range = lambda w: lo <= w <= hi  # noqa: E731
    outside = [w for w in a.omegas if not in_range(w)]
    if outside:
        print(f"warning: omega {', '.join(f'{w:g}' for w in outside)} lies outside what {ctrl.name} was trained / "
              "optimized on; those rows are marked extrapolated", file=sys.stderr, flush=True)
    check_writable_folder(a.out)
    with run_lock(a.out):  # one evaluation per folder: a second one into it is refused while this one runs
        _evaluate(a, ctrl, trained, in_range)


def _evaluate(a: argparse.Namespace, ctrl, trained: set, in_range) -> None:
    """The episodes and every file they give, into ``a.out`` (held by this process)."""
    from cpgbench import plots
    from cpgbench.evaluator import evaluate, write_csv
    from cpgbench.executor import make_executor
    from cpgbench.io import atomic_write_json
    from cpgbench.stats import tracking

    n = len(a.omegas) * a.seeds
    bar, cb = progress_bar(n, f"evaluate {ctrl.name}")
    with make_executor(a.executor, a.workers) as ex:
        recs = evaluate(ctrl, a.omegas, range(a.seeds), a.steps, executor=ex, keep_trace=True, progress=cb)
    bar.close()
    cont = getattr(getattr(ctrl, "cfg", None), "omega_range", None) is not None
    for r in recs:
        r["trained_omega"] = r["omega"] in trained or (cont and in_range(r["omega"]))
        r["extrapolated"] = not in_range(r["omega"])
    write_csv(recs, os.path.join(a.out, "eval.csv"), extra_columns=("trained_omega", "extrapolated"))
    plots.frequency_plot(recs, os.path.join(a.out, "frequency.png"), f"{ctrl.name} on {ctrl.env_id}",
                         trained=sorted(trained))
    for w in (min(a.omegas), max(a.omegas)):
        rec = next(r for r in recs if r["omega"] == w)
        plots.gait_diagram(rec["trace"], os.path.join(a.out, f"gait_omega{w:g}.png"),
                           f"{ctrl.name}, omega={w:g}: footfalls (seed {rec['seed']})")
    summary = {"controller": ctrl.describe(), "tracking": tracking(recs, sorted(trained))}
    atomic_write_json(os.path.join(a.out, "summary.json"), summary)
    print(f"{'omega':>6} {'cycle':>7} {'observed':>9} {'rel.err':>8} {'progress':>9} {'|tau|':>7}  note")
    for w in a.omegas:
        rs = [r for r in recs if r["omega"] == w]
        cyc = rs[0]["cycle_omega"]
        obs = sum(r["observed_omega"] for r in rs) / len(rs)
        prog = sum(r["progress_return"] for r in rs) / len(rs)
        tau = sum(r["mean_abs_torque"] for r in rs) / len(rs)
        note = "trained" if rs[0]["trained_omega"] else ("extrapolated" if rs[0]["extrapolated"] else "untrained")
        falls = sum(r["fell"] for r in rs)
        print(f"{w:6.1f} {cyc:7.2f} {obs:9.2f} {abs(obs - cyc) / cyc:8.1%} {prog:9.1f} {tau:7.1f}  {note}"
              + (f", {falls} fell" if falls else ""))
    print(f"tracking: {summary['tracking']}")
    videos = record_videos([ctrl], a, a.out)
    print(f"wrote {a.out}/eval.csv, frequency.png, gait_*.png, summary.json" + "".join(f", {v}" for v in videos))


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
