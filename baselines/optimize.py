"""CMA-ES optimization of the trot CPG's parameters on forward progress over a distribution of omega.

Objective (thesis Sec. 4.4): the expected cumulative ``progress`` reward (no torque penalty) over omega drawn
uniformly from ``omegas``, each omega run from every reset seed in ``reset_seeds``, ``steps`` control steps
per episode, accumulation stopping at a fall.  pycma minimises, so it is given the negative.  Parameters are
searched scaled to [0, 1] with pycma's bounds.  Every (candidate, omega, seed) episode is one task on the
executor, so a population is spread evenly over the workers; ``workers=0`` is serial and deterministic.

Resume.  The optimizer state is the list of every generation's candidates and fitnesses
(``es_state.npz``, written atomically after each generation).  ``--resume`` rebuilds pycma from the same seed
and replays ask/tell with the stored fitnesses — no simulation, bit-for-bit the same state, and a check that
the replayed candidates equal the stored ones.  No pickles.
"""

from __future__ import annotations

import csv
import json
import os
import time
from dataclasses import asdict, dataclass, field

import cma
import numpy as np
from tqdm import tqdm

from baselines.cpg import ENV_ID, PARAM_NAMES, CPGConfig, CPGController, params_from_unit, params_to_unit
from cpgbench.errors import CpgbenchError, check_omegas
from cpgbench.evaluator import EpisodeTask, run_episode
from cpgbench.executor import make_executor
from cpgbench.io import atomic_savez, atomic_write_json, atomic_write_text, git_commit, provenance

# a hand-set starting point: a modest trot (CMA-ES picks directions and sizes from here)
INITIAL_PARAMS = {
    "hip_amp_front": 0.3, "hip_amp_hind": 0.3, "hip_offset_front": 0.0, "hip_offset_hind": 0.0,
    "ankle_amp_front": 0.3, "ankle_amp_hind": 0.3, "ankle_offset_front": 1.0, "ankle_offset_hind": 1.0,
    "ankle_phase": 1.57,
}


@dataclass(frozen=True)
class OptimizeConfig:
    env_id: str = ENV_ID
    omegas: tuple[float, ...] = (10.0, 15.0, 20.0, 25.0)
    reset_seeds: tuple[int, ...] = (0, 1)
    steps: int = 1000
    popsize: int = 12
    generations: int = 30
    sigma0: float = 0.2
    seed: int = 1
    cpg: CPGConfig = field(default_factory=CPGConfig)

    def __post_init__(self):
        if self.env_id != ENV_ID:
            raise CpgbenchError(f"the trot CPG is defined for {ENV_ID} only, not {self.env_id!r}")
        check_omegas(self.omegas)
        if len(self.reset_seeds) < 1:
            raise CpgbenchError("give at least one reset seed")
        for name in ("steps", "popsize", "generations"):
            if getattr(self, name) < 1:
                raise CpgbenchError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.popsize < 2:
            raise CpgbenchError("popsize must be >= 2 for CMA-ES")
        if not 0 < self.sigma0 <= 1:
            raise CpgbenchError(f"sigma0 must be in (0, 1] (parameters are scaled to [0, 1]), got {self.sigma0}")

    @staticmethod
    def from_dict(d: dict) -> OptimizeConfig:
        d = dict(d)
        d["cpg"] = CPGConfig(**d.get("cpg", {}))
        d["omegas"] = tuple(d["omegas"])
        d["reset_seeds"] = tuple(d["reset_seeds"])
        return OptimizeConfig(**d)


def _new_es(cfg: OptimizeConfig) -> cma.CMAEvolutionStrategy:
    x0 = np.clip(params_to_unit(INITIAL_PARAMS), 0.05, 0.95)
    opts = {"seed": cfg.seed, "popsize": cfg.popsize, "bounds": [0.0, 1.0], "verbose": -9, "maxiter": 10**9,
            "tolfun": 0, "tolx": 0, "tolstagnation": 10**9, "tolflatfitness": 10**9}
    return cma.CMAEvolutionStrategy(x0, cfg.sigma0, opts)


def candidate_tasks(cfg: OptimizeConfig, X: np.ndarray) -> list[EpisodeTask]:
    tasks = []
    for z in X:
        ctrl = CPGController(params_from_unit(z), cfg.cpg)
        tasks += [EpisodeTask(ctrl, cfg.env_id, w, s, cfg.steps) for w in cfg.omegas for s in cfg.reset_seeds]
    return tasks


def evaluate_population(cfg: OptimizeConfig, X: np.ndarray, executor) -> tuple[np.ndarray, np.ndarray]:
    """Fitness (mean progress return) of each candidate, and its (candidate, omega) mean progress."""
    recs = executor.map(run_episode, candidate_tasks(cfg, X))
    prog = np.array([r["progress_return"] for r in recs]).reshape(len(X), len(cfg.omegas), len(cfg.reset_seeds))
    per_omega = prog.mean(axis=2)
    return per_omega.mean(axis=1), per_omega


def _write_history(path: str, rows: list[dict]) -> None:
    cols = ["generation", "evaluations", "best_fitness", "gen_best", "gen_mean", "sigma", "wall_s"]
    tmp = path + ".tmp"
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)
    os.replace(tmp, path)


def plot_convergence(rows: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = [r["generation"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(g, [r["best_fitness"] for r in rows], label="best so far")
    ax.plot(g, [r["gen_best"] for r in rows], ".", label="generation best", alpha=0.6)
    ax.plot(g, [r["gen_mean"] for r in rows], label="generation mean", alpha=0.6)
    ax.set_xlabel("generation")
    ax.set_ylabel("mean progress return (1000 steps)")
    ax.set_title("CMA-ES on the trot CPG")
    ax.legend()
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def optimize(cfg: OptimizeConfig, out: str, workers: int = 2, executor_kind: str = "local",
             resume: bool = False, ray_address: str | None = None, progress: bool = True) -> dict:
    """Run (or resume) CMA-ES; writes cpg.json, history.csv, convergence.png and es_state.npz to ``out``."""
    code_commit = git_commit()  # the code that runs is the code at start: HEAD may move during a long run
    state_path = os.path.join(out, "es_state.npz")
    cfg_path = os.path.join(out, "config.json")
    X_all, F_all, P_all, rows = [], [], [], []
    wall0 = 0.0
    if resume:
        if not os.path.exists(state_path) or not os.path.exists(cfg_path):
            raise CpgbenchError(f"--resume: no optimizer state in {out} (es_state.npz and config.json)")
        with open(cfg_path) as f:
            saved = OptimizeConfig.from_dict(json.load(f)["optimize"])
        if asdict(saved) | {"generations": 0} != asdict(cfg) | {"generations": 0}:
            raise CpgbenchError(f"--resume: {out} was run with a different config; resume with the same options")
        z = np.load(state_path)
        X_all, F_all, P_all = list(z["X"]), list(z["F"]), list(z["P"])
        with open(os.path.join(out, "history.csv")) as f:
            rows = [{k: float(v) if k not in ("generation", "evaluations") else int(v) for k, v in r.items()}
                    for r in csv.DictReader(f)]
        wall0 = rows[-1]["wall_s"] if rows else 0.0
    os.makedirs(out, exist_ok=True)
    atomic_write_json(cfg_path, {"optimize": asdict(cfg), "workers": workers, "executor": executor_kind})
    es = _new_es(cfg)
    for X, F in zip(X_all, F_all):  # replay: the same seed asks the same candidates
        Xa = np.array(es.ask())
        if not np.array_equal(Xa, X):
            raise CpgbenchError(f"--resume: replayed candidates differ from {state_path}; the state does not match")
        es.tell(list(Xa), list(-F))
    t_start = time.time() - wall0
    ex = make_executor(executor_kind, workers, ray_address)
    bar = tqdm(total=cfg.generations, initial=len(F_all), desc="CMA-ES", disable=not progress, unit="gen")
    try:
        for gen in range(len(F_all), cfg.generations):
            X = np.array(es.ask())
            F, P = evaluate_population(cfg, X, ex)
            es.tell(list(X), list(-F))
            X_all.append(X), F_all.append(F), P_all.append(P)
            best = max(float(f.max()) for f in F_all)
            rows.append({"generation": gen + 1, "evaluations": (gen + 1) * cfg.popsize, "best_fitness": best,
                         "gen_best": float(F.max()), "gen_mean": float(F.mean()), "sigma": float(es.sigma),
                         "wall_s": round(time.time() - t_start, 2)})
            atomic_savez(state_path, X=np.array(X_all), F=np.array(F_all), P=np.array(P_all))
            _write_history(os.path.join(out, "history.csv"), rows)
            bar.set_postfix(best=f"{best:.1f}", mean=f"{F.mean():.1f}", sigma=f"{es.sigma:.3f}")
            bar.update(1)
    finally:
        bar.close()
        ex.close()
    return write_result(cfg, out, X_all, F_all, P_all, rows, workers, executor_kind, code_commit)


def write_result(cfg, out, X_all, F_all, P_all, rows, workers, executor_kind, code_commit: str | None = None) -> dict:
    Fs, Ps, Xs = np.concatenate(F_all), np.concatenate(P_all), np.concatenate(X_all)
    i = int(np.argmax(Fs))
    wall = rows[-1]["wall_s"] if rows else 0.0
    n_eval = len(Fs)
    episodes = n_eval * len(cfg.omegas) * len(cfg.reset_seeds)
    result = {
        "name": f"cpg-{cfg.cpg.form}",
        "env": cfg.env_id,
        "params": params_from_unit(Xs[i]),
        "param_order": list(PARAM_NAMES),
        "config": asdict(cfg.cpg),
        "optimize": asdict(cfg),
        "best_fitness": float(Fs[i]),
        "best_generation": int(i // cfg.popsize + 1),
        "per_omega_progress": {str(w): float(p) for w, p in zip(cfg.omegas, Ps[i])},
        "provenance": provenance(
            seed=cfg.seed, git_commit=code_commit or git_commit(), generations=len(F_all), evaluations=n_eval,
            episodes=episodes,
            env_steps=episodes * cfg.steps, wall_time_s=wall, workers=workers, executor=executor_kind,
            candidates_per_s=round(n_eval / wall, 3) if wall else None,
            env_steps_per_s=round(episodes * cfg.steps / wall, 1) if wall else None,
        ),
    }
    atomic_write_json(os.path.join(out, "cpg.json"), result)
    plot_convergence(rows, os.path.join(out, "convergence.png"))
    atomic_write_text(os.path.join(out, "README.md"), f"# {result['name']}\n\nbest fitness {Fs[i]:.1f} "
                      f"(generation {result['best_generation']}), {n_eval} candidates in {wall:.0f} s.\n"
                      f"Command: `{result['provenance']['command']}`\n")
    return result
