#!/usr/bin/env python
"""The side-by-side reward and torque report: a CPG and learned policies over the same omegas and seeds,
through the shared evaluator; writes report.md, report.json and figures."""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _cli import load_controller, progress_bar, run  # noqa: E402


def main() -> None:
    from cpgbench.evaluator import evaluate, write_csv
    from cpgbench.executor import EXECUTORS, make_executor
    from cpgbench.io import repo_relative
    from cpgbench.report import build_report

    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--cpg", action="append", default=[])
    ap.add_argument("--checkpoint", action="append", default=[])
    ap.add_argument("--omegas", type=float, nargs="*", default=[10.0, 15.0, 20.0, 25.0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--executor", choices=EXECUTORS, default="local")
    ap.add_argument("--out", default="runs/report")
    a = ap.parse_args()
    if not a.cpg and not a.checkpoint:
        from cpgbench.errors import CpgbenchError

        raise CpgbenchError("give at least one --cpg FILE or --checkpoint FILE")
    # a learned policy is named by its folder (zoo/ant-cvae-clock -> ant-cvae-clock): variants repeat
    ctrls = [load_controller("cpg", p) for p in a.cpg] + [
        load_controller("learned", p, name=os.path.basename(os.path.dirname(os.path.abspath(p)))) for p in a.checkpoint]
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
    build_report(entries, a.out)
    print(open(os.path.join(a.out, "report.md")).read())


if __name__ == "__main__":
    run(main)
