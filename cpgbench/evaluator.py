"""The one evaluator: run any :class:`~cpgbench.controllers.Controller` over a grid of omega x seed (x env
settings such as ``position_gain`` or ``torque_scale``) and return one record per episode.

An episode runs ``steps`` control steps from ``env.reset(seed=seed)``; when the robot falls (the env
terminates) accumulation stops and ``fell`` is set.  The gait frequency, duty factor and effort summaries are
computed over the steps before the fall (:mod:`cpgbench.metrics`).
"""

from __future__ import annotations

import csv
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from cpgbench import metrics
from cpgbench.envs import make_env, robot_spec
from cpgbench.errors import CpgbenchError, check_omegas
from cpgbench.executor import SerialExecutor
from cpgbench.io import atomic_path

COLUMNS = (
    "controller", "env", "omega", "seed", "steps", "progress_return", "total_return", "mean_abs_torque",
    "mean_sq_torque", "mean_power", "cycle_omega", "observed_omega", "duty_factor", "distance_x", "fell",
    "episode_steps", "cost_of_transport", "alive_return", "electricity_return", "joints_at_limit_return",
    "position_gain", "torque_scale", "touchdown_omega", "stepping_limbs", "distance_y", "path_length", "net_turn",
)


@dataclass(frozen=True)
class EpisodeTask:
    controller: object
    env_id: str
    omega: float
    seed: int
    steps: int
    env_overrides: dict = field(default_factory=dict)
    keep_trace: bool = False


def run_episode(task: EpisodeTask, on_step: Callable[[object], None] | None = None) -> dict:
    """One episode of ``task.controller``; returns its record (and ``trace`` if ``keep_trace``).

    ``on_step``, if given, is called with the env after the reset and after every ``env.step`` (the fall
    included): a per-step hook, e.g. to render frames (``env_overrides={"render_mode": "rgb_array"}``)."""
    ctrl = task.controller
    spec = robot_spec(task.env_id)
    kwargs = {**ctrl.env_kwargs(), **task.env_overrides}
    env = make_env(task.env_id, max_episode_steps=None, **kwargs)
    try:
        obs, info = env.reset(seed=int(task.seed))
        ctrl.reset(task.omega, int(task.seed))
        if on_step is not None:
            on_step(env)
        base = env.unwrapped
        x0 = info["x"]
        limbs = list(spec.limb_index)
        contacts, torques, vels, xs = [], [], [], [x0]
        ys, yaws = [info["y"]], [info["yaw"]]
        sums = dict.fromkeys(("alive", "progress", "electricity", "joints_at_limit"), 0.0)
        total, fell = 0.0, False
        for t in range(task.steps):
            action = ctrl.act(obs)
            if not np.all(np.isfinite(action)):
                raise CpgbenchError(
                    f"{ctrl.name} produced a non-finite action at step {t} (omega={task.omega}, seed={task.seed})"
                )
            obs, reward, terminated, _, info = env.step(action)
            if on_step is not None:
                on_step(env)
            if info.get("nonfinite"):
                raise CpgbenchError(f"non-finite state at step {t} (omega={task.omega}, seed={task.seed})")
            if terminated:
                fell = True
                break
            total += reward
            for k in sums:
                sums[k] += info[k]
            contacts.append(info["contacts"][limbs])
            torques.append(info["torque"])
            vels.append(info["joint_vel"])
            xs.append(info["x"])
            ys.append(info["y"])
            yaws.append(info["yaw"])
        n = len(contacts)
        dt = base.dt
        c = np.array(contacts).reshape(n, len(limbs))
        tau = np.array(torques).reshape(n, spec.action_dim)
        qd = np.array(vels).reshape(n, spec.action_dim)
        distance = xs[-1] - x0
        mass = base.mass if hasattr(base, "mass") else None
        effort = metrics.effort_summary(tau, qd, dt, distance=distance, mass=mass)
        rec = {
            "controller": ctrl.name, "env": task.env_id, "omega": float(task.omega), "seed": int(task.seed),
            "steps": int(task.steps), "progress_return": sums["progress"], "total_return": total,
            **{k: effort[k] for k in ("mean_abs_torque", "mean_sq_torque", "mean_power")},
            "cycle_omega": float(ctrl.cycle_omega(task.omega)),
            "observed_omega": metrics.stride_frequency(c, dt) if n > 1 else 0.0,
            "touchdown_omega": metrics.gait_frequency(c, dt) if n > 1 else 0.0,
            "stepping_limbs": int((metrics.limb_stride_frequencies(c, dt) > 0).sum()) if n > 1 else 0,
            "duty_factor": metrics.duty_factor(c) if n > 0 else float("nan"),
            "distance_x": float(distance), "fell": bool(fell), "episode_steps": n,
            **metrics.path_summary(np.array(xs), np.array(ys), np.array(yaws)),
            "cost_of_transport": effort["cost_of_transport"], "alive_return": sums["alive"],
            "electricity_return": sums["electricity"], "joints_at_limit_return": sums["joints_at_limit"],
            "position_gain": kwargs.get("position_gain", float("nan")) if kwargs.get("control") == "position"
            else float("nan"),
            "torque_scale": float(kwargs.get("torque_scale", 1.0)),
        }
        if task.keep_trace:
            rec["trace"] = {"contacts": c, "x": np.array(xs), "torque": tau, "limb_names": spec.limb_names, "dt": dt}
        return rec
    finally:
        env.close()


def grid_tasks(
    controller, omegas: Sequence[float], seeds: Iterable[int], steps: int,
    env_overrides: Sequence[dict] = ({},), keep_trace: bool = False,
) -> list[EpisodeTask]:
    """All (env_overrides x omega x seed) episodes, in that nesting order."""
    omegas = check_omegas(omegas)
    seeds = list(seeds)
    if not seeds:
        raise CpgbenchError("the seed list is empty")
    if steps < 1:
        raise CpgbenchError(f"steps must be >= 1, got {steps}")
    return [EpisodeTask(controller, controller.env_id, w, s, steps, dict(o), keep_trace)
            for o in env_overrides for w in omegas for s in seeds]


def evaluate(
    controller, omegas: Sequence[float], seeds: Iterable[int] = (0,), steps: int = 1000,
    env_overrides: Sequence[dict] = ({},), executor=None, keep_trace: bool = False, progress=None,
) -> list[dict]:
    """Evaluate ``controller`` on the grid, on ``executor`` (default: serial).  One record per episode."""
    tasks = grid_tasks(controller, omegas, seeds, steps, env_overrides, keep_trace)
    return (executor or SerialExecutor()).map(run_episode, tasks, progress=progress)


def write_csv(records: Sequence[dict], path: str, extra_columns: Sequence[str] = ()) -> None:
    """Write records with the evaluator's :data:`COLUMNS` (plus ``extra_columns``), atomically."""
    cols = list(COLUMNS) + [c for c in extra_columns if c not in COLUMNS]
    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in records:
            w.writerow(r)


def read_csv(path: str) -> list[dict]:
    """Read an evaluator CSV back, with numbers and booleans parsed."""
    def conv(v: str):
        if v in ("True", "False"):
            return v == "True"
        try:
            return int(v)
        except ValueError:
            try:
                return float(v)
            except ValueError:
                return v
    with open(path, newline="") as f:
        return [{k: conv(v) for k, v in row.items()} for row in csv.DictReader(f)]
