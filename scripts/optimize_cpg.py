#!/usr/bin/env python
"""Optimize the trot CPG on Ant with CMA-ES (thesis Sec. 4.4).  Plain `python scripts/optimize_cpg.py` runs
the embedded default config (about 10 minutes on 2 cores) into runs/cpg."""

from __future__ import annotations

import argparse
import os
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from _cli import run  # noqa: E402


def main() -> None:
    from baselines.cpg import CPGConfig
    from baselines.optimize import OptimizeConfig, optimize
    from cpgbench.executor import EXECUTORS

    d, dc = OptimizeConfig(), CPGConfig()
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--env", default=d.env_id)
    ap.add_argument("--omegas", type=float, nargs="*", default=list(d.omegas))
    ap.add_argument("--reset-seeds", type=int, nargs="+", default=list(d.reset_seeds))
    ap.add_argument("--oscillator", choices=["thesis", "angular"], default=dc.form)
    ap.add_argument("--position-gain", type=float, default=dc.position_gain)
    ap.add_argument("--velocity-gain", type=float, default=dc.velocity_gain)
    ap.add_argument("--steps", type=int, default=d.steps)
    ap.add_argument("--popsize", type=int, default=d.popsize)
    ap.add_argument("--generations", type=int, default=d.generations)
    ap.add_argument("--sigma0", type=float, default=d.sigma0)
    ap.add_argument("--workers", type=int, default=2, help="0 = serial and deterministic")
    ap.add_argument("--executor", choices=EXECUTORS, default="local")
    ap.add_argument("--ray-address", default=None)
    ap.add_argument("--seed", type=int, default=d.seed)
    ap.add_argument("--out", default="runs/cpg")
    ap.add_argument("--resume", action="store_true")
    a = ap.parse_args()
    cpg = CPGConfig(form=a.oscillator, position_gain=a.position_gain, velocity_gain=a.velocity_gain)
    cfg = OptimizeConfig(env_id=a.env, omegas=tuple(a.omegas), reset_seeds=tuple(a.reset_seeds), steps=a.steps,
                         popsize=a.popsize, generations=a.generations, sigma0=a.sigma0, seed=a.seed, cpg=cpg)
    res = optimize(cfg, a.out, workers=a.workers, executor_kind=a.executor, resume=a.resume,
                   ray_address=a.ray_address)
    print(f"best fitness {res['best_fitness']:.1f}; per-omega progress "
          + ", ".join(f"{w}: {p:.0f}" for w, p in res["per_omega_progress"].items()))
    print(f"wrote {os.path.join(a.out, 'cpg.json')}")


if __name__ == "__main__":
    run(main)
