#!/usr/bin/env python
"""Where a PPO update's time goes: a short training run under cProfile, split into the phases that bound it
(env stepping, the networks at collection time, the rest of collection; the update's forward + loss, backward,
optimizer step, gradient clipping).  cProfile's own overhead inflates the Python-heavy parts a little.

  python scripts/profile_training.py --variant cvae --recipe clock --timesteps 20480 --json FILE

``--kernels`` times instead the update's unit of work, one minibatch step (:func:`learned.ppo.minibatch_step`:
loss, backward, clipping, Adam) on a rollout of Table 4.1's shape, for the default recipe and the MLP, under each
way of running it (1 or 2 threads, the networks compiled by ``torch.compile``), beside its arithmetic: the
matrix-multiply FLOPs of one step (``torch.utils.flop_counter``) and the rate this machine multiplies matrices of
those sizes at.  FLOPs / rate is the step's floor: what no removal of per-call overhead can go below.

  python scripts/profile_training.py --kernels --json FILE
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
    ap.add_argument("--kernels", action="store_true",
                    help="time one minibatch step per way of running it, beside its FLOPs (no env, no cProfile)")
    ap.add_argument("--repeats", type=int, default=64, help="with --kernels: minibatch steps timed per row")
    return ap


def _synthetic_batch(cfg, agent) -> dict:
    """A flat rollout of Table 4.1's shape (n_steps x num_envs samples) with plausible values: normalized
    observations, omegas from p(omega), the policy's own log-probs of its sampled actions."""
    import numpy as np
    import torch

    from learned.ppo import Rollout

    T, N, d = cfg.n_steps, cfg.num_envs, agent.obs_dim
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(T, N, d))
    omega = rng.choice(np.array(cfg.omegas or (10.0,)), size=(T, N, 1))
    clock = rng.normal(size=(T, N, d)) if cfg.recipe == "clock" and agent.rep is not None else None
    with torch.no_grad():
        o, w = torch.as_tensor(obs.reshape(T * N, d), dtype=torch.float32), torch.as_tensor(omega.reshape(-1, 1))
        cn = None if clock is None else torch.as_tensor(clock.reshape(T * N, d), dtype=torch.float32)
        dist, _ = agent.dist(o, w.float(), cn)
        a = dist.sample()
        logp = dist.log_prob(a).sum(-1).numpy().reshape(T, N)
    ro = Rollout(obs, np.roll(obs, 1, axis=0), np.ones((T, N)), omega, a.numpy().reshape(T, N, -1), logp,
                 rng.normal(size=(T, N)), rng.normal(size=(T, N)), rng.normal(size=(T, N)), clock,
                 None if clock is None else np.roll(clock, -1, axis=0))
    return ro.flat()


def _matmul_rate(threads: int, m: int = 128, k: int = 256, n: int = 256, repeats: int = 400) -> float:
    """GFLOP/s of an (m x k) @ (k x n) float32 product, the networks' dominant shape, best of 5."""
    import time

    import torch

    torch.set_num_threads(threads)
    x, w = torch.randn(m, k), torch.randn(k, n)
    for _ in range(20):
        x @ w
    best = float("inf")
    for _ in range(5):
        t0 = time.perf_counter()
        for _ in range(repeats):
            x @ w
        best = min(best, (time.perf_counter() - t0) / repeats)
    return 2 * m * k * n / best / 1e9


def kernel_rows(variant: str, recipe: str, repeats: int) -> list[dict]:
    """One minibatch step of (variant, recipe) under each way of running it: seconds per step, per sample, FLOPs."""
    import time

    import torch
    from torch.utils.flop_counter import FlopCounterMode

    from learned.checkpoint import build_agent
    from learned.config import table_defaults
    from learned.extensions import make_extensions
    from learned.ppo import STAT_KEYS, clip_groups, minibatch_step
    from learned.trainer import make_optimizer

    cfg = table_defaults("AntBulletEnv-v0", variant, recipe=recipe)
    n = cfg.n_steps * cfg.num_envs
    mb = n // cfg.minibatches
    steps_per_sample = cfg.epochs * cfg.minibatches / n  # minibatch steps per collected sample

    def setup(compiled: bool):
        torch.manual_seed(0)
        exts = make_extensions(cfg)
        agent = build_agent(cfg, exts)
        if compiled:  # every network (each an nn.Sequential) compiled by Inductor, forward and backward
            import torch._dynamo as dynamo

            # the networks share nn.Sequential.forward, whose compiled versions dynamo caches together (8 by
            # default; past that it would run them eagerly)
            dynamo.config.cache_size_limit = 64
            dynamo.config.accumulated_cache_size_limit = 512
            for parent in list(agent.modules()):
                for name, child in list(parent.named_children()):
                    if isinstance(child, torch.nn.Sequential):
                        setattr(parent, name, torch.compile(child))
        return agent, make_optimizer(agent, cfg.lr), exts

    agent, opt, exts = setup(False)
    b = _synthetic_batch(cfg, agent)
    gen = torch.Generator().manual_seed(0)
    mbs = [{k: v[i] for k, v in b.items()} for i in (torch.randperm(n, generator=gen)[:mb] for _ in range(repeats))]
    stats = dict.fromkeys(STAT_KEYS, 0.0)
    with FlopCounterMode(display=False) as fc:
        minibatch_step(agent, opt, mbs[0], cfg, exts, clip_groups(agent, exts), stats)
    flops = fc.get_total_flops()
    rows = []
    for label, threads, compiled in (("eager, 1 thread", 1, False), ("eager, 2 threads", 2, False),
                                     ("torch.compile, 1 thread", 1, True), ("torch.compile, 2 threads", 2, True)):
        torch.set_num_threads(threads)
        agent, opt, exts = setup(compiled)
        groups = clip_groups(agent, exts)
        t0 = time.perf_counter()
        for m in mbs[:8]:  # warm-up (and, compiled, the compilation)
            minibatch_step(agent, opt, m, cfg, exts, groups, stats)
        warm = time.perf_counter() - t0
        t0 = time.perf_counter()
        for m in mbs:
            minibatch_step(agent, opt, m, cfg, exts, groups, stats)
        step = (time.perf_counter() - t0) / len(mbs)
        peak = _matmul_rate(threads)
        rows.append({"model": f"{variant} ({cfg.recipe if variant == 'mlp' else recipe})", "run": label,
                     "ms_per_minibatch_step": step * 1e3, "us_per_sample": step * steps_per_sample * 1e6,
                     "warmup_s": warm, "gflop_per_step": flops / 1e9, "achieved_gflops": flops / step / 1e9,
                     "matmul_gflops": peak, "floor_us_per_sample": flops / (peak * 1e9) * steps_per_sample * 1e6})
    torch.set_num_threads(1)
    return rows


def kernels_main(a) -> None:
    from learned.config import DEFAULT_RECIPE

    rows = []
    print(f"{'model':<22} {'run':<26} {'ms/step':>8} {'us/sample':>10} {'GFLOP/step':>10} {'GFLOP/s':>8} "
          f"{'matmul GFLOP/s':>14} {'floor us/sample':>15} {'warm-up s':>9}")
    for variant, recipe in (("cvae", DEFAULT_RECIPE), ("mlp", "thesis")):
        for r in kernel_rows(variant, recipe, a.repeats):
            rows.append(r)
            print(f"{r['model']:<22} {r['run']:<26} {r['ms_per_minibatch_step']:8.2f} {r['us_per_sample']:10.0f} "
                  f"{r['gflop_per_step']:10.3f} {r['achieved_gflops']:8.1f} {r['matmul_gflops']:14.1f} "
                  f"{r['floor_us_per_sample']:15.0f} {r['warmup_s']:9.1f}", flush=True)
    return rows


def main(argv: list[str] | None = None) -> None:
    import cProfile
    import pstats
    import tempfile

    from cpgbench.io import argv_line, atomic_write_json
    from learned.config import table_defaults
    from learned.trainer import Trainer

    a = make_parser().parse_args(argv)
    if a.kernels:
        rows = kernels_main(a)
        if a.json:
            atomic_write_json(a.json, {"command": argv_line(), "kernels": rows})
        return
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
