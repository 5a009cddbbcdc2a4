#!/usr/bin/env python
"""Train the learned CPG-like policy (thesis Ch. 3) or the plain MLP reference with PPO."""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _cli import run  # noqa: E402


def main() -> None:
    from cpgbench.envs import SUPPORTED_ENVS
    from cpgbench.errors import CpgbenchError
    from learned.config import (
        DECODE_FORMS,
        DEFAULT_RECIPE,
        POLICY_INPUTS,
        PRESETS,
        SCRIPT_RECIPES,
        VARIANTS,
        TrainConfig,
        table_defaults,
    )
    from learned.trainer import check_keep_every, train

    d = TrainConfig()
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--env", default=d.env_id, help=f"one of {', '.join(SUPPORTED_ENVS)}")
    ap.add_argument("--variant", choices=VARIANTS, default=d.variant)
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--omegas", type=float, nargs="*", default=None, help="discrete uniform p(omega)")
    g.add_argument("--omega-range", type=float, nargs=2, default=None, metavar=("LO", "HI"))
    ap.add_argument("--timesteps", type=int, default=None, help="default: Table 4.2 (2e6 with --recipe clock-fixed)")
    ap.add_argument("--beta", type=float, default=None,
                    help="default: Table 4.2 with --recipe thesis, 1.0 (on the normalized term) otherwise")
    ap.add_argument("--lam", type=float, default=None, help="default: Table 4.2")
    ap.add_argument("--sigma-o", type=float, default=d.sigma_o)
    ap.add_argument("--oscillator", choices=["thesis", "angular"], default=None,
                    help="Eq. 2.1 as printed or omega as angular frequency (default: thesis with --recipe thesis, "
                         "angular otherwise)")
    ap.add_argument("--recipe", choices=SCRIPT_RECIPES, default=DEFAULT_RECIPE,
                    help="thesis: as printed (Table 4.2); clock: see README 'The learned family'; clock-fixed "
                         "(default): clock, 2e6 steps, ramp over 15-45 %% of the run, the CVAE policy's encoding at "
                         "the top trained omega, every third checkpoint kept (README 'The default procedure'); "
                         "clock-decode: clock-fixed with --clock-decode 1 (README 'Decoding the clock'); "
                         "clock-gain: the same with --clock-decode-form gain")
    ap.add_argument("--lr", type=float, default=d.lr)
    ap.add_argument("--warmup", type=float, nargs=2, default=None, metavar=("START", "END"),
                    help="non-thesis recipes: ramp the intrinsic term in over these fractions of the run "
                         f"(END <= START: no ramp; default {d.warmup_start} {d.warmup_end}, 0.15 0.45 with "
                         "clock-fixed)")
    ap.add_argument("--no-intrinsic-norm", action="store_true",
                    help="non-thesis recipes: use the raw -beta * d2 of Eq. 3.5 (ablation)")
    ap.add_argument("--policy-input", choices=POLICY_INPUTS, default=d.policy_input,
                    help="clock recipe: state = (s_t, c_{t+1}); phase = (s_t - c_t, c_{t+1}), the clock's speed "
                         "hidden; obs = (o_t, s_t, c_{t+1}), the observation beside the pair; obs-clock = "
                         "(o_t, c_{t+1}), no encoding")
    ap.add_argument("--target-angle", type=float, default=d.target_angle, metavar="RAD",
                    help="training only: draw the walk target's direction from U(-RAD, RAD) at each reset, so the "
                         "policy must steer (0 = the stock target straight ahead; evaluation always uses it)")
    ap.add_argument("--init-log-std", type=float, default=d.init_log_std, metavar="LOGSTD",
                    help="the policy's initial log action std (0 = std 1; the thesis does not give it)")
    ap.add_argument("--anneal-lr", action="store_true",
                    help="decay the learning rate linearly to 0 over the run (CleanRL's default; the thesis gives "
                         "one constant rate)")
    ap.add_argument("--beta-target", type=float, default=d.beta_target, metavar="ERR",
                    help="clock recipe: adapt beta after each update (once the ramp is over) to hold the mean "
                         "tracking error ||s_t+1 - c_t+1||^2 / (n_pairs r0^2) at ERR (0 = a fixed beta)")
    ap.add_argument("--beta-rate", type=float, default=d.beta_rate,
                    help="with --beta-target: log beta += RATE * (error / ERR - 1) per update")
    ap.add_argument("--policy-omega-jitter", type=float, default=d.policy_omega_jitter, metavar="J",
                    help="CVAE, clock recipe: in training, condition the encoding the policy is given on omega + "
                         "U(-J, J), drawn per episode (the clock, rewards and ELBO keep omega; 0 = off)")
    ap.add_argument("--policy-omega-fixed", type=float, default=None, metavar="W",
                    help="CVAE, clock recipe: condition the encoding the policy is given on W at every omega, in "
                         "training and evaluation (the clock, rewards and ELBO keep omega; 0 = off, the default; "
                         "clock-fixed: the top trained omega)")
    ap.add_argument("--clock-decode", type=float, default=None, metavar="COEF",
                    help="clock recipe: also pay COEF x the ramp x the error of decoding the next observation from "
                         "the clock's state alone (0 = off, the default; clock-decode, clock-gain: 1)")
    ap.add_argument("--clock-decode-form", choices=DECODE_FORMS, default=None,
                    help="with --clock-decode: penalty = pay the clock decoder's error (the default); gain = be "
                         "paid how much less it is than that of a decoder from omega alone (clock-gain)")
    ap.add_argument("--n-steps", type=int, default=d.n_steps)
    ap.add_argument("--num-envs", type=int, default=d.num_envs)
    ap.add_argument("--workers", type=int, default=d.workers, help="env worker processes (0 = in-process)")
    ap.add_argument("--checkpoint-every", type=int, default=d.checkpoint_every)
    ap.add_argument("--keep-every", type=int, default=None, metavar="N",
                    help="also keep a copy of every Nth update's checkpoint and of the last one in "
                         "OUT/checkpoints/step-<timesteps>.pt, to choose from afterwards "
                         "(scripts/select_checkpoint.py); "
                         "a multiple of --checkpoint-every; 0 = keep only the last (the default; clock-fixed: "
                         "3 x --checkpoint-every)")
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--seeds", type=int, nargs="+", default=None,
                    help="train one run per seed in parallel on --executor, into OUT/seed<k>, and summarize")
    ap.add_argument("--executor", choices=["serial", "local", "ray"], default="local")
    ap.add_argument("--ray-address", default=None)
    ap.add_argument("--parallel", type=int, default=2, help="seeds trained at once (with --seeds)")
    ap.add_argument("--out", default=None)
    ap.add_argument("--resume", action="store_true",
                    help="continue OUT/checkpoint.pt; a new --timesteps extends the budget (recorded in "
                         "config_changes; refused where the intrinsic ramp's weight would jump)")
    ap.add_argument("--change", nargs="+", default=(), metavar="FIELD",
                    help="with --resume: config fields that may differ from the checkpoint's (clock_decode, "
                         "clock_decode_form: switch the clock-decoding term on for a run that already walks; "
                         "recorded in the checkpoint's config_changes)")
    a = ap.parse_args()
    over = {"sigma_o": a.sigma_o, "lr": a.lr, "n_steps": a.n_steps,
            "num_envs": a.num_envs, "workers": a.workers, "checkpoint_every": a.checkpoint_every, "seed": a.seed,
            "intrinsic_norm": not a.no_intrinsic_norm,
            "policy_input": a.policy_input, "target_angle": a.target_angle,
            "init_log_std": a.init_log_std, "anneal_lr": a.anneal_lr,
            "beta_target": a.beta_target, "beta_rate": a.beta_rate,
            "policy_omega_jitter": a.policy_omega_jitter}
    if a.warmup is not None:
        over.update(warmup_start=a.warmup[0], warmup_end=a.warmup[1])
    if a.policy_omega_fixed is not None:
        over["policy_omega_fixed"] = a.policy_omega_fixed
    if a.omega_range is not None:
        over.update(omega_range=tuple(a.omega_range), omegas=())
    elif a.omegas is not None:
        over["omegas"] = tuple(a.omegas)
    for k in ("timesteps", "beta", "lam", "oscillator", "clock_decode", "clock_decode_form"):
        if getattr(a, k) is not None:
            over[k] = getattr(a, k)
    cfg = table_defaults(a.env, a.variant, a.recipe, **over)
    if a.keep_every is None:
        keep = PRESETS[a.recipe].keep_checkpoints if a.recipe in PRESETS and a.variant != "mlp" else 0
        a.keep_every = keep * cfg.checkpoint_every
    check_keep_every(a.keep_every, cfg.checkpoint_every)  # before any seed starts
    if a.change and (not a.resume or a.seeds):
        raise CpgbenchError("--change needs --resume on one run (not --seeds): it names what a resumed run may change")
    out = a.out or os.path.join("runs", f"{a.env.split('Bullet')[0].lower()}-{a.variant}-s{a.seed}")
    if a.seeds:
        from cpgbench.executor import make_executor
        from learned.multiseed import train_seeds

        with make_executor(a.executor, a.parallel, a.ray_address) as ex:
            summ = train_seeds(cfg, a.seeds, out, ex, eval_omegas=[10.0 + 2.5 * i for i in range(7)],
                               keep_every=a.keep_every)
        for k, (m, h) in summ["mean_ci95"].items():
            print(f"{k:>24}: {m:.3f} ± {h:.3f} (95 % CI over {len(a.seeds)} seeds)")
        print(f"wrote {os.path.join(out, 'seeds_summary.json')}")
        return
    last = train(cfg, out, resume=a.resume, keep_every=a.keep_every, change=tuple(a.change))
    print(f"done: {last.get('timesteps')} steps, mean return {last.get('ep_return', float('nan')):.1f}; "
          f"wrote {os.path.join(out, 'checkpoint.pt')}")


if __name__ == "__main__":
    run(main)
