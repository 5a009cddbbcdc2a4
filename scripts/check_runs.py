#!/usr/bin/env python
"""Score trained runs against issue 6's bar — walks at every walk omega, gait frequency follows omega, encoded
states turn at the cycle frequency — one row per checkpoint; writes check.json, check.md and each run's eval.csv.

  python scripts/check_runs.py --checkpoint runs/a/checkpoint.pt runs/b/checkpoint.pt --label a b --out DIR
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _cli import checkpoint_labels, default_omegas, load_controller, progress_bar, run  # noqa: E402


def _fmt(x: float, spec: str = ".0f") -> str:
    return "—" if x is None or x != x else format(x, spec)


def markdown(rows: list[dict], walk_omegas) -> str:
    head = (["run", "recipe", "form", "steps"] + [f"progress @{w:g}" for w in walk_omegas]
            + ["path m / abs net turn rad @" + ", ".join(f"{w:g}" for w in walk_omegas), "falls", "slope",
               "monotonic", "err vs cycle (trained / untrained)", "encoded w / cycle (trained)",
               "action-map corr with trained @" + ", ".join(f"{w:g}" for w in walk_omegas),
               "heading R2 from s_t - c_t @" + ", ".join(f"{w:g}" for w in walk_omegas),
               "mean progress, encoder conditioned on own omega / each trained omega",
               "walks", "modulates", "rotates"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        po, trk = r["per_omega"], r["tracking"]
        rot = "; ".join(f"{v['mean_angular_velocity']:.1f} / {v['cycle_omega']:.1f}" for v in r["rotation"].values())
        cells = ([r["label"], r["recipe"], r["oscillator"], f"{r['timesteps'] / 1e6:.2f}M"]
                 + [_fmt(po[w]["min_progress"]) for w in walk_omegas]
                 + ["; ".join(f"{_fmt(po[w].get('path_length'))} / {_fmt(po[w].get('abs_net_turn'), '.1f')}"
                              for w in walk_omegas),
                    str(sum(v["falls"] for v in po.values())), _fmt(trk["slope_vs_cycle"], ".2f"),
                    "yes" if trk["monotonic"] else "no",
                    f"{_fmt(100 * trk.get('rel_err_cycle_trained', float('nan')), '.1f')} % / "
                    f"{_fmt(100 * trk.get('rel_err_cycle_untrained', float('nan')), '.1f')} %",
                    rot or "—",
                    "; ".join("/".join(_fmt(c, ".2f") for c in r.get("gait_maps", {}).get(w, {}).values()) or "—"
                              for w in walk_omegas),
                    "; ".join(_fmt(r["heading"][w]["r2_from_latent"], ".2f") for w in walk_omegas)
                    if r.get("heading") else "—",
                    _swap_cell(r.get("swap"))]
                 + ["yes" if r[k] else "**no**" for k in ("walks", "modulates", "rotates")])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def _swap_cell(rows: list[dict] | None) -> str:
    if not rows:
        return "—"
    by = {}
    for x in rows:
        by.setdefault(x["omega"], []).append(f"{x['mean_progress']:.0f}")
    return "; ".join(f"@{w:g}: {' / '.join(v)}" for w, v in by.items())


def group_markdown(rows: list[dict], groups: list[str], walk_omegas) -> str:
    """One row per group (e.g. an ablation arm over its seeds): how many runs pass each bar, and means over runs
    of the per-omega worst-case progress, the slope and the observed omega at the lowest and highest walk omega."""
    lo, hi = min(walk_omegas), max(walk_omegas)
    head = (["group", "runs"] + [f"mean min-progress @{w:g}" for w in walk_omegas]
            + ["falls", "mean slope", f"mean observed omega @{lo:g} / @{hi:g}", "walks", "modulates", "rotates",
               "passes"])
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for g in dict.fromkeys(groups):
        rs = [r for r, k in zip(rows, groups) if k == g]
        mean = lambda f, rs=rs: float(np.nanmean([f(r) for r in rs]))  # noqa: E731
        cells = ([g, ", ".join(r["label"] for r in rs)]
                 + [_fmt(mean(lambda r, w=w: r["per_omega"][w]["min_progress"])) for w in walk_omegas]
                 + [str(sum(v["falls"] for r in rs for v in r["per_omega"].values())),
                    _fmt(mean(lambda r: r["tracking"]["slope_vs_cycle"]), ".2f"),
                    f"{_fmt(mean(lambda r: r['per_omega'][lo]['observed_omega']), '.1f')} / "
                    f"{_fmt(mean(lambda r: r['per_omega'][hi]['observed_omega']), '.1f')}"]
                 + [f"{sum(r[k] for r in rs)} / {len(rs)}" for k in ("walks", "modulates", "rotates", "passes")])
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def check_row(ctrl, path: str, label: str, omegas, seeds: int, crit, steps: int, ex, out: str,
              first_seed: int = 0, extra: dict | None = None) -> dict:
    """``learned.analysis.check_run`` of one checkpoint with a progress bar, its records written to
    OUT/eval_<label>.csv; the row names the run (label, checkpoint, recipe, form, steps, seed, ``extra``)."""
    from cpgbench.evaluator import write_csv
    from learned.analysis import check_run

    bar, cb = progress_bar(len(set(omegas) | set(crit.walk_omegas)) * seeds, f"check {label}")
    res = check_run(ctrl, omegas, seeds, crit, steps, executor=ex, progress=cb, first_seed=first_seed)
    bar.close()
    write_csv(res.pop("records"), os.path.join(out, f"eval_{label}.csv"))
    res.update(label=label, checkpoint=path, recipe=ctrl.cfg.recipe, oscillator=ctrl.cfg.oscillator,
               timesteps=ctrl.timesteps, seed=ctrl.cfg.seed, **(extra or {}))
    return res


def main() -> None:
    from cpgbench.errors import CpgbenchError
    from cpgbench.executor import EXECUTORS, make_executor
    from cpgbench.io import argv_line, atomic_write_json, atomic_write_text
    from learned.analysis import Criteria, conditioning_swap, heading_information

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--checkpoint", nargs="+", required=True)
    ap.add_argument("--label", nargs="*", default=None, help="one name per checkpoint (default: its folder)")
    ap.add_argument("--group", nargs="*", default=None,
                    help="one group name per checkpoint (e.g. an ablation arm): adds a per-group summary table")
    ap.add_argument("--omegas", type=float, nargs="*", default=default_omegas())
    ap.add_argument("--seeds", type=int, default=2, help="reset seeds per omega")
    ap.add_argument("--first-seed", type=int, default=0,
                    help="first reset seed (seeds FIRST .. FIRST+SEEDS-1): past the seeds a checkpoint was chosen "
                         "on, a held-out check")
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--min-progress", type=float, default=Criteria.min_progress)
    ap.add_argument("--min-slope", type=float, default=Criteria.min_slope)
    ap.add_argument("--heading", action="store_true",
                    help="clock recipe: also measure how much of the heading the policy's latent input carries "
                         "(learned.analysis.heading_information, 2 reset seeds per walk omega)")
    ap.add_argument("--swap", action="store_true",
                    help="clock recipe: also evaluate each untrained walk omega with the encoder conditioned on each "
                         "trained omega, the clock at the episode's own (learned.analysis.conditioning_swap)")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--executor", choices=EXECUTORS, default="local")
    ap.add_argument("--out", required=True)
    a = ap.parse_args()
    labels = checkpoint_labels(a.checkpoint, a.label, a.group)
    if a.first_seed < 0:
        raise CpgbenchError(f"--first-seed must be >= 0, got {a.first_seed}")
    reset_seeds = range(a.first_seed, a.first_seed + a.seeds)
    crit = Criteria(min_progress=a.min_progress, min_slope=a.min_slope)
    ctrls = [load_controller("learned", p) for p in a.checkpoint]  # fail on a bad file before any work
    os.makedirs(a.out, exist_ok=True)
    rows = []
    with make_executor(a.executor, a.workers) as ex:
        for label, path, ctrl in zip(labels, a.checkpoint, ctrls):
            res = check_row(ctrl, path, label, a.omegas, a.seeds, crit, a.steps, ex, a.out, a.first_seed)
            if a.heading and ctrl.cfg.recipe == "clock" and ctrl.agent.rep is not None:
                res["heading"] = {w: heading_information(ctrl, w, a.steps) for w in crit.walk_omegas}
            if (a.swap and ctrl.cfg.recipe == "clock" and ctrl.agent.rep is not None
                    and not ctrl.cfg.policy_omega_fixed):  # a fixed policy omega: no conditioning to swap
                untrained = [w for w in crit.walk_omegas if w not in ctrl.trained_omegas]
                res["swap"] = conditioning_swap(ctrl, untrained, reset_seeds, a.steps, executor=ex)
            rows.append(res)
            print(f"{label}: walks={res['walks']} modulates={res['modulates']} rotates={res['rotates']} "
                  f"slope={res['tracking']['slope_vs_cycle']:.3f}")
    md = markdown(rows, crit.walk_omegas)
    if a.group:
        md = group_markdown(rows, a.group, crit.walk_omegas) + "\n" + md
        for r, g in zip(rows, a.group):
            r["group"] = g
    atomic_write_json(os.path.join(a.out, "check.json"), {"command": argv_line(), "runs": rows})
    atomic_write_text(os.path.join(a.out, "check.md"),
                      f"Generated by `python {argv_line()}`\n\nprogress: minimum over {a.seeds} reset seeds "
                      f"({reset_seeds[0]}-{reset_seeds[-1]}) "
                      f"per omega, {a.steps} steps; action-map corr: correlation of the policy's mean action per "
                      "clock-phase bin at that omega (reset seed 0, steps 100-600) with its map at each trained omega "
                      "(1 = one gait shape at both); heading R2: share of the variance of sin(angle to target) that "
                      "an affine read-out recovers from the policy's latent input s_t - c_t (2 reset seeds; from the "
                      "observation it is 1); encoder conditioned on: mean progress at an untrained omega with the "
                      "encoder fed that omega (the policy as trained) / each trained omega instead, the clock at the "
                      "episode's own (`--swap`)\n\n" + md)
    print(md)


if __name__ == "__main__":
    run(main)
