"""Several training seeds of one config, in parallel on any executor, and a summary across seeds.

Each seed trains into ``out/seed<k>`` (resumable on its own), then is evaluated by the shared evaluator over
``eval_omegas``; the summary gives the mean and 95 % CI over seeds of the final training return and of the
omega-tracking metrics.  A seed task is a picklable top-level function of plain data, so the same seeds give
the same numbers on ``serial``, ``local`` and ``ray``.
"""

from __future__ import annotations

import os
from dataclasses import replace

from cpgbench.evaluator import evaluate, write_csv
from cpgbench.io import atomic_write_json
from cpgbench.stats import mean_ci, tracking
from learned.config import TrainConfig


def train_seed(task: dict) -> dict:
    """Train one seed (resuming if its checkpoint exists) and evaluate it; returns its summary row."""
    from learned.policy import LearnedController
    from learned.trainer import train

    cfg = TrainConfig.from_dict(task["config"])
    out = task["out"]
    resume = os.path.exists(os.path.join(out, "checkpoint.pt")) and task.get("resume", True)
    last = train(cfg, out, resume=resume, progress=False, keep_every=task.get("keep_every", 0))
    ctrl = LearnedController(os.path.join(out, "checkpoint.pt"))
    recs = evaluate(ctrl, task["eval_omegas"], range(task["eval_seeds"]), task["eval_steps"])
    write_csv(recs, os.path.join(out, "eval.csv"))
    trk = tracking(recs, ctrl.trained_omegas)
    return {"seed": cfg.seed, "out": out, "final_return": last.get("ep_return"), "timesteps": last.get("timesteps"),
            "eval_progress": sum(r["progress_return"] for r in recs) / len(recs),
            "falls": sum(r["fell"] for r in recs), **trk}


def train_seeds(cfg: TrainConfig, seeds, out: str, executor, eval_omegas, eval_seeds: int = 1,
                eval_steps: int = 1000, keep_every: int = 0) -> dict:
    tasks = [{"config": replace(cfg, seed=s, workers=0).to_dict(), "out": os.path.join(out, f"seed{s}"),
              "eval_omegas": list(eval_omegas), "eval_seeds": eval_seeds, "eval_steps": eval_steps,
              "keep_every": keep_every} for s in seeds]
    rows = executor.map(train_seed, tasks)
    keys = [k for k in rows[0] if k not in ("seed", "out") and isinstance(rows[0][k], (int, float))
            and not isinstance(rows[0][k], bool)]
    summary = {"config": cfg.to_dict(), "seeds": list(seeds), "per_seed": rows,
               "mean_ci95": {k: mean_ci([r[k] for r in rows if r[k] is not None]) for k in keys}}
    os.makedirs(out, exist_ok=True)
    atomic_write_json(os.path.join(out, "seeds_summary.json"), summary)
    return summary
