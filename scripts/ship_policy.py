#!/usr/bin/env python
"""Ship a trained policy into zoo/NAME: the exported checkpoint (no optimizer state), config, progress.csv,
curve.png and provenance.json (command, seed, steps, wall time, git commit, env-steps/s, final training return
and the evaluation's numbers).  Run scripts/evaluate.py on zoo/NAME/checkpoint.pt --out zoo/NAME/eval first."""

from __future__ import annotations

import argparse
import os
import shutil

from cpgbench_scripts._cli import CommandParser, HelpFormatter, run


def make_parser() -> argparse.ArgumentParser:

    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--run", required=True, help="the training run's --out folder")
    ap.add_argument("--checkpoint", default=None,
                    help="the checkpoint to ship (default RUN/checkpoint.pt, the last; e.g. the one "
                         "select_checkpoint.py chose from RUN/checkpoints/)")
    ap.add_argument("--name", required=True, help="the zoo entry's name (its folder in --zoo)")
    ap.add_argument("--zoo", default=None, help="the zoo folder (default: this checkout's zoo/)")
    ap.add_argument("--note", default="", help="a sentence for the entry's provenance")
    return ap


def main(argv: list[str] | None = None) -> None:
    import json

    from cpgbench.errors import CpgbenchError
    from cpgbench.evaluator import read_csv
    from cpgbench.io import atomic_write_json
    from learned.checkpoint import export_checkpoint
    from learned.config import TrainConfig
    from learned.trainer import plot_progress

    a = make_parser().parse_args(argv)
    dst = os.path.join(a.zoo or os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "zoo"), a.name)
    os.makedirs(dst, exist_ok=True)
    ck = export_checkpoint(a.checkpoint or os.path.join(a.run, "checkpoint.pt"), os.path.join(dst, "checkpoint.pt"))
    log = os.path.join(a.run, "progress.csv")
    if not os.path.exists(log):
        raise CpgbenchError(f"no progress.csv in {a.run}: ship a training run's --out folder")
    shutil.copy(log, os.path.join(dst, "progress.csv"))
    if os.path.exists(os.path.join(a.run, "curve.png")):
        shutil.copy(os.path.join(a.run, "curve.png"), os.path.join(dst, "curve.png"))
    else:  # a run stopped before its end has no curve yet: drawn from its log
        plot_progress(read_csv(log), TrainConfig.from_dict(ck["config"]), os.path.join(dst, "curve.png"))
    with open(os.path.join(dst, "config.json"), "w") as f:
        json.dump(ck["config"], f, indent=2)
    ev = os.path.join(dst, "eval", "eval.csv")
    recs = read_csv(ev) if os.path.exists(ev) else []
    rets = [r for r, _, _ in ck.get("ep_stats", [])]
    prov = {**ck["provenance"], "timesteps": ck["timesteps"], "seed": ck["config"]["seed"],
            "final_training_return_last100": sum(rets) / len(rets) if rets else None, "note": a.note}
    if recs:
        per_omega = {}
        for r in recs:
            per_omega.setdefault(r["omega"], []).append(r["progress_return"] / r["steps"])
        prov["min_progress_per_step"] = min(sum(v) / len(v) for v in per_omega.values())
        prov["walks"] = all(not r["fell"] for r in recs) and prov["min_progress_per_step"] > 0.5
        prov["evaluation"] = "eval/eval.csv (scripts/evaluate.py, see eval/summary.json)"
        summ = os.path.join(dst, "eval", "summary.json")
        if os.path.exists(summ):
            trk = json.load(open(summ))["tracking"]
            prov["tracking"] = trk
            # modulating means following omega over a trained range: a single-omega run makes no such claim
            cfg = ck["config"]
            several = bool(cfg.get("omega_range")) or len(cfg.get("omegas") or ()) > 1
            prov["modulates"] = (several and bool(trk.get("monotonic"))
                                 and (trk.get("slope_vs_cycle") or 0) >= 0.5)
    atomic_write_json(os.path.join(dst, "provenance.json"), prov)
    print(json.dumps(prov, indent=2))


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
