#!/usr/bin/env python
"""Speed, measured side by side in one run on this machine: env-steps/s and the ratios that matter.

Rows: stock env vs fast env (one process); 8 envs in-process vs over W workers; training, each a whole command
as a user runs it (start-up, checkpoints and the final plot included): `train_learned.py` with its default recipe
and with `--variant mlp` against Stable-Baselines3 PPO with the same networks and Table 4.1 settings
(`sb3_reference.py`, needs the `bench` extra), on a short run and a long one; the default recipe at 2 workers and
in one process beside a busy neighbour process; CPG evaluations/s with 1 and 2 workers; peak RSS.

The long run is extrapolated from the short one and stated so: the short command's whole wall time plus the
remaining steps at its steady rate (its log's env steps over wall time from the third update on, checkpoints
included).  `--quick` runs a smaller version of each row (a smoke run, about two minutes).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import tempfile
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


HERE = os.path.dirname(os.path.abspath(__file__))
LONG_STEPS = 1_000_000  # the long run: the MLP reference's budget


def command_run(script: str, args: list[str], out: str) -> dict:
    """Run ``scripts/<script>`` as a user would (a fresh process, ``--out out``); its wall time and its log rows
    (``out/progress.csv``: env steps and the wall time at each update)."""
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, os.path.join(HERE, script), *args, "--out", out],
                          stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    wall = time.perf_counter() - t0
    if proc.returncode:
        raise RuntimeError(f"{script} failed: {proc.stderr.strip().splitlines()[-1:]}")
    with open(os.path.join(out, "progress.csv")) as f:
        rows = [(int(float(r["timesteps"])), float(r["wall_s"])) for r in csv.DictReader(f)]
    return {"wall_s": wall, "rows": rows}


def rates(run: dict, steps: int, long_steps: int = LONG_STEPS) -> tuple[float, float]:
    """(short, long) env-steps/s of a command run of ``steps`` steps: the short one measured (its whole wall time),
    the long one extrapolated (the short run's wall time plus ``long_steps - steps`` at the steady rate of its log
    from the third update on)."""
    (s0, w0), (s1, w1) = run["rows"][min(2, len(run["rows"]) - 2)], run["rows"][-1]
    steady = (s1 - s0) / (w1 - w0)
    return steps / run["wall_s"], long_steps / (run["wall_s"] + (long_steps - steps) / steady)


def training_rows(add, steps: int, workers: int) -> None:
    """Ours (default recipe, MLP) against SB3, short and long, each a whole command."""
    common = ["--timesteps", str(steps), "--workers", str(workers)]
    runs = {}
    with tempfile.TemporaryDirectory() as d:
        try:
            import stable_baselines3  # noqa: F401

            runs["SB3 PPO (MLP)"] = command_run("sb3_reference.py", ["--timesteps", str(steps)], os.path.join(d, "sb3"))
        except ImportError:
            print("Stable-Baselines3 not installed: pip install -e '.[bench]' for the SB3 rows")
        runs["ours mlp"] = command_run("train_learned.py", [*common, "--variant", "mlp"], os.path.join(d, "mlp"))
        runs["ours default recipe"] = command_run("train_learned.py", common, os.path.join(d, "default"))
    r = {name: rates(run, steps) for name, run in runs.items()}
    for name, (short, long) in r.items():
        add(f"train {name}, {steps:,} steps (short, measured)", short)
        add(f"train {name}, {LONG_STEPS:,} steps (long, extrapolated)", long)
    if "SB3 PPO (MLP)" in r:
        sb3 = r["SB3 PPO (MLP)"]
        for name in ("ours mlp", "ours default recipe"):
            add(f"ratio {name} / SB3, short", r[name][0] / sb3[0], "x")
            add(f"ratio {name} / SB3, long", r[name][1] / sb3[1], "x")


def busy_neighbour_rows(add, steps: int, workers: int, wait_s: float) -> None:
    """The default recipe at ``workers`` workers and in one process, beside one busy process (a spin loop,
    started ``wait_s`` seconds before, so that the load average shows it as a long job would)."""
    spin = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        t0 = time.time()
        while time.time() - t0 < wait_s and os.getloadavg()[0] < 0.9:
            time.sleep(2)
        with tempfile.TemporaryDirectory() as d:
            out = {}
            for w in (workers, 0):
                run = command_run("train_learned.py", ["--timesteps", str(steps), "--workers", str(w)],
                                  os.path.join(d, f"w{w}"))
                out[w] = steps / run["wall_s"]
    finally:
        spin.kill()
        spin.wait()
    add(f"busy neighbour: default recipe, {workers} workers, {steps:,} steps", out[workers])
    add(f"busy neighbour: default recipe, in-process (--workers 0), {steps:,} steps", out[0])
    add(f"busy neighbour: ratio {workers} workers / in-process", out[workers] / out[0], "x")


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
    ppo_steps, busy_steps = (16384, 8192) if q else (49152, 16384)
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
    training_rows(add, ppo_steps, a.workers)
    busy_neighbour_rows(add, busy_steps, a.workers, 10 if q else 90)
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
