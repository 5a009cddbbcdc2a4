#!/usr/bin/env python
"""Train Stable-Baselines3 PPO on Ant with the thesis's Table 4.1 settings and the same networks as the MLP
variant (needs the `bench` extra), logging the mean training episode return (last 100 episodes) per update to
OUT/progress.csv — the trusted reference the MLP variant is compared with, on the same machine."""

from __future__ import annotations

import argparse
import csv
import os
import time

from cpgbench_scripts._cli import CommandParser, HelpFormatter, run


def _env():
    import gymnasium
    import pybullet_envs_gymnasium  # noqa: F401

    return gymnasium.make("AntBulletEnv-v0")


def make_parser() -> argparse.ArgumentParser:
    ap = CommandParser(description=__doc__, formatter_class=HelpFormatter)
    ap.add_argument("--timesteps", type=int, default=1_000_000, help="training steps")
    ap.add_argument("--seed", type=int, default=0, help="training seed")
    ap.add_argument("--out", default="runs/sb3-ppo-s{seed}", help="the run's folder ({seed}: the training seed)")
    return ap


def main(argv: list[str] | None = None) -> None:
    a = make_parser().parse_args(argv)
    a.out = a.out.format(seed=a.seed)
    try:
        import numpy as np
        import torch
        from stable_baselines3 import PPO
        from stable_baselines3.common.callbacks import BaseCallback
        from stable_baselines3.common.env_util import make_vec_env
        from stable_baselines3.common.vec_env import VecNormalize
    except ImportError:
        from cpgbench.errors import CpgbenchError

        raise CpgbenchError("Stable-Baselines3 is not installed: pip install -e '.[bench]'") from None
    torch.set_num_threads(1)
    os.makedirs(a.out, exist_ok=True)
    venv = VecNormalize(make_vec_env(_env, n_envs=8, seed=a.seed))
    model = PPO("MlpPolicy", venv, n_steps=512, batch_size=128, n_epochs=10, learning_rate=5e-5, clip_range=0.2,
                gae_lambda=0.95, gamma=0.99, seed=a.seed, verbose=0,
                policy_kwargs=dict(net_arch=dict(pi=[256, 256], vf=[64, 64]), activation_fn=torch.nn.Tanh))
    rows, t0 = [], time.time()

    class Log(BaseCallback):
        def _on_rollout_end(self):
            eps = [e["r"] for e in self.model.ep_info_buffer]
            rows.append({"timesteps": self.num_timesteps, "wall_s": round(time.time() - t0, 1),
                         "ep_return": float(np.mean(eps)) if eps else float("nan")})
            with open(os.path.join(a.out, "progress.csv"), "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(rows[0]))
                w.writeheader()
                w.writerows(rows)

        def _on_step(self):
            return True

    model.learn(total_timesteps=a.timesteps, callback=Log())
    print(f"SB3 PPO: mean training return {rows[-1]['ep_return']:.1f} at {rows[-1]['timesteps']} steps, "
          f"{rows[-1]['wall_s']:.0f} s")


def cli(argv: list[str] | None = None) -> None:
    """The console command: ``main`` with one-line errors."""
    run(main, argv)


if __name__ == "__main__":
    cli()
