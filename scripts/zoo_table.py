#!/usr/bin/env python
"""The zoo's results table, computed from what each zoo/<name>/ holds (config, provenance, eval/eval.csv,
eval/summary.json) — nothing typed by hand.  Prints it, and with --write replaces the table between the
``<!-- zoo-table -->`` markers of zoo/README.md; with --check exits 1 when zoo/README.md's table is not the one
computed now.

  python scripts/zoo_table.py --write
  python scripts/zoo_table.py --check
"""

from __future__ import annotations

import argparse
import json
import os
import sys

from cpgbench_scripts._cli import CommandParser, HelpFormatter, run

ZOO = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "zoo")
BEGIN, END = "<!-- zoo-table -->", "<!-- /zoo-table -->"
HEAD = ["name", "controller", "env", "p(omega)", "form", "budget", "training return", "eval progress min / mean",
        "falls", "slope vs cycle", "err vs cycle: trained / untrained", "err vs omega: trained / untrained",
        "mean abs torque", "encoded pairs' angular velocity / cycle @10; @25"]


def _pct(x) -> str:
    return "—" if x is None else f"{100 * x:.1f} %"


def _errs(trk: dict, vs: str, continuous: bool) -> str:
    if continuous:
        return f"{_pct(trk.get(f'rel_err_{vs}_untrained'))} (all in the range)"
    return f"{_pct(trk.get(f'rel_err_{vs}_trained'))} / {_pct(trk.get(f'rel_err_{vs}_untrained'))}"


def _p_omega(cfg: dict) -> str:
    if cfg.get("omega_range"):
        lo, hi = cfg["omega_range"]
        return f"U({lo:g}, {hi:g})"
    return "{" + ", ".join(f"{w:g}" for w in cfg.get("omegas", ())) + "}" if cfg.get("omegas") else "—"


def _rotation(d: str) -> str:
    """Mean and range over pairs of the encoded states' angular velocity vs the cycle's, from encoded/."""
    cells = []
    for w in (10, 25):
        f = os.path.join(d, "encoded", f"encoded_states_omega{w}.json")
        if not os.path.exists(f):
            return "—"
        e = json.load(open(f))
        av = e["angular_velocity"]
        short = " (fell)" if e["steps"] < 100 else ""
        cells.append(f"{sum(av) / len(av):.1f} ({min(av):.1f}-{max(av):.1f}) / {e['cycle_omega']:.1f}{short}")
    return "; ".join(cells)


def row(name: str) -> list[str] | None:
    from cpgbench.evaluator import read_csv
    from cpgbench.stats import by_omega

    d = os.path.join(ZOO, name)
    ev, summ = os.path.join(d, "eval", "eval.csv"), os.path.join(d, "eval", "summary.json")
    if not os.path.exists(ev) or not os.path.exists(summ):
        return None
    recs = read_csv(ev)
    trk = json.load(open(summ))["tracking"]
    if os.path.exists(os.path.join(d, "cpg.json")):
        cpg = json.load(open(os.path.join(d, "cpg.json")))
        opt = cpg["optimize"]
        kind, env, form = "CPG (CMA-ES)", cpg["env"], cpg["config"]["form"]
        p_omega = "{" + ", ".join(f"{w:g}" for w in opt["omegas"]) + "}"
        budget = f"{cpg['provenance']['generations']} gen x {opt['popsize']}"
        train_ret = f"fitness {cpg['best_fitness']:.0f}"
        slope_note = ""
        continuous = False
    else:
        from learned.config import RECIPE_DEFAULTS, TrainConfig

        cfg = TrainConfig.from_stored(json.load(open(os.path.join(d, "config.json")))).to_dict()
        prov = json.load(open(os.path.join(d, "provenance.json")))
        kind = cfg["variant"].upper() + (f", {cfg['recipe']} recipe" if cfg["variant"] != "mlp" else " (PPO)")
        if cfg.get("policy_omega_fixed", 0.0):
            kind += f", policy's encoding at omega {cfg['policy_omega_fixed']:g}"
        if cfg.get("clock_decode"):
            kind += f", clock-decoding gain {cfg['clock_decode']['coef']:g}"
        if cfg["recipe"] == "clock" and cfg["beta"] != RECIPE_DEFAULTS["clock"]["beta"]:
            kind += f", beta {cfg['beta']:g}"
        if cfg.get("phase_lock"):
            pl = cfg["phase_lock"]
            kind += f", phase-lock term on the {pl['signal']} {pl['coef']:g}"
            if pl["until"] < 1.0:
                kind += f", {pl['then']:g} after {pl['until']:.0%} of the steps"
        if cfg.get("mirror"):
            kind += ", mirror-symmetry term"
        env, form = cfg["env_id"], cfg["oscillator"] if cfg["variant"] != "mlp" else "—"
        p_omega = _p_omega(cfg) if cfg["variant"] != "mlp" else "—"
        budget = f"{prov['timesteps'] / 1e6:.2f}M steps, seed {cfg['seed']}"
        r = prov.get("final_training_return_last100")
        train_ret = "—" if r is None else f"{r:.0f}"
        slope_note = "" if cfg["variant"] != "mlp" else " (no oscillator)"
        # a continuous p(omega) has no trained values: the whole grid lies inside its training range
        continuous = bool(cfg.get("omega_range"))
    prog = [m for m, _ in by_omega(recs, "progress_return").values()]
    falls = sum(bool(r["fell"]) for r in recs)
    tau = sum(r["mean_abs_torque"] for r in recs) / len(recs)
    slope = trk.get("slope_vs_cycle")
    return [f"[{name}]({name}/)", kind, env.replace("BulletEnv-v0", ""), p_omega, form, budget, train_ret,
            f"{round(min(prog))} / {round(sum(prog) / len(prog))}", f"{falls} of {len(recs)}",
            ("—" if slope is None or slope != slope else f"{slope:.3f}") + slope_note,
            _errs(trk, "cycle", continuous), _errs(trk, "omega", continuous),
            f"{tau:.0f} N·m", _rotation(d)]


def table() -> str:
    rows = [r for n in sorted(os.listdir(ZOO)) if os.path.isdir(os.path.join(ZOO, n)) and (r := row(n))]
    lines = ["| " + " | ".join(HEAD) + " |", "|" + "---|" * len(HEAD)]
    return "\n".join(lines + ["| " + " | ".join(r) + " |" for r in rows]) + "\n"


def make_parser() -> argparse.ArgumentParser:

    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--write", action="store_true", help="update zoo/README.md in place")
    mode.add_argument("--check", action="store_true",
                      help="exit 1 when zoo/README.md's table differs from the one computed from the entries")
    return ap


def main(argv: list[str] | None = None) -> None:
    from cpgbench.errors import CpgbenchError
    from cpgbench.io import atomic_write_text

    a = make_parser().parse_args(argv)
    t = table()
    path = os.path.join(ZOO, "README.md")
    text = open(path).read()
    if BEGIN not in text or END not in text:
        raise CpgbenchError(f"{path} has no {BEGIN} ... {END} markers")
    head, rest = text.split(BEGIN, 1)
    if a.check:
        if rest.split(END, 1)[0].strip() != t.strip():
            print("zoo/README.md's table is stale: run python scripts/zoo_table.py --write", file=sys.stderr)
            sys.exit(1)
        print("zoo/README.md's table is up to date")
        return
    print(t)
    if a.write:
        atomic_write_text(path, head + BEGIN + "\n" + t + END + rest.split(END, 1)[1])
        print(f"wrote {os.path.relpath(path)}")


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
