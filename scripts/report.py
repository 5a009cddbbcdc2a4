#!/usr/bin/env python
"""The side-by-side reward and torque report: a CPG and learned policies over the same omegas and seeds,
through the shared evaluator; writes report.md, report.json and figures.  --rebuild writes them again from a
report folder's stored files, without simulating; --rebuild --redraw-gaits also runs again the few episodes its
gait diagrams show, and redraws them."""

from __future__ import annotations

import argparse
import os

from cpgbench_scripts._cli import (
    CommandParser,
    HelpFormatter,
    add_episode_flags,
    add_video_flags,
    check_video_flags,
    entry_name,
    load_controller,
    progress_bar,
    record_videos,
    run,
)


def make_parser() -> argparse.ArgumentParser:
    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--cpgs", nargs="+", action="extend", default=[], metavar="FILE", help="CPGs' cpg.json files")
    ap.add_argument("--checkpoints", nargs="+", action="extend", default=[], metavar="FILE",
                    help="learned policies' checkpoint.pt files (each named by its folder)")
    add_episode_flags(ap, [10.0, 15.0, 20.0, 25.0], seeds=3)
    ap.add_argument("--out", default="runs/report", help="the report's folder")
    add_video_flags(ap)
    ap.add_argument("--rebuild", action="store_true",
                    help="write report.md, report.json and the figures in --out again from its eval_NAME.csv files "
                         "and report.json, without simulating (the gait diagrams need per-step traces the CSVs "
                         "lack: those already in --out are kept, unless --redraw-gaits)")
    ap.add_argument("--redraw-gaits", action="store_true",
                    help="with --rebuild: redraw the gait diagrams too, simulating the episodes they show (one per "
                         "controller at its lowest and at its highest omega, first reset seed) again, with the stored "
                         "evaluation's reset seed, steps and env settings, on --executor / --workers; each "
                         "controller is loaded from the file report.json names, and each episode's progress return "
                         "must match its eval_NAME.csv row (within 1e-6 relative), else an error")
    return ap


def stored_controller(name: str, entry: dict):
    """The controller a stored report evaluated as ``name``, loaded again from the file its report.json entry
    names (a cpg.json or a checkpoint.pt; relative to the repository, as the report stores it)."""
    from cpgbench.errors import CpgbenchError
    from cpgbench.io import ROOT

    f = entry["describe"].get("file")
    kind = {".json": "cpg", ".pt": "learned"}.get(os.path.splitext(f)[1]) if isinstance(f, str) else None
    if kind is None:
        raise CpgbenchError(f"{name}: its report.json entry names no cpg.json or checkpoint.pt file ({f!r}), so "
                            "--redraw-gaits cannot run it again")
    path = f if os.path.isabs(f) or not os.path.exists(os.path.join(ROOT, f)) else os.path.join(ROOT, f)
    return load_controller(kind, path, env_id=entry["records"][0]["env"])  # named `name` by the rebuild


def rebuild(a: argparse.Namespace) -> None:
    from cpgbench.errors import CpgbenchError
    from cpgbench.report import rebuild_report

    if a.cpgs or a.checkpoints or a.video:
        raise CpgbenchError("--rebuild reads its controllers from --out's report.json: give no --cpgs, "
                            "--checkpoints or --video")
    if not a.redraw_gaits:
        rebuild_report(a.out)  # what could not be redrawn is said at the end of report.md
    else:
        from cpgbench.executor import make_executor

        with make_executor(a.executor, a.workers) as ex:
            bar, cb = progress_bar(None, "redraw gaits")  # episodes run again: 2 per controller (1 at one omega)
            try:
                rebuild_report(a.out, load=stored_controller, executor=ex, progress=cb)
            finally:
                bar.close()
    print(open(os.path.join(a.out, "report.md")).read())


def main(argv: list[str] | None = None) -> None:
    from cpgbench.evaluator import evaluate, write_csv
    from cpgbench.executor import make_executor
    from cpgbench.io import provenance, repo_relative
    from cpgbench.report import build_report, library_versions

    a = make_parser().parse_args(argv)
    if a.redraw_gaits and not a.rebuild:
        from cpgbench.errors import CpgbenchError

        raise CpgbenchError("--redraw-gaits goes with --rebuild (a run with --cpgs / --checkpoints draws the gait "
                            "diagrams anyway)")
    if a.rebuild:
        return rebuild(a)
    check_video_flags(a)
    if not a.cpgs and not a.checkpoints:
        from cpgbench.errors import CpgbenchError

        raise CpgbenchError("give at least one --cpgs FILE or --checkpoints FILE")
    ctrls = [load_controller("cpg", p) for p in a.cpgs] + [
        load_controller("learned", p, name=entry_name(p)) for p in a.checkpoints]
    # taken before anything is written: the report's own files in a tracked --out would mark the commit dirty
    prov = provenance(libraries=library_versions(), executor=a.executor, workers=a.workers)
    names = {}
    for c in ctrls:
        base, k = c.name, 2
        while c.name in names:
            c.name = f"{base}-{k}"
            k += 1
        names[c.name] = c
    entries = {}
    os.makedirs(a.out, exist_ok=True)
    with make_executor(a.executor, a.workers) as ex:
        for c in ctrls:
            bar, cb = progress_bar(len(a.omegas) * a.seeds, f"report {c.name}")
            recs = evaluate(c, a.omegas, range(a.seeds), a.steps, executor=ex, keep_trace=True, progress=cb)
            bar.close()
            trained = tuple(getattr(c, "trained_omegas", ()))
            in_range = getattr(c, "in_training_range", None)
            for r in recs:
                if in_range is not None and not in_range(r["omega"]):
                    r["flag"] = "outside training range"
                elif trained and r["omega"] not in trained:
                    r["flag"] = "untrained omega"
            describe = c.describe()
            if "file" in describe:  # stored relative to the repository: the report names it on any checkout
                describe["file"] = repo_relative(describe["file"])
            entries[c.name] = {"describe": describe, "records": recs, "trained": trained, "control": c.control}
            write_csv(recs, os.path.join(a.out, f"eval_{c.name}.csv"))
    build_report(entries, a.out, provenance=prov)
    videos = record_videos(ctrls, a, a.out)
    print(open(os.path.join(a.out, "report.md")).read())
    for v in videos:
        print(f"wrote {v}")


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
