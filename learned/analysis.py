"""What a trained run does, in the numbers the project's bar asks for: does it walk, does its gait follow omega, do its
encoded states turn at the oscillator's frequency.

``encoded_rotation`` runs one episode and measures, pair by pair, the encoded state's mean angular velocity
(unwrapped phase over time) and its distance from the limit cycle; ``check_run`` evaluates a checkpoint over
omega with the shared evaluator and scores it against explicit criteria (a :class:`Criteria`, written beside
the result).  ``gait_maps`` (clock recipe) measures whether the policy plays one gait at every omega: the mean
action per clock-phase bin at each omega, and its correlation with the map at each trained omega.
``motion_spectrum`` measures how much of the policy's motion is at the clock's frequency.  A run is
judged on its own numbers: nothing here knows what the answer should be.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from cpgbench import metrics
from cpgbench.envs import make_env
from cpgbench.evaluator import evaluate
from cpgbench.robots import CONTROL_DT as DT
from cpgbench.stats import by_omega, tracking


@dataclass(frozen=True)
class Criteria:
    """The bar a run must meet: walks (progress >= min_progress and no fall at every walk omega), modulates (monotonic
    observed omega over the evaluation grid and slope vs cycle_omega >= min_slope), rotates (mean encoded
    angular velocity within max_rotation_err of cycle_omega at the trained omegas, measured over an episode of
    at least min_rotation_steps — a policy that falls at once has no rotation to speak of)."""

    walk_omegas: tuple[float, ...] = (10.0, 15.0, 20.0, 25.0)
    min_progress: float = 500.0
    min_slope: float = 0.5
    max_rotation_err: float = 0.25
    min_rotation_steps: int = 100


def _episode(ctrl, omega: float, steps: int, seed: int):
    """One episode of ``ctrl`` at ``omega``, up to ``steps`` steps or a fall: yields (t, obs, c_t, action) after
    each ``act`` (c_t: the clock state the step began with, ``None`` before the controller's first act or
    without a clock); ``ctrl.last_state`` and ``ctrl.clock`` then hold s_t and c_{t+1}."""
    env = make_env(ctrl.env_id, max_episode_steps=None, **ctrl.env_kwargs())
    try:
        obs, _ = env.reset(seed=seed)
        ctrl.reset(omega, seed)
        for t in range(steps):
            c = None if getattr(ctrl, "clock", None) is None else ctrl.clock[0].copy()
            action = ctrl.act(obs)
            yield t, obs, c, action
            obs, _, term, _, _ = env.step(action)
            if term:
                break
    finally:
        env.close()


def encoded_rotation(ctrl, omega: float, steps: int = 500, seed: int = 0) -> dict:
    """One episode of ``ctrl`` at ``omega``: per-pair mean angular velocity and radius error of s_t."""
    S = np.array([ctrl.last_state for _ in _episode(ctrl, omega, steps, seed)], dtype=float)
    r0 = ctrl.cfg.r0
    x, y = S[:, 0::2], S[:, 1::2]
    rel = np.abs(np.hypot(x, y) - r0) / r0
    ang = np.unwrap(np.arctan2(y, x), axis=0)
    ang_vel = (ang[-1] - ang[0]) / (DT * max(len(S) - 1, 1))
    cyc = ctrl.cycle_omega(omega)
    return {"omega": float(omega), "steps": len(S), "cycle_omega": float(cyc), "states": S,
            "angular_velocity": ang_vel.tolist(), "mean_angular_velocity": float(ang_vel.mean()),
            "rotation_rel_err": float(abs(ang_vel.mean() - cyc) / cyc),
            "mean_rel_radius_error": rel.mean(axis=0).tolist(), "max_rel_radius_error": rel.max(axis=0).tolist()}


def phase_map(phase: np.ndarray, actions: np.ndarray, bins: int = 16) -> np.ndarray:
    """Mean action per phase bin over [-pi, pi): (bins, act_dim), NaN rows for bins never visited."""
    idx = np.clip(((np.asarray(phase) + np.pi) % (2 * np.pi) / (2 * np.pi) * bins).astype(int), 0, bins - 1)
    out = np.full((bins, actions.shape[1]), np.nan)
    for b in range(bins):
        if (idx == b).any():
            out[b] = actions[idx == b].mean(0)
    return out


def map_correlation(a: np.ndarray, b: np.ndarray) -> float:
    """Pearson correlation of two phase maps over the bins both visited (1: the same gait shape)."""
    ok = np.isfinite(a).all(1) & np.isfinite(b).all(1)
    return float(np.corrcoef(a[ok].ravel(), b[ok].ravel())[0, 1]) if ok.sum() > 1 else float("nan")


def gait_maps(ctrl, omegas, steps: int = 600, skip: int = 100, seed: int = 0) -> dict:
    """Per omega, the policy's phase-to-action map after ``skip`` steps — each action binned by the phase of the
    clock state it was chosen for (c_{t+1}, pair 0) — and its correlation with the map at each trained omega;
    ``{}`` for a controller without a clock."""
    if getattr(ctrl.cfg, "recipe", None) != "clock" or ctrl.agent.rep is None:
        return {}
    maps = {}
    for w in sorted(set(float(x) for x in omegas) | set(ctrl.trained_omegas)):
        acts, phases = [], []
        for t, _, _, a in _episode(ctrl, w, steps, seed):
            if t >= skip:
                acts.append(a)
                phases.append(np.arctan2(ctrl.clock[0, 1], ctrl.clock[0, 0]))
        if len(acts) > 1:
            maps[w] = phase_map(np.array(phases), np.array(acts))
    return {w: {f"corr_{t:g}": map_correlation(m, maps[t]) for t in ctrl.trained_omegas if t in maps}
            for w, m in maps.items()}


PHASE_HARMONICS = 4  # harmonics of the clock phase in motion_spectrum's phase fits
SHARE_HALF_WIDTH = 1.0  # rad/s either side of cycle_omega: ~2.4 frequency bins of a 900-step window at dt 0.0165


def motion_spectrum(ctrl, omega: float, steps: int = 1000, skip: int = 100, seed: int = 0) -> dict:
    """One episode at ``omega``: after ``skip`` steps, where the policy's actions and its encoded states s_t have
    their spectral peak, and what share of their power lies within ``SHARE_HALF_WIDTH`` of ``cycle_omega``
    (a policy that keeps one gait for every omega can still put a small part of its motion at the
    clock's frequency, which an omega-conditioned encoder turns into a full-size rotation); and, for a clock
    recipe, the share of the actions' and of the normalized observation's variance that a function of the
    clock's phase explains (:func:`cpgbench.metrics.phase_explained`; what the clock-decoding term pays for).
    NaN where the episode is too short or there is no clock; ``steps`` counts the episode's steps, skipped ones
    included."""
    acts, states, nobs, phase, n = [], [], [], [], 0
    for t, obs, c, a in _episode(ctrl, omega, steps, seed):
        n = t + 1
        if t >= skip:
            acts.append(a)
            if getattr(ctrl, "last_state", None) is not None:
                states.append(np.array(ctrl.last_state, dtype=float))
            if c is not None:
                nobs.append(ctrl.norm.obs(obs[None])[0])
                phase.append(float(np.arctan2(c[1], c[0])))
    cyc = float(ctrl.cycle_omega(omega))
    out = {"omega": float(omega), "cycle_omega": cyc, "steps": n}
    for name, x in (("action", acts), ("state", states)):
        ok = len(x) >= 8
        out[f"{name}_peak"] = metrics.spectral_peak(np.array(x), DT) if ok else float("nan")
        out[f"{name}_share_cycle"] = (metrics.spectral_share(np.array(x), DT, cyc, SHARE_HALF_WIDTH) if ok
                                      else float("nan"))
    ok = len(phase) >= metrics.phase_fit_min_length(PHASE_HARMONICS)
    for name, x in (("action", acts[len(acts) - len(phase):]), ("obs", nobs)):
        out[f"{name}_phase_r2"] = (metrics.phase_explained(np.array(phase), np.array(x), PHASE_HARMONICS) if ok
                                   else float("nan"))
    return out


HEADING = 1  # sin(angle to the walk target) in the stock envs' observation (z, sin, cos, 0.3 v, roll, pitch, ...)


def _r2(x: np.ndarray, y: np.ndarray) -> float:
    """Share of y's variance a least-squares affine fit on x explains; NaN with fewer than 3 samples per fitted
    coefficient (an episode that ends early would otherwise be fitted, not read out)."""
    if len(y) < 3 * (x.shape[1] + 1):
        return float("nan")
    a = np.c_[x, np.ones(len(x))]
    coef, *_ = np.linalg.lstsq(a, y, rcond=None)
    return float(1.0 - (y - a @ coef).var() / y.var()) if y.var() > 0 else float("nan")


def heading_information(ctrl, omega: float, steps: int = 1000, seeds=(0, 1)) -> dict:
    """How much of the heading (sin of the angle to the walk target) a linear read-out recovers from what the
    clock-recipe policy is given of the robot: the encoding's deviation from the clock, s_t - c_t, against the
    (normalized) observation itself; over ``steps`` steps per reset seed."""
    dev, nobs, head = [], [], []
    for seed in seeds:
        for t, obs, c, _ in _episode(ctrl, omega, steps, seed):
            if t > 0:  # the controller's clock exists from its first act
                dev.append(ctrl.last_state - c)
                nobs.append(ctrl.norm.obs(obs[None])[0])
                head.append(obs[HEADING])
    y = np.array(head)
    return {"omega": float(omega), "samples": len(y), "heading_var": float(y.var()),
            "r2_from_latent": _r2(np.array(dev), y), "r2_from_obs": _r2(np.array(nobs), y)}


def conditioning_swap(ctrl, omegas, seeds=(0, 1), steps: int = 1000, executor=None) -> list[dict]:
    """At each of ``omegas``, the clock-recipe policy evaluated with the encoder conditioned on that omega (the
    normal controller) and on each trained omega instead, the clock running at the episode's omega throughout:
    does the policy walk when its latent input comes from a conditioning value it was trained on?"""
    rows = []
    try:
        for w in omegas:
            for enc in dict.fromkeys([float(w), *ctrl.trained_omegas]):
                ctrl.condition_encoder_on(None if enc == float(w) else enc)
                recs = evaluate(ctrl, [w], seeds, steps, executor=executor)
                prog = [r["progress_return"] for r in recs]
                rows.append({"omega": float(w), "encoder_omega": enc, "mean_progress": float(np.mean(prog)),
                             "min_progress": float(min(prog)), "falls": int(sum(r["fell"] for r in recs)),
                             "observed_omega": float(np.mean([r["observed_omega"] for r in recs])),
                             "path_length": float(np.mean([r["path_length"] for r in recs]))})
    finally:
        ctrl.condition_encoder_on(None)
    return rows


def trained_at(ctrl, omegas) -> list[float]:
    """The omegas a policy trained at, for its bars: its discrete p(omega)'s values, or, for a continuous
    p(omega), those of ``omegas`` inside its range (every omega there is a trained one: without them the rotation
    bar would have no omega to be judged at, and no continuous run could pass)."""
    trained = [float(w) for w in getattr(ctrl, "trained_omegas", ())]
    if trained or getattr(getattr(ctrl, "cfg", None), "omega_range", None) is None:
        return trained
    return sorted(float(w) for w in set(float(x) for x in omegas) if ctrl.in_training_range(w))


def check_run(ctrl, omegas, seeds, criteria: Criteria = Criteria(), steps: int = 1000, executor=None,
              progress=None, first_seed: int = 0) -> dict:
    """Evaluate ``ctrl`` over ``omegas`` x reset seeds ``first_seed .. first_seed + seeds - 1`` and score it;
    returns records, per-omega means and verdicts. A ``first_seed`` past the seeds a checkpoint was selected on
    makes a held-out check (the encoded rotation and the gait maps always use reset seed 0)."""
    if first_seed < 0:
        raise ValueError(f"first_seed must be >= 0, got {first_seed}")
    grid = sorted(set(float(w) for w in omegas) | set(criteria.walk_omegas))
    recs = evaluate(ctrl, grid, range(first_seed, first_seed + seeds), steps, executor=executor,
                    progress=progress)
    mean = {k: by_omega(recs, k) for k in ("progress_return", "observed_omega", "cycle_omega", "mean_abs_torque",
                                           "path_length")}
    per_omega = {w: {"progress": mean["progress_return"][w][0],
                     "min_progress": float(min(r["progress_return"] for r in recs if r["omega"] == w)),
                     "falls": int(sum(r["fell"] for r in recs if r["omega"] == w)),
                     "observed_omega": mean["observed_omega"][w][0], "cycle_omega": mean["cycle_omega"][w][0],
                     "mean_abs_torque": mean["mean_abs_torque"][w][0],
                     # where it went: a long path with a large turn and little progress = walking, but turning
                     "path_length": mean["path_length"][w][0],
                     "abs_net_turn": float(np.mean([abs(r["net_turn"]) for r in recs if r["omega"] == w]))}
                 for w in grid}
    trained = trained_at(ctrl, grid)
    trk = tracking(recs, trained)
    rot = {}
    if ctrl.agent.rep is not None:
        for w in trained_at(ctrl, criteria.walk_omegas):
            e = encoded_rotation(ctrl, w, steps=min(steps, 500))
            e.pop("states")
            rot[w] = e
    return {"criteria": asdict(criteria), "per_omega": per_omega, "tracking": trk, "rotation": rot,
            "gait_maps": gait_maps(ctrl, criteria.walk_omegas),
            **score(per_omega, trk, rot, criteria), "records": recs}


def row_from_json(row: dict) -> dict:
    """A :func:`check_run` row read back from JSON, its per-omega keys floats again (JSON makes them strings)."""
    for k in ("per_omega", "gait_maps", "rotation", "heading"):
        if row.get(k):
            row[k] = {float(w): v for w, v in row[k].items()}
    return row


def walks_at(cell: dict, min_progress: float) -> bool:
    """The walk bar at one omega (a check row's ``per_omega`` entry): ``min_progress`` on every reset seed,
    no fall."""
    return bool(cell["min_progress"] >= min_progress and cell["falls"] == 0)


def score(per_omega: dict, trk: dict, rot: dict, criteria: Criteria) -> dict[str, bool]:
    """The verdicts: walks, modulates, rotates, and passes (all three)."""
    walks = all(w in per_omega and walks_at(per_omega[w], criteria.min_progress) for w in criteria.walk_omegas)
    slope = trk.get("slope_vs_cycle", float("nan"))
    modulates = bool(trk.get("monotonic")) and bool(np.isfinite(slope)) and slope >= criteria.min_slope
    rotates = bool(rot) and all(v["rotation_rel_err"] <= criteria.max_rotation_err
                                and v["steps"] >= criteria.min_rotation_steps for v in rot.values())
    return {"walks": bool(walks), "modulates": bool(modulates), "rotates": bool(rotates),
            "passes": bool(walks and modulates and rotates)}
