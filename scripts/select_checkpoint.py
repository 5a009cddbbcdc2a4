#!/usr/bin/env python
"""Choose one of a run's kept checkpoints (``train_learned.py --keep-every``) by the family check on the selection
reset seeds, then check the choice on held-out reset seeds: only the held-out verdict counts.  Writes, in OUT:
candidates/<label>.json (one per candidate, reused by --resume), check.json (the candidates' check rows, the
format of check_runs.py), heldout.json, selection.json / selection.md (the rule, the table, the choice, the
held-out verdict), selection.png and each check's eval CSV.  With ``--stages K`` the candidates that pass on
one stage's reset seeds are checked on the next stage's, and the rule looks at every stage (default 2 stages).

  python scripts/select_checkpoint.py --run runs/a --out runs/select-a     # the last 6 kept checkpoints
  python scripts/select_checkpoint.py --checkpoints runs/a/checkpoints/step-*.pt --name a --out runs/select-a
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from cpgbench_scripts._cli import CommandParser, HelpFormatter, add_episode_flags, default_omegas, load_controller, run


def _checked(ctrl, path: str, label: str, a, crit, first_seed: int, seeds: int, ex, out: str) -> dict:
    """The check row of one checkpoint on reset seeds first_seed .. first_seed + seeds - 1, cached as
    OUT/candidates/<label>.json (reused by --resume when it is of the same file, bytes included, reset seeds,
    omegas, episode length and criteria, and was made by the same checking code)."""
    from dataclasses import asdict

    from cpgbench.io import atomic_write_json
    from learned.analysis import row_from_json
    from learned.checks import check_row, checker_fingerprint, file_sha256

    cache = os.path.join(out, "candidates", f"{label}.json")
    row = None
    if a.resume and os.path.exists(cache):
        try:
            with open(cache) as f:
                row = json.load(f)
        except (OSError, ValueError) as exc:  # a cache only: checked again, nothing is lost
            print(f"warning: {cache} is damaged ({type(exc).__name__}); checking {label} again", file=sys.stderr)
    made = {"checkpoint_sha256": file_sha256(path), "checker": checker_fingerprint()}
    if isinstance(row, dict):
        want = json.loads(json.dumps([path, first_seed, seeds, list(a.omegas), a.steps, asdict(crit)]))  # as stored
        if [row.get(k) for k in ("checkpoint", "first_seed", "seeds", "omegas", "steps", "criteria")] == want:
            if all(row.get(k) == v for k, v in made.items()):
                print(f"{label}: reused {cache}")
                return row_from_json(row)
            print(f"{label}: {cache} was made from another checkpoint file or checking code; checking again")
    res = check_row(ctrl, path, label, a.omegas, seeds, crit, a.steps, ex, out, first_seed,
                    {"first_seed": first_seed, "seeds": seeds, "omegas": list(a.omegas), "steps": a.steps, **made})
    atomic_write_json(cache, res)
    return res


def make_parser() -> argparse.ArgumentParser:
    from learned.analysis import Criteria
    from learned.selection import DEFAULT_CANDIDATES

    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--run", default=None, help="a run folder: the candidates are its last --last kept checkpoints "
                                                 "(a screened run's folder, train_learned.py --screen: those of "
                                                 "the attempt trained to the end)")
    src.add_argument("--checkpoints", nargs="+", action="extend", metavar="FILE",
                     help="the candidates (any order; sorted by steps)")
    ap.add_argument("--last", type=int, default=DEFAULT_CANDIDATES,
                    help="with --run: how many of the last kept checkpoints are candidates")
    ap.add_argument("--name", default=None, help="the run's name, prefix of each candidate's label "
                                                 "(default: the folder above checkpoints/; for a screened run, "
                                                 "<its folder>-seed<k>)")
    add_episode_flags(ap, default_omegas(), seeds=2)  # --seeds: the selection reset seeds of each stage
    ap.add_argument("--stages", type=int, default=2,
                    help="selection stages of SEEDS reset seeds each: stage k checks, on reset seeds k*SEEDS .. "
                         "(k+1)*SEEDS-1, the candidates that passed every earlier stage; the rule then looks at "
                         "all of them (2: reset seeds 0 .. 2*SEEDS-1, the default procedure; 1: choose on "
                         "the first stage alone)")
    ap.add_argument("--heldout-first-seed", type=int, default=None,
                    help="first held-out reset seed (default: SEEDS*STAGES, the first one not used for the choice)")
    ap.add_argument("--heldout-seeds", type=int, default=None, help="held-out reset seeds per omega (default SEEDS)")
    ap.add_argument("--min-progress", type=float, default=Criteria.min_progress,
                    help="walks: progress return per episode at least this")
    ap.add_argument("--min-slope", type=float, default=Criteria.min_slope,
                    help="modulates: observed gait frequency against the cycle frequency, slope at least this")
    ap.add_argument("--resume", action="store_true", help="reuse the candidate checks already in OUT/candidates")
    ap.add_argument("--candidates-only", action="store_true",
                    help="check the candidates (into OUT/candidates) and stop: no choice yet, e.g. while the run "
                         "still trains; a later --resume reuses them")
    ap.add_argument("--out", required=True, help="the selection's folder")
    return ap


def main(argv: list[str] | None = None) -> None:
    from cpgbench.errors import CpgbenchError
    from cpgbench.io import check_writable_folder, run_lock
    from learned.analysis import Criteria
    from learned.screen import is_screened, screened_attempt
    from learned.selection import kept_candidates

    a = make_parser().parse_args(argv)
    n_sel = a.seeds * a.stages  # selection reset seeds 0 .. n_sel - 1
    h_first = n_sel if a.heldout_first_seed is None else a.heldout_first_seed
    h_seeds = a.seeds if a.heldout_seeds is None else a.heldout_seeds
    if a.seeds < 1 or h_seeds < 1 or a.stages < 1:
        raise CpgbenchError(f"--seeds, --heldout-seeds and --stages must be >= 1, got {a.seeds}, {h_seeds} and "
                            f"{a.stages}")
    if h_first < n_sel:
        raise CpgbenchError(f"--heldout-first-seed {h_first} overlaps the selection reset seeds 0-{n_sel - 1}")
    crit = Criteria(min_progress=a.min_progress, min_slope=a.min_slope)
    if a.run is not None:
        run_dir = a.run
        if is_screened(a.run):  # the attempt trained to the end, named by the run and its seed
            run_dir, screened_name = screened_attempt(a.run, finished=not a.candidates_only)
            a.name = a.name or screened_name
        a.checkpoints = kept_candidates(run_dir, a.last)
    ctrls = sorted(((load_controller("learned", p), p) for p in a.checkpoints),  # a bad file fails before any work
                   key=lambda cp: cp[0].timesteps)
    name = a.name or os.path.basename(os.path.dirname(os.path.dirname(os.path.abspath(a.checkpoints[0]))))
    labels = [f"{name}-{c.timesteps / 1e6:.3f}M" for c, _ in ctrls]
    if len(set(labels)) != len(labels):
        raise CpgbenchError("two candidates have the same number of training steps")
    check_writable_folder(a.out)
    with run_lock(a.out):  # one selection per folder: a second one into it is refused while this one runs
        _select(a, ctrls, labels, name, crit, n_sel, h_first, h_seeds)


def _select(a: argparse.Namespace, ctrls: list, labels: list[str], name: str, crit, n_sel: int, h_first: int,
            h_seeds: int) -> None:
    """The checks, the choice and every file they give, into ``a.out`` (held by this process)."""
    from cpgbench.executor import make_executor
    from cpgbench.io import argv_line, atomic_write_json, atomic_write_text
    from learned.checks import markdown
    from learned.selection import RULE, choose, merge_stages, selection_plot, summary_row

    os.makedirs(os.path.join(a.out, "candidates"), exist_ok=True)
    with make_executor(a.executor, a.workers) as ex:
        stages = [[_checked(c, p, lab, a, crit, 0, a.seeds, ex, a.out) for (c, p), lab in zip(ctrls, labels)]]
        if a.candidates_only:
            print(f"checked {len(stages[0])} candidates into {os.path.join(a.out, 'candidates')}")
            return
        for k in range(1, a.stages):  # the candidates that passed the last stage, so every earlier one
            stages.append([_checked(c, p, f"{lab}-r{k * a.seeds}", a, crit, k * a.seeds, a.seeds, ex, a.out)
                           if stages[-1][j] is not None and stages[-1][j]["passes"] else None
                           for j, ((c, p), lab) in enumerate(zip(ctrls, labels))])
        rows = [merge_stages([st[j] for st in stages]) for j in range(len(ctrls))]
        i = choose(rows, crit.walk_omegas)
        held = None
        if i is not None:
            c, p = ctrls[i]
            held = _checked(c, p, f"{labels[i]}-ho", a, crit, h_first, h_seeds, ex, a.out)
    cands = [summary_row(r, crit.walk_omegas) for r in rows]
    held_s = summary_row(held, crit.walk_omegas) if held else None
    sel = {"command": argv_line(), "rule": RULE, "selection_reset_seeds": list(range(n_sel)),
           "stages": a.stages,
           "heldout_reset_seeds": list(range(h_first, h_first + h_seeds)), "candidates": cands,
           "chosen": None if i is None else labels[i], "heldout": held_s,
           "passes_heldout": bool(held_s and held_s["passes"]),
           "configs": {lab: c.cfg.to_dict() for (c, _), lab in zip(ctrls, labels)}}  # each candidate's TrainConfig
    checked = [r for st in stages for r in st if r is not None]  # every check row, one label each
    atomic_write_json(os.path.join(a.out, "check.json"), {"command": sel["command"], "runs": checked})
    atomic_write_json(os.path.join(a.out, "heldout.json"), {"command": sel["command"], "runs": [held] if held else []})
    atomic_write_json(os.path.join(a.out, "selection.json"), sel)
    span = lambda f, n: f"{f}" if n == 1 else f"{f}-{f + n - 1}"  # noqa: E731
    verdict = ("no candidate passes on the selection reset seeds: nothing chosen" if i is None else
               f"chosen: **{labels[i]}**; on held-out reset seeds {span(h_first, h_seeds)} it "
               f"{'**passes**' if held_s['passes'] else '**fails**'} (worst-case progress "
               + " / ".join(f"{v:.0f}" for v in held_s["min_progress"].values())
               + f", slope {held_s['slope']:.2f})")
    md = (f"Generated by `python {sel['command']}`\n\nRule: {RULE}.\n\n"
          + "".join(f"Selection stage {k + 1} (reset seeds {span(k * a.seeds, a.seeds)}"
                    + ("" if k == 0 else ", the candidates that passed every earlier stage") + "):\n\n"
                    + markdown([r for r in st if r is not None], crit.walk_omegas) + "\n"
                    for k, st in enumerate(stages))
          + f"{verdict}\n"
          + (f"\nHeld-out check:\n\n{markdown([held], crit.walk_omegas)}" if held else ""))
    atomic_write_text(os.path.join(a.out, "selection.md"), md)
    short = ("nothing passes on the selection reset seeds" if i is None else
             f"chosen {labels[i]}: {'passes' if held_s['passes'] else 'fails'} on held-out reset seeds")
    selection_plot(cands, i, held_s, os.path.join(a.out, "selection.png"), f"{name}\n{short}", crit.min_progress)
    print(md)


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
