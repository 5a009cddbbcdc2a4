#!/usr/bin/env python
"""Where a PPO update's time goes: a short training run under cProfile, split into the phases that bound it
(env stepping, the networks at collection time, the rest of collection; the update's forward + loss, backward,
optimizer step, gradient clipping).  cProfile's own overhead inflates the Python-heavy parts a little.

  python scripts/profile_training.py --variant cvae --recipe clock --timesteps 20480 --json FILE
"""

from __future__ import annotations

import argparse

from cpgbench_scripts._cli import CommandParser, HelpFormatter, run, worker_count

# phase -> (file suffix, function name[, caller's file suffix, caller's name]): the function's cumulative time,
# counting only the calls made by that caller where one is given (the encoder runs in the update too)
COLLECT = ("learned/trainer.py", "collect")
PHASES = {
    "collect": COLLECT,
    "collect: env step": ("cpgbench/vector.py", "step", *COLLECT),
    "collect: encoder": ("learned/model.py", "encode", *COLLECT),
    "collect: policy": ("learned/model.py", "dist_from_mu", *COLLECT),
    "collect: value": ("learned/model.py", "value", *COLLECT),
    "update": ("learned/ppo.py", "ppo_update"),
    "update: backward": ("torch/_tensor.py", "backward"),
    "update: optimizer step": ("torch/optim/adam.py", "step"),
    "update: gradient clipping": ("torch/nn/utils/clip_grad.py", "clip_grad_norm_"),
}


def cumulative(stats, suffix: str, name: str, caller_suffix: str | None = None,
               caller_name: str | None = None) -> float:
    total = 0.0
    for (f, _, n), (_, _, _, ct, callers) in stats.stats.items():
        if n != name or not f.endswith(suffix):
            continue
        if caller_suffix is None:
            total += ct
        else:
            total += sum(v[3] for (cf, _, cn), v in callers.items()
                         if cn == caller_name and cf.endswith(caller_suffix))
    return total


def make_parser() -> argparse.ArgumentParser:

    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--env", default="AntBulletEnv-v0", help="the robot")
    ap.add_argument("--variant", choices=("cvae", "vae", "mlp"), default="cvae", help="representation model")
    ap.add_argument("--recipe", default="clock", help="training recipe (docs/recipes.md)")
    ap.add_argument("--timesteps", type=int, default=20480, help="env steps profiled")
    ap.add_argument("--workers", type=worker_count, default=2, help="env worker processes (0: in this process)")
    ap.add_argument("--json", default=None, metavar="FILE", help="also write the breakdown to this JSON file")
    return ap


def main(argv: list[str] | None = None) -> None:
    import cProfile
    import pstats
    import tempfile

    from cpgbench.io import argv_line, atomic_write_json
    from learned.config import table_defaults
    from learned.trainer import Trainer

    a = make_parser().parse_args(argv)
    omegas = {} if a.variant == "mlp" else {"omegas": (10.0, 25.0)}
    cfg = table_defaults(a.env, a.variant, recipe=a.recipe, timesteps=a.timesteps, workers=a.workers,
                         checkpoint_every=10**6, **omegas)
    with tempfile.TemporaryDirectory() as d:
        tr = Trainer(cfg, d, progress=False)
        prof = cProfile.Profile()
        prof.enable()
        tr.train()
        prof.disable()
    st = pstats.Stats(prof)
    t = {k: cumulative(st, *v) for k, v in PHASES.items()}
    t["collect: other (buffers, normalizer, clock, GAE)"] = t["collect"] - sum(
        t[k] for k in ("collect: env step", "collect: encoder", "collect: policy", "collect: value"))
    t["update: forward + loss"] = t["update"] - sum(
        t[k] for k in ("update: backward", "update: optimizer step", "update: gradient clipping"))
    total = t["collect"] + t["update"]
    print(f"{a.variant} ({cfg.recipe} recipe) on {a.env}, {cfg.timesteps} steps, {a.workers} workers: "
          f"{total / cfg.timesteps * 1e6:.0f} us per env step under the profiler")
    rows = []
    for k in sorted(t, key=lambda k: (k.split(":")[0], ":" in k, -t[k])):
        us = t[k] / cfg.timesteps * 1e6
        rows.append({"phase": k, "seconds": t[k], "us_per_step": us, "share": t[k] / total})
        print(f"  {k:<52} {us:8.0f} us/step {100 * t[k] / total:6.1f} %")
    if a.json:
        atomic_write_json(a.json, {"command": argv_line(), "config": cfg.to_dict(), "phases": rows})


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
