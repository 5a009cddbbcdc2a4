#!/usr/bin/env python
"""Optimize a robot's CPG with CMA-ES (thesis Sec. 4.4): the trot CPG on Ant (the default; --gait pace, bound
or walk for the other couplings), the bound CPG on HalfCheetah (--env HalfCheetahBulletEnv-v0).  The fitness
is the mean progress return (the thesis's, no torque penalty) or, with --objective reward, the mean of the
env's full reward (progress, alive bonus, electricity (torque) and joint-limit costs).

Plain `python scripts/optimize_cpg.py` runs the default config (about 10 minutes on 2 cores) into
runs/cpg-ant-thesis-s1; with --env HalfCheetahBulletEnv-v0 into runs/cpg-halfcheetah-thesis-s1; a gait or an
objective other than the default is in the name (runs/cpg-ant-walk-angular-reward-s1).  A folder that holds a
run is never overwritten: continue it with --resume and the same options (a larger --generations
extends it), or choose another --out.  Every finished generation is kept, so an interrupted run loses at most
the generation in progress."""

from __future__ import annotations

import argparse
import math
import os
import shlex
import sys

from cpgbench_scripts._cli import CommandParser, run, worker_count

DEFAULT_OUT = "runs/cpg-{env}-{form}-s{seed}"
FORM_WORDS = {
    "thesis": "thesis form (as printed: the cycle turns at omega / r0; learned policies default to "
              "--oscillator angular)",
    "angular": "angular form (the cycle turns at omega; the CPG's default is --oscillator thesis, the form of "
               "the shipped zoo/cpg-thesis)",
}


class _Formatter(argparse.ArgumentDefaultsHelpFormatter, argparse.RawDescriptionHelpFormatter):
    pass


def make_parser() -> argparse.ArgumentParser:
    from baselines.cpg import DESIGNS, GAITS, CPGConfig, gaits
    from baselines.optimize import OBJECTIVE_WORDS, OptimizeConfig
    from cpgbench.executor import EXECUTORS

    d, dc = OptimizeConfig(), CPGConfig()
    ap = CommandParser(description=__doc__, formatter_class=_Formatter)
    ap.add_argument("--env", default=d.env_id, help="the PyBullet env: " + ", ".join(
        f"{e} (a {design.gait} CPG)" for e, design in DESIGNS.items()))
    ap.add_argument("--omegas", type=float, nargs="*", default=list(d.omegas),
                    help="omegas (rad/s) the fitness averages over")
    ap.add_argument("--reset-seeds", type=int, nargs="+", default=list(d.reset_seeds),
                    help="env reset seeds each omega runs from (integers >= 0)")
    ap.add_argument("--oscillator", choices=["thesis", "angular"], default=dc.form,
                    help="Eq. 2.1's form: thesis = as printed (cycle at omega / r0), angular = cycle at omega")
    ap.add_argument("--gait", choices=list(dict.fromkeys(g for _, g in GAITS)), default=None,
                    help="the oscillators' coupling (None: the env's default, its first gait): " + "; ".join(
                        f"{e}: {', '.join(gaits(e))}" for e in DESIGNS))
    ap.add_argument("--objective", choices=list(OBJECTIVE_WORDS), default=d.objective,
                    help="the fitness: progress = the mean progress return (the thesis's, no torque penalty); "
                         "reward = the mean of the env's full reward (progress, alive bonus, electricity (torque) "
                         "and joint-limit costs)")
    ap.add_argument("--position-gain", type=float, default=dc.position_gain, help="PyBullet position gain (> 0)")
    ap.add_argument("--velocity-gain", type=float, default=dc.velocity_gain, help="PyBullet velocity gain (> 0)")
    ap.add_argument("--steps", type=int, default=d.steps, help="control steps per episode")
    ap.add_argument("--popsize", type=int, default=d.popsize, help="CMA-ES candidates per generation (>= 2)")
    ap.add_argument("--generations", type=int, default=d.generations,
                    help="generations in all (with --resume: the total to reach)")
    ap.add_argument("--sigma0", type=float, default=d.sigma0,
                    help="CMA-ES initial step size, in (0, 1] (parameters are scaled to [0, 1])")
    ap.add_argument("--workers", type=worker_count, default=2,
                    help="worker processes (local executor); 0 = serial, in this process")
    ap.add_argument("--executor", choices=EXECUTORS, default="local",
                    help="serial, local (a process pool) or ray")
    ap.add_argument("--ray-address", default=None, help="a running Ray cluster to join (with --executor ray)")
    ap.add_argument("--seed", type=int, default=d.seed, help="CMA-ES seed (>= 1)")
    ap.add_argument("--out", default=DEFAULT_OUT,
                    help="the run's folder; {env}, {form}, {seed}, {gait} and {objective} are filled in (the "
                         "default's name adds a gait and an objective other than the defaults)")
    ap.add_argument("--resume", action="store_true",
                    help="continue the run in --out: replay its stored generations exactly, then go on")
    return ap


def build(a: argparse.Namespace):
    """The configs and the run folder from the arguments; every check runs here, before anything is written."""
    from baselines.cpg import CPGConfig, cpg_design
    from baselines.optimize import OptimizeConfig, check_out
    from cpgbench.errors import CpgbenchError

    for name in ("position_gain", "velocity_gain"):
        v = getattr(a, name)
        if not (math.isfinite(v) and v > 0):
            raise CpgbenchError(f"{name} must be > 0 and finite, got {v}")
    if a.ray_address and a.executor != "ray":
        raise CpgbenchError("--ray-address needs --executor ray")
    design = cpg_design(a.env, a.gait)  # one line naming the env's gaits for one it lacks
    gait = "" if design is cpg_design(a.env) else design.gait  # recorded as "" (the env's default) or the gait
    cpg = CPGConfig(form=a.oscillator, position_gain=a.position_gain, velocity_gain=a.velocity_gain, gait=gait)
    cfg = OptimizeConfig(env_id=a.env, omegas=tuple(a.omegas), reset_seeds=tuple(a.reset_seeds), steps=a.steps,
                         popsize=a.popsize, generations=a.generations, sigma0=a.sigma0, seed=a.seed,
                         objective=a.objective, cpg=cpg)
    env = a.env.split("BulletEnv")[0].lower()
    fill = {"env": env, "form": a.oscillator, "seed": a.seed, "gait": design.gait, "objective": a.objective}
    if a.out == DEFAULT_OUT:  # runs/cpg-ant-walk-angular-reward-s1: a gait, an objective other than the default
        fill["env"] += f"-{gait}" if gait else ""
        fill["form"] += "" if a.objective == "progress" else f"-{a.objective}"
    try:
        out = a.out.format(**fill)
    except (KeyError, IndexError, ValueError) as exc:
        raise CpgbenchError(f"--out {a.out!r}: only {{env}}, {{form}}, {{seed}}, {{gait}} and {{objective}} can be "
                            f"filled in ({exc})") from None
    check_out(cfg, out, a.resume)
    return cfg, out


def header(cfg, out: str, a: argparse.Namespace) -> str:
    from baselines.cpg import cpg_design
    from baselines.optimize import OBJECTIVE_WORDS

    n = len(cfg.omegas) * len(cfg.reset_seeds)
    if a.executor == "serial" or (a.executor == "local" and a.workers == 0):
        how = "serial (in this process)"
    else:
        how = f"{a.executor} executor, " + (f"{a.workers} worker{'s' if a.workers != 1 else ''}" if a.workers
                                            else "a worker per CPU")
    sizes = [(cfg.generations, "generation"), (cfg.popsize, "candidate"), (len(cfg.omegas), "omega"),
             (len(cfg.reset_seeds), "reset seed"), (cfg.generations * cfg.popsize * n, "episode")]
    g, c, w, s, e = (f"{k} {word}{'s' if k != 1 else ''}" for k, word in sizes)
    return (f"CMA-ES on the {cpg_design(cfg.env_id, cfg.cpg.gait).gait} CPG, Eq. 2.1 in its "
            f"{FORM_WORDS[cfg.cpg.form]}\n"
            f"{g} x {c} x {w} x {s} = {e} of {cfg.steps} steps on {cfg.env_id}, {how}; "
            f"fitness: the {OBJECTIVE_WORDS[cfg.objective]}; {'resuming' if a.resume else 'writing'} {out}")


def footer(res: dict, out: str) -> str:
    from baselines.optimize import RUN_FILES

    q = lambda *p: shlex.quote(os.path.join(out, *p))  # noqa: E731
    cpg = q("cpg.json")
    lines = [f"best fitness {res['best_fitness']:.1f} (generation {res['best_generation']}); per-omega progress "
             + ", ".join(f"{w}: {p:.0f}" for w, p in res["per_omega_progress"].items())]
    if "per_omega_reward" in res:
        lines.append("per-omega reward " + ", ".join(f"{w}: {p:.0f}" for w, p in res["per_omega_reward"].items()))
    lines.append("wrote:")
    lines += [f"  {os.path.join(out, f)}" for f in RUN_FILES if os.path.exists(os.path.join(out, f))]
    lines += ["next:",
              f"  python scripts/evaluate.py --controller cpg --cpg {cpg} --seeds 3 --out {q('eval')}",
              f"  python scripts/report.py --cpgs {cpg} --seeds 3 --out {q('report')}",
              f"  python scripts/gain_sensitivity.py --cpg {cpg} --out {q('sensitivity')}"]
    return "\n".join(lines)


def resume_command(out: str, argv: list[str] | None = None) -> str:
    args = list(sys.argv[1:] if argv is None else argv)
    if not any(x == "--out" or x.startswith("--out=") for x in args):
        args += ["--out", out]
    if "--resume" not in args:
        args.append("--resume")
    return " ".join(shlex.quote(x) for x in ["python", "scripts/optimize_cpg.py", *args])


def main(argv: list[str] | None = None) -> None:
    from baselines.optimize import optimize

    a = make_parser().parse_args(argv)
    cfg, out = build(a)
    print(header(cfg, out, a), flush=True)
    try:
        res = optimize(cfg, out, workers=a.workers, executor_kind=a.executor, resume=a.resume,
                       ray_address=a.ray_address)
    except KeyboardInterrupt:
        if os.path.exists(os.path.join(out, "config.json")):
            print(f"\nthe finished generations are kept in {out}; continue with:\n  {resume_command(out, argv)}",
                  file=sys.stderr)
        raise
    print(footer(res, out))


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
