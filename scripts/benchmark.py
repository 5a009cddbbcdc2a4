#!/usr/bin/env python
"""Speed, measured side by side in one run on this machine: env-steps/s and the ratios that matter.

Rows: stock env vs fast env (one process); 8 envs in-process vs over W workers; this project's PPO (mlp, cvae)
vs Stable-Baselines3 PPO with the same networks and Table 4.1 settings (needs the `bench` extra); CPG
evaluations/s with 1 and 2 workers; peak RSS.  `--quick` runs a smaller version of each row (< 1 minute).
"""

from __future__ import annotations

import argparse
import json
import resource
import time

from cpgbench_scripts._cli import CommandParser, HelpFormatter, run, worker_count


def env_rate(env_id: str, fast: bool, steps: int) -> float:
    import gymnasium
    import numpy as np
    import pybullet_envs_gymnasium  # noqa: F401  (registers the stock envs)

    from cpgbench.envs import make_env

    env = make_env(env_id) if fast else gymnasium.make(env_id)
    rng = np.random.default_rng(0)
    acts = rng.uniform(-1, 1, (steps,) + env.action_space.shape).astype(np.float32)
    env.reset(seed=0)
    for a in acts[:200]:  # warm up
        env.step(a)
    env.reset(seed=0)
    t0 = time.perf_counter()
    for a in acts:
        r = env.step(a)
        if r[2] or r[3]:
            env.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def vec_rate(env_id: str, workers: int, steps: int, n: int = 8) -> float:
    import numpy as np

    from cpgbench.vector import BatchVectorEnv

    v = BatchVectorEnv(env_id, n, workers=workers)
    v.reset(seed=0)
    a = np.random.default_rng(0).uniform(-1, 1, (n, v.single_action_space.shape[0]))
    for _ in range(10):
        v.step(a)
    t0 = time.perf_counter()
    for _ in range(steps // n):
        v.step(a)
    dt = time.perf_counter() - t0
    v.close()
    return (steps // n) * n / dt


def ours_ppo_rate(variant: str, timesteps: int, workers: int, recipe: str = "thesis") -> dict:
    import tempfile

    from learned.config import table_defaults
    from learned.trainer import Trainer

    cfg = table_defaults("AntBulletEnv-v0", variant, recipe=recipe, timesteps=timesteps, workers=workers,
                         checkpoint_every=10**6)
    with tempfile.TemporaryDirectory() as d:
        tr = Trainer(cfg, d, progress=False)
        tr.train()
        rows = tr._rows
    # the training loop's own time (collect + update per update), not process start-up or the final plot
    upd = sum(r["update_s"] for r in rows)
    loop = upd + sum(r["collect_s"] for r in rows)
    return {"steps_per_s": timesteps / loop, "update_s_per_sample": upd / timesteps}


def _sb3_env():
    import gymnasium
    import pybullet_envs_gymnasium  # noqa: F401

    return gymnasium.make("AntBulletEnv-v0")


def sb3_ppo_rate(timesteps: int, workers: int) -> dict | None:
    try:
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize
    except ImportError:
        return None
    torch.set_num_threads(1)
    # SB3's own best here: its SubprocVecEnv pays a pipe round trip per env per step, slower than in-process
    cls = SubprocVecEnv if workers < 0 else DummyVecEnv
    venv = VecNormalize(make_vec_env(_sb3_env, n_envs=8, seed=0, vec_env_cls=cls))
    model = PPO("MlpPolicy", venv, n_steps=512, batch_size=128, n_epochs=10, learning_rate=5e-5, clip_range=0.2,
                gae_lambda=0.95, gamma=0.99, seed=0, verbose=0,
                policy_kwargs=dict(net_arch=dict(pi=[256, 256], vf=[64, 64]), activation_fn=torch.nn.Tanh))
    from stable_baselines3.common.callbacks import BaseCallback

    class CollectTimer(BaseCallback):
        collect = 0.0

        def _on_rollout_start(self):
            self._t = time.perf_counter()

        def _on_rollout_end(self):
            CollectTimer.collect += time.perf_counter() - self._t

        def _on_step(self):
            return True

    t0 = time.perf_counter()
    model.learn(total_timesteps=timesteps, callback=CollectTimer())
    dt = time.perf_counter() - t0
    venv.close()
    return {"steps_per_s": timesteps / dt, "update_s_per_sample": (dt - CollectTimer.collect) / timesteps}


def cpg_rate(workers: int, popsize: int, steps: int) -> float:
    import numpy as np

    from baselines.optimize import OptimizeConfig, evaluate_population
    from cpgbench.executor import make_executor

    cfg = OptimizeConfig(steps=steps, popsize=popsize, omegas=(10.0, 25.0), reset_seeds=(0,))
    X = np.random.default_rng(0).uniform(0.3, 0.7, (popsize, 9))
    with make_executor("local", workers) as ex:
        evaluate_population(cfg, X[:2], ex)  # warm up the pool
        t0 = time.perf_counter()
        evaluate_population(cfg, X, ex)
        dt = time.perf_counter() - t0
    return popsize / dt, popsize * len(cfg.omegas) * steps / dt


def make_parser() -> argparse.ArgumentParser:
    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--quick", action="store_true", help="short measurements (a smoke run; ratios are noisier)")
    ap.add_argument("--workers", type=worker_count, default=2, help="worker processes of the parallel measurements")
    ap.add_argument("--json", default=None, metavar="FILE", help="also write the table to this JSON file")
    return ap


def main(argv: list[str] | None = None) -> None:
    a = make_parser().parse_args(argv)
    q = a.quick
    env_steps, vec_steps = (2000, 2000) if q else (10000, 16000)
    ppo_steps = 8192 if q else 81920
    rows = []

    def add(name, value, unit="env-steps/s"):
        rows.append((name, value, unit))
        print(f"{name:<48} {value:>12.1f} {unit}", flush=True)

    for env_id in ("AntBulletEnv-v0", "HalfCheetahBulletEnv-v0"):
        s, f = env_rate(env_id, False, env_steps), env_rate(env_id, True, env_steps)
        add(f"{env_id} stock gymnasium.make", s)
        add(f"{env_id} cpgbench fast make_env", f)
        add(f"{env_id} ratio fast / stock", f / s, "x")
    v0, vw = vec_rate("AntBulletEnv-v0", 0, vec_steps), vec_rate("AntBulletEnv-v0", a.workers, vec_steps)
    add("Ant 8 envs in-process", v0)
    add(f"Ant 8 envs over {a.workers} workers", vw)
    add(f"ratio {a.workers} workers / in-process", vw / v0, "x")
    sb3 = sb3_ppo_rate(ppo_steps, a.workers)
    # the CVAE twice: Table 4.2's recipe as printed (encodes o_t and o_{t-1}) and the default clock recipe
    for variant, recipe, name in (("mlp", "thesis", "mlp"), ("cvae", "thesis", "cvae"),
                                  ("cvae", "clock", "cvae-clock")):
        r = ours_ppo_rate(variant, ppo_steps, a.workers, recipe)
        add(f"PPO ours {name} (training)", r["steps_per_s"])
        add(f"PPO ours {name} update time per sample", r["update_s_per_sample"] * 1e6, "us")
        if sb3:
            add(f"ratio ours {name} / SB3", r["steps_per_s"] / sb3["steps_per_s"], "x")
    if sb3:
        add("PPO Stable-Baselines3 (training)", sb3["steps_per_s"])
        add("PPO Stable-Baselines3 update time per sample", sb3["update_s_per_sample"] * 1e6, "us")
    else:
        print("Stable-Baselines3 not installed: pip install -e '.[bench]' for the SB3 rows")
    pop = 8 if q else 12
    c1, c2 = cpg_rate(1, pop, 1000), cpg_rate(2, pop, 1000)
    add("CPG candidates/s, 1 worker", c1[0], "cand/s")
    add("CPG candidates/s, 2 workers", c2[0], "cand/s")
    add("CPG ratio 2 / 1 workers", c2[0] / c1[0], "x")
    # a generation's wall time vs the ideal (simulated episode time / workers), episode time from 1 worker
    add("CPG generation time / (episode time / 2 workers)", (1 / c2[0]) / ((1 / c1[0]) / 2), "x")
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    rss_c = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024
    add("peak RSS (this process)", rss, "MiB")
    add("peak RSS (largest child)", rss_c, "MiB")
    if a.json:
        with open(a.json, "w") as f:
            json.dump([{"row": n, "value": v, "unit": u} for n, v, u in rows], f, indent=2)


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
