"""The early screen: train a seed to a checkpoint part way through its budget, check there whether its gait steps
at the oscillator's cycle at the top of p(omega), and go on with it only if it does; else start over with the next
seed (docs/recipes.md, "The early screen").

Measured on HalfCheetah (research/halfcheetah/seeds, "When the outcome is decided", where the counts are), where
a run's outcome varies from seed to seed: of the CVAE runs judged so far, 2 of the 25 whose deterministic gait at
the 0.86M checkpoint of a 2e6-step run stepped off the cycle at omega 20 or 25 passed held-out at the end, and
16 of the 27 on it did.  So the screen saves the compute of runs that would mostly fail; it does not
make a run on the cycle pass.  A
screened attempt costs the steps to its screen; ``restarts`` bounds how many are spent.

Where the run pays the phase-lock term with a switch at or after the screen (``--phase-lock-until``), the last
attempt may go on with another coefficient after the switch where its screen finds it off the cycle
(``then_off``, ``--phase-lock-then-off``): the screen then chooses the coefficient as well as the seed.  That is a
resume at the screen's checkpoint that changes only what is paid from there on, so the attempt is the run that
coefficient trains from the start (recorded in its ``config_changes``).

Layout: ``OUT/screen.json`` records every attempt; attempt k trains seed ``seed + SEED_STEP * k`` into
``OUT/seed<seed>`` (so no attempt replaces another), its screen's episodes in ``OUT/seed<seed>/screen.csv``.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

from cpgbench.errors import CpgbenchError
from cpgbench.evaluator import evaluate, write_csv
from cpgbench.io import atomic_write_json, read_json
from learned.config import TrainConfig

SCREEN_FRACTION = 0.43  # the screen's checkpoint: the first at or past this fraction of the budget (0.86M of 2e6)
ON_CYCLE = 0.10  # |observed / cycle - 1| at most this: an episode steps at the cycle
SEED_STEP = 1000  # attempt k trains seed + SEED_STEP * k
SCREEN_SEEDS = (0,)  # reset seeds of the screen's episodes
RECORD = "screen.json"


def screen_steps(cfg: TrainConfig) -> int:
    """The step count of the screen's checkpoint: the first checkpoint at or past :data:`SCREEN_FRACTION` of
    the budget."""
    every = cfg.checkpoint_every * cfg.num_envs * cfg.n_steps
    return math.ceil(SCREEN_FRACTION * cfg.timesteps / every) * every


def screen_omegas(cfg: TrainConfig) -> tuple[float, float]:
    """The omegas screened: two thirds of the way up p(omega)'s bounds and its top (20 and 25 for 10-25)."""
    lo, hi = cfg.omega_bounds
    return lo + (hi - lo) * 2.0 / 3.0, hi


def on_cycle(records: list[dict], tol: float = ON_CYCLE) -> bool:
    """Every episode steps within ``tol`` of the oscillator's cycle frequency (evaluator records)."""
    if not records:
        raise CpgbenchError("the screen has no episodes to judge")
    return all(abs(r["observed_omega"] / r["cycle_omega"] - 1.0) <= tol for r in records)


def attempt_seed(seed: int, attempt: int) -> int:
    return seed + SEED_STEP * attempt


def screen_checkpoint(path: str, omegas, steps: int = 1000, executor=None) -> tuple[bool, list[dict]]:
    """Whether the checkpoint's deterministic gait steps at the cycle at ``omegas`` (reset seeds
    :data:`SCREEN_SEEDS`), with the episodes' records."""
    from learned.policy import LearnedController

    recs = evaluate(LearnedController(path), list(omegas), SCREEN_SEEDS, steps, executor=executor)
    return on_cycle(recs), recs


def _summary(recs: list[dict]) -> dict:
    return {f"{r['omega']:g}": {"observed_omega": round(float(r["observed_omega"]), 3),
                                "cycle_omega": round(float(r["cycle_omega"]), 3),
                                "progress_return": round(float(r["progress_return"]), 1)} for r in recs}


def off_cycle_config(cfg: TrainConfig, then_off: float | None) -> TrainConfig:
    """The config the last attempt goes on with where its screen finds it off the cycle: ``cfg`` with
    ``then_off`` as the phase-lock coefficient after the switch (``cfg`` itself where ``then_off`` is None).  A
    one-line error, before any compute, where ``cfg`` has no switch or the switch comes before the screen (the
    change would have paid a rollout before it another coefficient)."""
    from learned.trainer import phase_lock_change

    if then_off is None:
        return cfg
    lock = cfg.phase_lock
    if lock is None or lock.until >= 1.0:
        raise CpgbenchError("--phase-lock-then-off goes with --phase-lock COEF --phase-lock-until FRACTION below 1")
    if not (math.isfinite(then_off) and then_off >= 0.0):
        raise CpgbenchError(f"--phase-lock-then-off must be >= 0, got {then_off}")
    off = replace(cfg, phase_lock=replace(lock, then=float(then_off)))
    phase_lock_change(cfg, off, screen_steps(cfg))  # the trainer's own check, run now: refused where the switch
    # comes before the screen (the record it returns is the trainer's to keep, at the resume)
    return off


def _load_record(out: str, cfg: TrainConfig, restarts: int, resume: bool, then_off: float | None) -> dict:
    path = os.path.join(out, RECORD)
    fresh = {"seed": cfg.seed, "restarts": restarts, "screen_steps": screen_steps(cfg),
             "omegas": list(screen_omegas(cfg)), "on_cycle_within": ON_CYCLE, "then_off": then_off, "attempts": [],
             "chosen": None}
    if not resume:
        return fresh
    if not os.path.exists(path):
        raise CpgbenchError(f"--resume: {out} holds no screened run (no {path})")
    rec = read_json(path, "{path}: not found", "{path}: not a screen record ({exc})")
    if rec.get("seed") != cfg.seed or rec.get("screen_steps") != fresh["screen_steps"]:
        raise CpgbenchError(f"{path} records seed {rec.get('seed')} screened at {rec.get('screen_steps')} steps; "
                            f"this command asks for seed {cfg.seed} at {fresh['screen_steps']}")
    if rec.get("then_off") != then_off:
        raise CpgbenchError(f"{path} records --phase-lock-then-off {rec.get('then_off')}; this command asks for "
                            f"{then_off}")
    if len(rec.get("attempts", [])) > restarts + 1:
        raise CpgbenchError(f"{path} records {len(rec['attempts'])} attempts; --restarts {restarts} allows "
                            f"{restarts + 1}")
    rec["restarts"] = restarts
    return rec


def screened_attempt(out: str, finished: bool = True) -> tuple[str, str]:
    """The attempt of the screened run in ``out`` that is trained to the end, as ``(folder, name)``: the folder
    ``OUT/seed<k>`` its ``screen.json`` names ``chosen``, and the name ``<OUT's folder name>-seed<k>`` (so the
    attempt's candidates are labelled by the run and the seed).  One-line errors where no attempt is chosen yet,
    or, with ``finished``, where the chosen one is still training."""
    path = os.path.join(out, RECORD)
    rec = read_json(path, "{path}: not found", "{path}: not a screen record ({exc})")
    chosen = rec.get("chosen")
    if not isinstance(chosen, str) or not chosen:
        raise CpgbenchError(f"{out} is a screened run with no attempt past its screen yet ({path}): resume it with "
                            f"train_learned.py --screen --resume")
    if finished and "total_steps" not in rec:
        raise CpgbenchError(f"{out}: its attempt {chosen} is still training ({path} has no total_steps): resume it "
                            f"with train_learned.py --screen --resume, or check its candidates so far with "
                            f"--candidates-only")
    return os.path.join(out, chosen), f"{os.path.basename(os.path.normpath(out))}-{chosen}"


def is_screened(out: str) -> bool:
    """Whether ``out`` is a screened run's folder (it holds ``screen.json``)."""
    return os.path.isfile(os.path.join(out, RECORD))


def train_screened(cfg: TrainConfig, out: str, restarts: int = 1, resume: bool = False, keep_every: int = 0,
                   progress: bool = True, executor=None, say=print, then_off: float | None = None) -> dict:
    """Train ``cfg`` under the early screen into ``out`` (module docstring); returns the screen record, whose
    ``chosen`` names the attempt trained to the end (the last attempt goes on whatever its screen says, with the
    phase-lock coefficient ``then_off`` after the switch where it is off the cycle and ``then_off`` is given)."""
    from learned.trainer import check_fresh_out, train

    if restarts < 0:
        raise CpgbenchError(f"--restarts must be >= 0, got {restarts}")
    stop, omegas = screen_steps(cfg), screen_omegas(cfg)
    if stop >= cfg.timesteps:
        raise CpgbenchError(f"the screen's checkpoint ({stop} steps) is not before the end of the budget "
                            f"({cfg.timesteps}): a screen needs a longer run or more frequent checkpoints")
    off_cfg = off_cycle_config(cfg, then_off)
    check_fresh_out(out, resume)
    rec = _load_record(out, cfg, restarts, resume, then_off)
    os.makedirs(out, exist_ok=True)
    for k in range(restarts + 1):
        seed = attempt_seed(cfg.seed, k)
        run_dir = os.path.join(out, f"seed{seed}")
        if k == len(rec["attempts"]):
            rec["attempts"].append({"seed": seed, "run": f"seed{seed}", "on_cycle": None})
        att = rec["attempts"][k]
        last = k == restarts
        if att["on_cycle"] is None:
            atomic_write_json(os.path.join(out, RECORD), rec)
            had = os.path.exists(os.path.join(run_dir, "checkpoint.pt"))
            train(replace(cfg, seed=seed), run_dir, resume=had, progress=progress, keep_every=keep_every,
                  stop_at=stop)
            ok, recs = screen_checkpoint(os.path.join(run_dir, "checkpoint.pt"), omegas, executor=executor)
            write_csv(recs, os.path.join(run_dir, "screen.csv"))
            att.update(on_cycle=ok, at_steps=stop, episodes=_summary(recs))
            atomic_write_json(os.path.join(out, RECORD), rec)
            seen = ", ".join(f"{r['observed_omega']:.1f} at omega {r['omega']:g} (cycle {r['cycle_omega']:.1f})"
                             for r in recs)
            then = ("" if ok or not last or then_off is None
                    else f"; going on at phase-lock coefficient {then_off:g} after the switch")
            say(f"screen of seed {seed} at {stop:,} steps: {'on' if ok else 'off'} the cycle ({seen} rad/s)"
                + ("" if ok or last else f"; starting over with seed {attempt_seed(cfg.seed, k + 1)}") + then)
        if att["on_cycle"] or last:
            go = cfg if att["on_cycle"] else off_cfg
            rec["chosen"] = att["run"]
            if go.phase_lock is not None:
                att["phase_lock_then"] = go.phase_lock.then
            atomic_write_json(os.path.join(out, RECORD), rec)
            train(replace(go, seed=seed), run_dir, resume=True, progress=progress, keep_every=keep_every)
            rec["total_steps"] = stop * k + cfg.timesteps
            atomic_write_json(os.path.join(out, RECORD), rec)
            return rec
    raise AssertionError("unreachable: the last attempt always goes on")
