"""CMA-ES optimization of a robot's CPG parameters (:data:`baselines.cpg.GAITS`: the Ant's trot (the default),
pace, bound and walk, the HalfCheetah's bound) on forward progress, or on the env's full reward, over a
distribution of omega.

Objective.  ``progress`` (the default, thesis Sec. 4.4): the expected cumulative ``progress`` reward (no torque
penalty); ``reward``: the expected cumulative reward of the env, the progress plus the alive bonus and the
electricity (torque) and joint-limit costs (the thesis: the CPG "fails to walk if the torque penalty is
added").  Either over omega drawn uniformly from ``omegas``, each omega run from every reset seed in
``reset_seeds``, ``steps`` control steps per episode, accumulation stopping at a fall.  pycma minimises, so it
is given the negative.  Parameters are
searched scaled to [0, 1] with pycma's bounds.  Every (candidate, omega, seed) episode is one task on the
executor, so a population is spread evenly over the workers; ``workers=0`` is serial and deterministic.

A run folder is never overwritten: a fresh run needs an ``out`` that is absent or empty, checked (with every
other input) before anything is written; ``config.json`` records the executor and workers that really ran.

Resume.  The optimizer state is the list of every generation's candidates and fitnesses
(``es_state.npz``, written atomically after each generation).  ``--resume`` rebuilds pycma from the same seed
and replays ask/tell with the stored fitnesses — no simulation, bit-for-bit the same state, and a check that
the replayed candidates equal the stored ones.  No pickles.
"""

from __future__ import annotations

import csv
import os
import sys
import time
from dataclasses import asdict, dataclass, field

import cma
import numpy as np
from tqdm import tqdm

from baselines.cpg import (
    ENV_ID,
    TROT_INITIAL_PARAMS,
    CPGConfig,
    CPGController,
    cpg_design,
    params_from_unit,
    params_to_unit,
)
from cpgbench.errors import CpgbenchError, check_omegas
from cpgbench.evaluator import EpisodeTask, run_episode
from cpgbench.executor import make_executor
from cpgbench.io import (
    LOCK_NAME,
    atomic_copy,
    atomic_path,
    atomic_savez,
    atomic_write_json,
    atomic_write_text,
    check_writable_folder,
    git_commit,
    provenance,
    run_lock,
)

# the Ant's hand-set starting point, a modest trot (each design's is ``cpg_design(env_id).initial_params``)
INITIAL_PARAMS = TROT_INITIAL_PARAMS
# objective: the episode record's key it averages (progress: the thesis's; reward: the env's full reward)
OBJECTIVES = {"progress": "progress_return", "reward": "total_return"}
OBJECTIVE_WORDS = {
    "progress": "mean progress return",
    "reward": "mean reward return (progress, alive, electricity and joint-limit terms)",
}
YLABELS = {"progress": "mean progress return ({steps} steps)",
           "reward": "mean reward return ({steps} steps)"}  # the env's full reward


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
    objective: str = "progress"  # OBJECTIVES
    cpg: CPGConfig = field(default_factory=CPGConfig)

    def __post_init__(self):
        gait = self.cpg.get("gait", "") if isinstance(self.cpg, dict) else self.cpg.gait  # (a dict: as read)
        cpg_design(self.env_id, gait)  # a one-line error for an env without a CPG, or without this gait
        if self.objective not in OBJECTIVES:
            raise CpgbenchError(f"unknown objective {self.objective!r}; choose one of {', '.join(OBJECTIVES)}")
        check_omegas(self.omegas)
        if len(self.reset_seeds) < 1:
            raise CpgbenchError("give at least one reset seed")
        if any(int(s) != s or s < 0 for s in self.reset_seeds):
            raise CpgbenchError(f"reset seeds must be integers >= 0, got {list(self.reset_seeds)}")
        if int(self.seed) != self.seed or self.seed < 1:  # pycma takes seed 0 (or None) as "seed from the clock"
            raise CpgbenchError(f"the CMA-ES seed must be an integer >= 1 (0 would seed from the clock and "
                                f"break exact resume), got {self.seed}")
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


# what a run folder holds (README.md is the one-paragraph summary)
RUN_FILES = ("cpg.json", "history.csv", "convergence.png", "es_state.npz", "config.json", "README.md")


def _flat(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        out.update(_flat(v, f"{prefix}{k}.") if isinstance(v, dict) else {f"{prefix}{k}": v})
    return out


def check_out(cfg: OptimizeConfig, out: str, resume: bool) -> None:
    """Raise unless ``out`` can take this run: absent or empty for a fresh one; for ``resume``, a folder whose
    config.json is this config (``generations`` aside), every field of :class:`OptimizeConfig` there and of
    its default's type (:func:`cpgbench.schema.require_fields`).  Reads only."""
    cfg_path = os.path.join(out, "config.json")
    if not resume:
        if os.path.isdir(out) and set(os.listdir(out)) - {LOCK_NAME}:
            if any(os.path.exists(os.path.join(out, f)) for f in RUN_FILES):
                raise CpgbenchError(f"{out} holds a run already: continue it with --resume, or choose another --out")
            raise CpgbenchError(f"{out} is not empty (and holds no run): choose another --out")
        if os.path.exists(out) and not os.path.isdir(out):
            raise CpgbenchError(f"{out} is a file, not a folder: choose another --out")
        return
    if not os.path.exists(cfg_path):
        raise CpgbenchError(f"--resume: no optimizer state in {out} (no config.json): start it without --resume")
    # every field there and typed like its default (a missing key, a string for a number, a bare NaN, a list for
    # an object: one line naming config.json and the field), no unknown one; the fields added after a run's
    # config.json was written may be absent (their defaults are what the code before them ran)
    from cpgbench.io import read_json
    from cpgbench.schema import require_fields, require_keys

    added_later = ("objective", "cpg.gait")
    try:
        data = read_json(cfg_path, "no optimizer state in {path}", "{path} is not a CMA-ES run's config ({exc})")
        stored = require_keys(data, f"{cfg_path}:", required=("optimize",), others=True)["optimize"]
        require_fields(stored, OptimizeConfig, f"{cfg_path}: optimize", may_lack=added_later)
        saved = OptimizeConfig.from_dict(stored)
    except CpgbenchError as exc:  # OptimizeConfig's own checks (ranges) too
        raise CpgbenchError(f"--resume: {exc if cfg_path in str(exc) else f'{cfg_path}: {exc}'}") from None
    except (ValueError, KeyError, TypeError) as exc:  # anything the checks above let through
        raise CpgbenchError(f"--resume: {cfg_path} is not a CMA-ES run's config ({type(exc).__name__}: "
                            f"{exc})") from None
    there, here = _flat(asdict(saved)), _flat(asdict(cfg))
    diff = [f"{k} {there.get(k)} there, {here.get(k)} here" for k in sorted(set(there) | set(here))
            if k != "generations" and there.get(k) != here.get(k)]
    if diff:
        raise CpgbenchError(f"--resume: {out} was run with a different config ({'; '.join(diff)}); "
                            f"resume with the same options")
    if not os.path.exists(os.path.join(out, "es_state.npz")) and os.path.exists(os.path.join(out, "history.csv")):
        raise CpgbenchError(f"--resume: {out} has history.csv but no es_state.npz; the state is lost")


PREV_STATE = "es_state.prev.npz"  # the state before the last one


def _load_state(out: str) -> tuple[list, list, list, list[dict], bool]:
    """The stored generations (none when the run stopped before its first one finished), and whether they
    came from :data:`PREV_STATE`: a damaged ``es_state.npz`` (cut short, overwritten) falls back, with a
    one-line warning, on the copy of the state before it that each write keeps, and the generation it lacks is
    run again (the same seed asks the same candidates, so the run ends as it would have)."""
    state_path, prev_path = os.path.join(out, "es_state.npz"), os.path.join(out, PREV_STATE)
    if not os.path.exists(state_path):
        return [], [], [], [], False

    def read(path):
        with np.load(path, allow_pickle=False) as z:
            return list(z["X"]), list(z["F"]), list(z["P"])

    fell_back = False
    try:
        X_all, F_all, P_all = read(state_path)
    except Exception as exc:  # numpy raises several types for a cut or foreign file
        damaged = f"{state_path} is damaged ({type(exc).__name__})"
        if not os.path.exists(prev_path):
            raise CpgbenchError(f"--resume: {damaged}; the run cannot continue from it") from None
        try:
            X_all, F_all, P_all = read(prev_path)
        except Exception as exc2:  # noqa: BLE001 - the same: any failure to read it
            raise CpgbenchError(f"--resume: {damaged}, and so is {prev_path} ({type(exc2).__name__}); the run "
                                "cannot continue from them") from None
        fell_back = True
        print(f"warning: {damaged}; resuming from the state before it, {prev_path} (generation {len(F_all) + 1} "
              "is run again)", file=sys.stderr, flush=True)
    hist = os.path.join(out, "history.csv")
    try:
        with open(hist) as f:
            rows = [{k: float(v) if k not in ("generation", "evaluations") else int(v) for k, v in r.items()}
                    for r in csv.DictReader(f)]
    except (OSError, ValueError, TypeError) as exc:
        raise CpgbenchError(f"--resume: {hist} is missing or damaged ({type(exc).__name__})") from None
    n = min(len(F_all), len(rows))  # a stop between the two writes: redo that generation
    return X_all[:n], F_all[:n], P_all[:n], rows[:n], fell_back


def _new_es(cfg: OptimizeConfig) -> cma.CMAEvolutionStrategy:
    x0 = np.clip(params_to_unit(cpg_design(cfg.env_id).initial_params, cfg.env_id), 0.05, 0.95)
    opts = {"seed": cfg.seed, "popsize": cfg.popsize, "bounds": [0.0, 1.0], "verbose": -9, "maxiter": 10**9,
            "tolfun": 0, "tolx": 0, "tolstagnation": 10**9, "tolflatfitness": 10**9}
    return cma.CMAEvolutionStrategy(x0, cfg.sigma0, opts)


def candidate_tasks(cfg: OptimizeConfig, X: np.ndarray) -> list[EpisodeTask]:
    tasks = []
    for z in X:
        ctrl = CPGController(params_from_unit(z, cfg.env_id), cfg.cpg, env_id=cfg.env_id)  # cfg.cpg.gait's
        tasks += [EpisodeTask(ctrl, cfg.env_id, w, s, cfg.steps) for w in cfg.omegas for s in cfg.reset_seeds]
    return tasks


def evaluate_population(cfg: OptimizeConfig, X: np.ndarray, executor,
                        progress=None) -> tuple[np.ndarray, np.ndarray]:
    """Fitness of each candidate (``cfg.objective``'s mean return), and its per-omega means: for ``progress``
    the (candidate, omega) mean progress; for ``reward`` (candidate, 2, omega), the mean progress and the mean
    reward (``es_state.npz`` keeps them as ``P``).  ``progress(i, record)`` is called as each episode finishes."""
    recs = executor.map(run_episode, candidate_tasks(cfg, X), progress=progress)
    shape = (len(X), len(cfg.omegas), len(cfg.reset_seeds))
    prog = np.array([r["progress_return"] for r in recs]).reshape(shape)
    per_omega = prog.mean(axis=2)
    if cfg.objective == "progress":
        return per_omega.mean(axis=1), per_omega
    rew = np.array([r[OBJECTIVES[cfg.objective]] for r in recs]).reshape(shape).mean(axis=2)
    return rew.mean(axis=1), np.stack([per_omega, rew], axis=1)


def per_omega_tables(cfg: OptimizeConfig, P: np.ndarray) -> dict[str, np.ndarray]:
    """One candidate's per-omega means from its row of :func:`evaluate_population`'s second array, by name."""
    if cfg.objective == "progress":
        return {"per_omega_progress": P}
    return {"per_omega_progress": P[0], f"per_omega_{cfg.objective}": P[1]}


def _write_history(path: str, rows: list[dict]) -> None:
    cols = ["generation", "evaluations", "best_fitness", "gen_best", "gen_mean", "sigma", "wall_s"]
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols)
        w.writeheader()
        w.writerows(rows)


def plot_convergence(rows: list[dict], path: str, title: str = "CMA-ES on the trot CPG", steps: int = 1000,
                     objective: str = "progress") -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    g = [r["generation"] for r in rows]
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(g, [r["best_fitness"] for r in rows], label="best so far")
    ax.plot(g, [r["gen_best"] for r in rows], ".", label="generation best", alpha=0.6)
    ax.plot(g, [r["gen_mean"] for r in rows], label="generation mean", alpha=0.6)
    ax.set_xlabel("generation")
    ax.set_ylabel(YLABELS[objective].format(steps=steps))
    ax.set_title(title)
    ax.legend()
    fig.tight_layout()
    tmp = path + ".tmp.png"
    fig.savefig(tmp, dpi=110)
    plt.close(fig)
    os.replace(tmp, path)


def _replay(cfg: OptimizeConfig, X_all: list, F_all: list, state_path: str) -> cma.CMAEvolutionStrategy:
    es = _new_es(cfg)
    for X, F in zip(X_all, F_all):  # replay: the same seed asks the same candidates
        Xa = np.array(es.ask())
        if not np.array_equal(Xa, X):
            raise CpgbenchError(f"--resume: replayed candidates differ from {state_path}; the state does not match")
        es.tell(list(Xa), list(-F))
    return es


def optimize(cfg: OptimizeConfig, out: str, workers: int = 2, executor_kind: str = "local",
             resume: bool = False, ray_address: str | None = None, progress: bool = True) -> dict:
    """Run (or resume) CMA-ES; writes cpg.json, history.csv, convergence.png, es_state.npz, config.json and
    README.md to ``out``.  Every check (the folder, the stored state, the executor) runs before a write."""
    code_commit = git_commit()  # the code that runs is the code at start: HEAD may move during a long run
    check_out(cfg, out, resume)
    check_writable_folder(out)
    with run_lock(out):  # one run per folder
        return _optimize(cfg, out, workers, executor_kind, resume, ray_address, progress, code_commit)


def _optimize(cfg: OptimizeConfig, out: str, workers: int, executor_kind: str, resume: bool,
              ray_address: str | None, progress: bool, code_commit: str) -> dict:
    state_path, prev_path = os.path.join(out, "es_state.npz"), os.path.join(out, PREV_STATE)
    X_all, F_all, P_all, rows, fell_back = _load_state(out) if resume else ([], [], [], [], False)
    es = _replay(cfg, X_all, F_all, state_path)
    ex = make_executor(executor_kind, workers, ray_address)
    per_gen = cfg.popsize * len(cfg.omegas) * len(cfg.reset_seeds)
    bar = tqdm(total=cfg.generations * per_gen, initial=min(len(F_all), cfg.generations) * per_gen,
               desc="CMA-ES", unit="ep", disable=not progress, smoothing=0.05, dynamic_ncols=True)
    best = max((float(f.max()) for f in F_all), default=None)
    try:
        os.makedirs(out, exist_ok=True)
        atomic_write_json(os.path.join(out, "config.json"),
                          {"optimize": asdict(cfg), "workers": ex.workers, "executor": ex.kind})
        t_start = time.time() - (rows[-1]["wall_s"] if rows else 0.0)
        for gen in range(len(F_all), cfg.generations):
            bar.set_postfix({"gen": f"{gen + 1}/{cfg.generations}"} | ({} if best is None else {"best": f"{best:.1f}"}))
            X = np.array(es.ask())
            F, P = evaluate_population(cfg, X, ex, progress=lambda _i, _rec: bar.update(1))
            es.tell(list(X), list(-F))
            X_all.append(X), F_all.append(F), P_all.append(P)
            best = max(float(f.max()) for f in F_all)
            rows.append({"generation": gen + 1, "evaluations": (gen + 1) * cfg.popsize, "best_fitness": best,
                         "gen_best": float(F.max()), "gen_mean": float(F.mean()), "sigma": float(es.sigma),
                         "wall_s": round(time.time() - t_start, 2)})
            if os.path.exists(state_path) and not fell_back:  # the last good state, to fall back on should the
                atomic_copy(state_path, prev_path)  # new one be damaged (not a damaged one resumed over)
            fell_back = False
            _write_history(os.path.join(out, "history.csv"), rows)  # the state, renamed last, commits the step
            atomic_savez(state_path, X=np.array(X_all), F=np.array(F_all), P=np.array(P_all))
            bar.set_postfix({"gen": f"{gen + 1}/{cfg.generations}", "best": f"{best:.1f}"})
    finally:
        bar.close()
        ex.close()
    return write_result(cfg, out, X_all, F_all, P_all, rows, ex.workers, ex.kind, code_commit)


def write_result(cfg, out, X_all, F_all, P_all, rows, workers, executor_kind, code_commit: str | None = None) -> dict:
    Fs, Ps, Xs = np.concatenate(F_all), np.concatenate(P_all), np.concatenate(X_all)
    i = int(np.argmax(Fs))
    wall = rows[-1]["wall_s"] if rows else 0.0
    n_eval = len(Fs)
    episodes = n_eval * len(cfg.omegas) * len(cfg.reset_seeds)
    design = cpg_design(cfg.env_id, cfg.cpg.gait)
    objective = "" if cfg.objective == "progress" else f"-{cfg.objective}"  # the thesis's objective: no suffix
    result = {
        "name": f"{design.name}-{cfg.cpg.form}{objective}",
        "env": cfg.env_id,
        "params": params_from_unit(Xs[i], cfg.env_id),
        "param_order": list(design.param_names),
        "config": asdict(cfg.cpg),
        "optimize": asdict(cfg),
        "best_fitness": float(Fs[i]),
        "best_generation": int(i // cfg.popsize + 1),
        **{k: {str(w): float(p) for w, p in zip(cfg.omegas, v)} for k, v in per_omega_tables(cfg, Ps[i]).items()},
        "provenance": provenance(
            seed=cfg.seed, git_commit=code_commit or git_commit(), generations=len(F_all), evaluations=n_eval,
            episodes=episodes,
            env_steps=episodes * cfg.steps, wall_time_s=wall, workers=workers, executor=executor_kind,
            candidates_per_s=round(n_eval / wall, 3) if wall else None,
            env_steps_per_s=round(episodes * cfg.steps / wall, 1) if wall else None,
        ),
    }
    atomic_write_json(os.path.join(out, "cpg.json"), result)
    plot_convergence(rows, os.path.join(out, "convergence.png"), f"CMA-ES on the {cfg.env_id} {design.gait} CPG",
                     cfg.steps, cfg.objective)
    atomic_write_text(os.path.join(out, "README.md"), f"# {result['name']}\n\nbest fitness {Fs[i]:.1f} "
                      f"({OBJECTIVE_WORDS[cfg.objective]}; generation {result['best_generation']}), {n_eval} "
                      f"candidates in {wall:.0f} s.\n"
                      f"Command: `{result['provenance']['command']}`\n")
    return result
