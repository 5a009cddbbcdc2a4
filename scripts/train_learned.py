#!/usr/bin/env python
"""Train the learned CPG-like policy (thesis Ch. 3) or the plain MLP reference with PPO."""

from __future__ import annotations

import argparse
import os

from cpgbench_scripts._cli import CommandParser, run, worker_count

# TrainConfig fields set one to one by a flag of the same name (dashes for underscores)
PLAIN_FIELDS = ("sigma_o", "r0", "lr", "num_envs", "n_steps", "minibatches", "epochs", "clip", "gae_lambda", "gamma",
                "vf_coef", "ent_coef", "max_grad_norm", "hidden", "value_hidden", "workers", "checkpoint_every",
                "seed")
# fields whose default depends on the recipe (table_defaults): set only when given
RECIPE_FIELDS = ("timesteps", "beta", "lam", "oscillator", "policy_omega_fixed")


class _Help(argparse.ArgumentDefaultsHelpFormatter):
    """Defaults shown, except where the help says what the default depends on (a default of None)."""

    def _get_help_string(self, action):
        return action.help if action.default is None else super()._get_help_string(action)


def make_parser() -> argparse.ArgumentParser:
    from cpgbench.envs import SUPPORTED_ENVS
    from learned.config import DEFAULT_RECIPE, SCRIPT_RECIPES, VARIANTS, TrainConfig

    d = TrainConfig()
    ap = CommandParser(description=__doc__, formatter_class=_Help)
    ap.add_argument("--env", default=d.env_id, help=f"one of {', '.join(SUPPORTED_ENVS)}")
    ap.add_argument("--variant", choices=VARIANTS, default=d.variant, help="representation model (mlp: plain PPO)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--omegas", type=float, nargs="*", default=None,
                   help="discrete p(omega): each episode draws one entry of the list uniformly, so a value listed "
                        "twice is drawn twice as often (default: 10 15 20 25 with clock-gain4, else "
                        f"{' '.join(f'{w:g}' for w in d.omegas)})")
    g.add_argument("--omega-range", type=float, nargs=2, default=None, metavar=("LO", "HI"),
                   help="continuous uniform p(omega) over [LO, HI]")
    ap.add_argument("--first-omegas", type=float, nargs="+", default=None, metavar="W",
                    help="a curriculum: for the first --first-omegas-until of the run each episode draws one of these "
                         "uniformly instead of p(omega) (each one of p(omega)'s values, or in its range; default: off)")
    ap.add_argument("--first-omegas-until", type=float, default=None, metavar="FRACTION",
                    help="the fraction of the run in (0, 1] that draws from --first-omegas")
    ap.add_argument("--recipe", choices=SCRIPT_RECIPES, default=DEFAULT_RECIPE,
                    help="thesis: as printed (Table 4.2); clock: the explicit clock, the angular form and the ramped "
                         "intrinsic term; clock-fixed: clock, 2e6 steps, ramp over 15-45 %% of the run, the CVAE "
                         "policy's encoding at the top trained omega, every third checkpoint kept; clock-gain: "
                         "clock-fixed with the clock-decoding term at 1; clock-gain4: clock-gain over p(omega) = "
                         "{10, 15, 20, 25} (docs/recipes.md)")
    ap.add_argument("--timesteps", type=int, default=None, help="default: Table 4.2 (2e6 with the presets)")
    ap.add_argument("--beta", type=float, default=None,
                    help="intrinsic reward coefficient; default: Table 4.2 with --recipe thesis, 1.0 (on the "
                         "normalized term) otherwise")
    ap.add_argument("--lam", type=float, default=None, help="variational loss coefficient; default: Table 4.2")
    ap.add_argument("--sigma-o", type=float, default=d.sigma_o, help="prior std (Eq. 3.7)")
    ap.add_argument("--r0", type=float, default=d.r0, help="limit-cycle radius of Eq. 2.1")
    ap.add_argument("--oscillator", choices=["thesis", "angular"], default=None,
                    help="Eq. 2.1 as printed or omega as angular frequency (default: thesis with --recipe thesis, "
                         "angular otherwise)")
    ap.add_argument("--warmup", type=float, nargs=2, default=None, metavar=("START", "END"),
                    help="clock recipe: ramp the intrinsic term in over these fractions of the run (END <= START: no "
                         f"ramp; default {d.warmup_start} {d.warmup_end}, 0.15 0.45 with the presets)")
    ap.add_argument("--policy-omega-fixed", type=float, default=None, metavar="W",
                    help="CVAE, clock recipe: condition the encoding the policy is given on W at every omega, in "
                         "training and evaluation (the clock, rewards and ELBO keep omega; 0 = off, the default; "
                         "the presets: the top trained omega)")
    ap.add_argument("--clock-decode", type=float, default=None, metavar="COEF",
                    help="clock recipe: also pay COEF x the ramp x how much better the clock's state decodes the "
                         "next observation than omega alone does (0 = off, the default; clock-gain: 1)")
    ap.add_argument("--mirror", type=float, default=None, metavar="COEF",
                    help="Ant: add COEF x the left-right mirror loss, the policy mean's squared distance from "
                         "mirror symmetry (learned/extensions/mirror.py; 0 = off, the default)")
    ap.add_argument("--phase-lock", type=float, default=None, metavar="COEF",
                    help="clock recipe: also pay COEF x the ramp x the share of the joints' motion that turns at the "
                         "clock's frequency (learned/extensions/phase_lock.py; 0 = off, the default)")
    ap.add_argument("--phase-lock-signal", choices=["joints", "feet"], default="joints",
                    help="with --phase-lock: the motion it pays for, the joints' positions or the feet's contacts "
                         "(the stride the checks measure)")
    ap.add_argument("--phase-lock-until", type=float, default=None, metavar="FRACTION",
                    help="with --phase-lock: pay COEF through this fraction of the run, then --phase-lock-then's "
                         "(default 1: the whole run; 0.43 is the early screen's checkpoint)")
    ap.add_argument("--phase-lock-then", type=float, default=None, metavar="COEF",
                    help="with --phase-lock-until: the coefficient after it (default 0); a --resume may change "
                         "both where they change only what is paid from the resume point on")
    _add_ppo_flags(ap, d)
    _add_run_flags(ap, d)
    return ap


PPO_FLAGS = (  # TrainConfig field -> help
    ("lr", "Adam learning rate"), ("num_envs", "parallel envs"), ("n_steps", "steps per env per rollout"),
    ("minibatches", "minibatches per epoch"), ("epochs", "passes over each rollout"),
    ("clip", "PPO's probability-ratio clip"), ("gae_lambda", "GAE's lambda"), ("gamma", "discount factor"),
    ("vf_coef", "value loss coefficient"), ("ent_coef", "entropy bonus coefficient"),
    ("max_grad_norm", "gradient norm clip"), ("hidden", "width of the policy's and representation's layers"),
    ("value_hidden", "width of the value network's layers"),
)


def _add_ppo_flags(ap: argparse.ArgumentParser, d) -> None:
    """Table 4.1's PPO settings and the networks' widths."""
    for field, text in PPO_FLAGS:  # the flag is the field's name; its type and default are the config's
        default = getattr(d, field)
        ap.add_argument("--" + field.replace("_", "-"), type=type(default), default=default, help=text)


def _add_run_flags(ap: argparse.ArgumentParser, d) -> None:
    ap.add_argument("--workers", type=worker_count, default=d.workers, help="env worker processes (0 = in-process)")
    ap.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every,
                    help="updates between checkpoints (the envs are re-seeded at each, so --resume is exact)")
    ap.add_argument("--keep-every", type=int, default=None, metavar="N",
                    help="also keep a copy of every Nth update's checkpoint and of the last one in "
                         "OUT/checkpoints/step-<timesteps>.pt, to choose from afterwards "
                         "(scripts/select_checkpoint.py); a multiple of --checkpoint-every; 0 = keep only the last "
                         "(the default; the presets: 3 x --checkpoint-every)")
    ap.add_argument("--seed", type=int, default=d.seed, metavar="S", help="training seed")
    ap.add_argument("--train-seeds", type=int, nargs="+", default=None, metavar="S",
                    help="train one run per training seed in parallel on --executor, into OUT/seed<k>, and "
                         "summarize (elsewhere --seeds N is a count of reset seeds)")
    ap.add_argument("--executor", choices=["serial", "local", "ray"], default="local",
                    help="runs --train-seeds on")
    ap.add_argument("--ray-address", default=None, help="with --executor ray: the cluster to join (default: local)")
    ap.add_argument("--parallel-seeds", type=int, default=2, help="with --train-seeds: runs trained at once")
    ap.add_argument("--out", default=None, help="the run's folder (default: runs/<env>-<variant>-s<seed>)")
    ap.add_argument("--screen", action="store_true",
                    help="the early screen (learned/screen.py): stop each seed at the checkpoint at 43 %% of the "
                         "run, go on only if its gait steps at the cycle at the top of p(omega), else start over "
                         "with seed + 1000; attempts in OUT/seed<k>, the record in OUT/screen.json")
    ap.add_argument("--phase-lock-then-off", type=float, default=None, metavar="COEF",
                    help="with --screen and --phase-lock-until: the coefficient after the switch for the last "
                         "attempt where its screen finds it off the cycle (default: --phase-lock-then's)")
    ap.add_argument("--restarts", type=int, default=1, metavar="N",
                    help="with --screen: seeds started over at most (the last one goes on whatever its screen)")
    ap.add_argument("--resume", action="store_true",
                    help="continue OUT/checkpoint.pt; a new --timesteps extends the budget (recorded in "
                         "config_changes; refused where the intrinsic ramp's weight would jump or the --first-omegas "
                         "curriculum's end would cross the resume point)")


def config_from_args(a: argparse.Namespace):
    from cpgbench.errors import CpgbenchError
    from learned.config import table_defaults
    from learned.extensions import EXTENSION_CONFIGS

    over = {k: getattr(a, k) for k in PLAIN_FIELDS}
    over.update({k: getattr(a, k) for k in RECIPE_FIELDS if getattr(a, k) is not None})
    if a.warmup is not None:
        over.update(warmup_start=a.warmup[0], warmup_end=a.warmup[1])
    if a.omega_range is not None:
        over.update(omega_range=tuple(a.omega_range), omegas=())
    elif a.omegas is not None:
        over["omegas"] = tuple(a.omegas)
    if (a.first_omegas is None) != (a.first_omegas_until is None):
        raise CpgbenchError("--first-omegas and --first-omegas-until go together")
    if a.first_omegas is not None:
        over.update(first_omegas=tuple(a.first_omegas), first_omegas_until=a.first_omegas_until)
    lock = {"signal": a.phase_lock_signal, "until": a.phase_lock_until, "then": a.phase_lock_then}
    for name, value in lock.items():
        if value not in (None, "joints") and not a.phase_lock:
            raise CpgbenchError(f"--phase-lock-{name} goes with --phase-lock COEF")
    if a.phase_lock_then is not None and a.phase_lock_until in (None, 1.0):
        raise CpgbenchError("--phase-lock-then goes with --phase-lock-until FRACTION below 1 (at 1 it is never paid)")
    if a.phase_lock_then_off is not None and not a.screen:
        raise CpgbenchError("--phase-lock-then-off goes with --screen (the screen chooses it)")
    # an extension's settings besides its coefficient
    settings = {"phase_lock": {k: v for k, v in lock.items() if v is not None}}
    for name, kind in EXTENSION_CONFIGS.items():  # --clock-decode, --mirror, --phase-lock COEF: 0 = off
        coef = getattr(a, name)
        if coef is not None:
            over[name] = kind(coef=coef, **settings.get(name, {})) if coef != 0 else None
    return table_defaults(a.env, a.variant, a.recipe, **over)


def header(cfg, recipe: str, out: str, resume: bool) -> str:
    """The run's first line: what trains, with which form of Eq. 2.1 (the CPG's default differs), and where."""
    form = ("thesis form (as printed: the cycle turns at omega / r0)" if cfg.oscillator == "thesis" else
            "angular form (the cycle turns at omega; the CPG's default is the thesis form)")
    dist = (f"U({cfg.omega_range[0]:g}, {cfg.omega_range[1]:g})" if cfg.omega_range is not None
            else "{" + ", ".join(f"{w:g}" for w in cfg.omegas) + "}")
    if cfg.first_omegas:
        first = "{" + ", ".join(f"{w:g}" for w in cfg.first_omegas) + "}"
        dist += f" ({first} for the first {cfg.first_omegas_until:.0%} of the run)"
    what = "plain PPO (MLP)" if cfg.variant == "mlp" else f"PPO + {cfg.variant.upper()}, recipe {recipe}"
    return (f"{what} on {cfg.env_id}, Eq. 2.1 in its {form}\n"
            f"{cfg.timesteps:,} steps, p(omega) = {dist}, seed {cfg.seed}; {'resuming' if resume else 'writing'} {out}")


def main(argv: list[str] | None = None) -> None:
    from learned.config import PRESETS
    from learned.trainer import check_keep_every, train

    a = make_parser().parse_args(argv)
    cfg = config_from_args(a)
    if a.keep_every is None:
        keep = PRESETS[a.recipe].keep_checkpoints if a.recipe in PRESETS and a.variant != "mlp" else 0
        a.keep_every = keep * cfg.checkpoint_every
    check_keep_every(a.keep_every, cfg.checkpoint_every)  # before any seed starts
    out = a.out or os.path.join("runs", f"{a.env.split('Bullet')[0].lower()}-{a.variant}-s{a.seed}")
    if a.screen:
        return _train_screened(a, cfg, out)
    if a.train_seeds:
        from cpgbench.executor import make_executor
        from learned.multiseed import train_seeds

        with make_executor(a.executor, a.parallel_seeds, a.ray_address) as ex:
            summ = train_seeds(cfg, a.train_seeds, out, ex, eval_omegas=[10.0 + 2.5 * i for i in range(7)],
                               keep_every=a.keep_every)
        for k, (m, h) in summ["mean_ci95"].items():
            print(f"{k:>24}: {m:.3f} ± {h:.3f} (95 % CI over {len(a.train_seeds)} seeds)")
        print(f"wrote {os.path.join(out, 'seeds_summary.json')}")
        return
    print(header(cfg, a.recipe, out, a.resume), flush=True)
    last = train(cfg, out, resume=a.resume, keep_every=a.keep_every)
    print(f"done: {last.get('timesteps')} steps, mean return {last.get('ep_return', float('nan')):.1f}; "
          f"wrote {os.path.join(out, 'checkpoint.pt')}")


def _train_screened(a: argparse.Namespace, cfg, out: str) -> None:
    from cpgbench.errors import CpgbenchError
    from learned.screen import screen_omegas, screen_steps, train_screened

    if a.train_seeds:
        raise CpgbenchError("--screen trains one seed at a time: leave out --train-seeds")
    if cfg.variant == "mlp":
        raise CpgbenchError("--screen judges the gait against the oscillator's cycle: the mlp variant has none")
    print(header(cfg, a.recipe, out, a.resume), flush=True)
    print(f"early screen at {screen_steps(cfg):,} steps, at omega "
          f"{' and '.join(f'{w:g}' for w in screen_omegas(cfg))}, up to {a.restarts} restart(s)", flush=True)
    rec = train_screened(cfg, out, restarts=a.restarts, resume=a.resume, keep_every=a.keep_every,
                         then_off=a.phase_lock_then_off)
    run_dir = os.path.join(out, rec["chosen"])
    print(f"done: {rec['total_steps']:,} steps in all; {len(rec['attempts'])} attempt(s), trained to the end: "
          f"{run_dir}\nnext: python scripts/select_checkpoint.py --run {out}")


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
