#!/usr/bin/env python
"""What a controller's gait is made of, per omega, beside ``research/scripts/spectrum.py``: at which frequency the
feet step, the actions and the joints move, how much of the actions is clipped at the torque limit, and how much
of the (normalized) observation a function of a phase explains -- the clock's phase, the clock's phase divided
by 2 or 3 (a gait that steps every second or third clock cycle), and the gait's own phase (the Hilbert phase of
the joints' first principal component, band-passed around its peak).  The last one says whether the robot's
observation carries a gait phase at all; the first, against it, what a clock-decoding term could pay for.
One episode per omega (reset seed 0, steps 100-1000 by default).

  python research/halfcheetah/motion.py --controller learned --path zoo/hc-cvae-clock/checkpoint.pt \
      --label hc-cvae-clock --out research/halfcheetah/motion/hc-cvae-clock.json

A CPG (``--controller cpg --path .../cpg.json``) is measured against its first oscillator's phase; its
observation is normalized with ``--norm-from`` (a learned checkpoint of the same robot).  ``--sweep`` instead
drives the robot open loop, a_j = sin(w t + phi_j) at full amplitude (phi: ``--pattern``), and reports per w how
far the joints swing and at which frequency the feet step: the body's own response, with no policy.
"""

from __future__ import annotations

import argparse
import json
import os

import numpy as np
from cpgbench_scripts._cli import load_controller, run

HARMONICS = 4


def _band_phase(x: np.ndarray, dt: float, centre: float, rel: float = 0.35) -> np.ndarray:
    """The phase of ``x`` (T) band-passed to ``centre`` +- ``rel`` * centre (rad/s): the angle of its analytic
    signal (the one-sided spectrum, inverse-transformed)."""
    f = np.fft.fft(x - x.mean())
    w = 2 * np.pi * np.fft.fftfreq(len(x), dt)
    keep = (w >= centre * (1 - rel)) & (w <= centre * (1 + rel))  # positive frequencies in the band only
    return np.angle(np.fft.ifft(np.where(keep, 2 * f, 0.0)))


def _explained(phase: np.ndarray, x: np.ndarray) -> tuple[float, float]:
    """(share of x's variance a 4-harmonic function of ``phase`` explains on the second half, fitted on the first;
    the same as the mean per-channel variance it removes there -- what a perfect decoder from that phase gains
    over the channels' means, the clock-decoding gain's e_0 - e_c)."""
    from cpgbench import metrics

    test = x[len(x) // 2:]
    var = float(((test - test.mean(0)) ** 2).sum() / test.size)
    if var < 1e-3:  # (nearly) constant there, e.g. a contact that never changes: nothing to explain
        return float("nan"), 0.0
    r2 = metrics.phase_explained(phase, x, HARMONICS)
    return r2, r2 * var


def _phase_lock_share(nobs: np.ndarray, phase: np.ndarray, env_id: str, signal: str = "joints") -> float:
    """What the phase-lock term (learned/extensions/phase_lock.py, tau 1 s) on ``signal`` (the joints or the feet)
    pays on average per step over this episode (its averages started at the first kept step), before its
    coefficient and ramp."""
    from learned.extensions.phase_lock import PhaseLock, PhaseLockAverages, PhaseLockConfig

    q = nobs[:, PhaseLock(PhaseLockConfig(signal=signal), env_id).columns_read]
    avg = PhaseLockAverages(1, q.shape[1], tau=1.0)
    return float(np.mean([avg.update(q[t][None], phase[t:t + 1])[0] for t in range(len(q))]))


def episode(ctrl, omega: float, steps: int, skip: int, seed: int, norm=None) -> dict:
    from cpgbench import metrics
    from cpgbench.envs import make_env
    from cpgbench.robots import BODY_TERMS, ROBOTS
    from cpgbench.robots import CONTROL_DT as DT

    robot = ROBOTS[ctrl.env_id]
    env = make_env(ctrl.env_id, max_episode_steps=None, **ctrl.env_kwargs())
    obs_l, act_l, ph_l, err_l = [], [], [], []
    try:
        obs, _ = env.reset(seed=seed)
        ctrl.reset(omega, seed)
        for t in range(steps):
            c_t = None if getattr(ctrl, "clock", None) is None else ctrl.clock.copy()
            a = ctrl.act(obs)
            if c_t is not None and t >= skip:  # the intrinsic term's error: s_t against c_t, over n_pairs r0^2
                s_t = np.asarray(ctrl.last_state, dtype=float).reshape(c_t.shape)
                err_l.append(float(((s_t - c_t) ** 2).sum() / (s_t.size // 2 * ctrl.cfg.r0 ** 2)))
            if getattr(ctrl, "clock", None) is not None:
                c = ctrl.clock[0]  # c_{t+1}, the clock the action was chosen for
            else:
                c = np.asarray(ctrl.state)[0]  # a CPG's first oscillator after this step
            if t >= skip:
                obs_l.append(obs)
                act_l.append(np.asarray(a, dtype=float))
                ph_l.append(float(np.arctan2(c[1], c[0])))
            obs, _, term, _, _ = env.step(a)
            if term:
                break
    finally:
        env.close()
    obs_a, acts, phase = np.array(obs_l), np.array(act_l), np.unwrap(np.array(ph_l))
    norm = norm or ctrl.norm
    nobs = norm.obs(obs_a)
    joints = obs_a[:, robot.joint_position_slice]  # scaled joint positions
    feet = obs_a[:, robot.contact_slice][:, list(robot.limb_index)] > 0.5
    cyc = float(ctrl.cycle_omega(omega))
    stride = metrics.stride_frequency(feet, DT)
    jpeak = metrics.spectral_peak(joints, DT)
    u, s, vt = np.linalg.svd(joints - joints.mean(0), full_matrices=False)
    own = _band_phase(u[:, 0] * s[0], DT, jpeak)
    out = {"omega": float(omega), "cycle_omega": cyc, "steps": len(acts) + skip, "stride_omega": stride,
           "action_peak": metrics.spectral_peak(acts, DT),
           "action_share_cycle": metrics.spectral_share(acts, DT, cyc),
           "action_share_stride": metrics.spectral_share(acts, DT, stride) if stride > 2 else float("nan"),
           "action_clipped": float((np.abs(acts) >= 0.999).mean()),
           "action_rms": float(np.sqrt((acts ** 2).mean())),
           "joint_peak": jpeak, "joint_share_cycle": metrics.spectral_share(joints, DT, cyc),
           "joint_amplitude": float(np.mean(joints.std(0)) * np.sqrt(2)),
           "obs_var": float(nobs[len(nobs) // 2:].var(0).mean()),
           "tracking_error": float(np.mean(err_l)) if err_l else float("nan"),
           "phase_lock_share": _phase_lock_share(nobs, phase, ctrl.env_id),
           "feet_lock_share": _phase_lock_share(nobs, phase, ctrl.env_id, "feet")}
    for name, ph in (("clock", phase), ("clock_half", phase / 2), ("clock_third", phase / 3), ("own", own)):
        out[f"obs_r2_{name}"], out[f"gain_{name}"] = _explained(np.angle(np.exp(1j * ph)), nobs)
    groups = {"body": slice(0, BODY_TERMS), "joints": robot.joint_slice, "contacts": robot.contact_slice}
    for g, sl in groups.items():
        out[f"obs_r2_clock_{g}"] = _explained(np.angle(np.exp(1j * phase)), nobs[:, sl])[0]
        out[f"obs_r2_own_{g}"] = _explained(own, nobs[:, sl])[0]
    return out


class _Sweep:
    """Open-loop drive: a_j = sin(w t + phi_j), the phase advancing by w * DT per control step."""

    def __init__(self, env_id: str, phases: np.ndarray):
        self.env_id, self.phases, self.state = env_id, phases, np.zeros((1, 2))
        self.t, self.omega = 0, 0.0

    def env_kwargs(self) -> dict:
        return {}

    def reset(self, omega: float, seed: int) -> None:
        self.omega, self.t = float(omega), 0

    def act(self, obs):
        from cpgbench.robots import CONTROL_DT as DT

        self.t += 1
        th = self.omega * DT * self.t
        self.state = np.array([[np.cos(th), np.sin(th)]])
        return np.sin(th + self.phases)

    def cycle_omega(self, omega: float) -> float:
        return float(omega)


def sweep_row(env_id: str, pattern: list[float], w: float, steps: int, skip: int, seed: int, norm) -> dict:
    from cpgbench import metrics
    from cpgbench.envs import make_env
    from cpgbench.robots import CONTROL_DT as DT
    from cpgbench.robots import ROBOTS

    ctrl = _Sweep(env_id, np.asarray(pattern, dtype=float))
    robot = ROBOTS[env_id]
    env = make_env(env_id, max_episode_steps=None)
    obs_l, progress, fell, n = [], 0.0, False, 0
    try:
        obs, _ = env.reset(seed=seed)
        ctrl.reset(w, seed)
        for t in range(steps):
            a = ctrl.act(obs)
            if t >= skip:
                obs_l.append(obs)
            obs, _, term, _, info = env.step(a)
            progress += float(info.get("progress", 0.0))
            n = t + 1
            if term:
                fell = True
                break
    finally:
        env.close()
    o = np.array(obs_l)
    joints = o[:, robot.joint_position_slice]
    feet = o[:, robot.contact_slice][:, list(robot.limb_index)] > 0.5
    return {"drive_omega": float(w), "steps": n, "fell": fell, "progress": progress,
            "joint_amplitude": float(np.mean(joints.std(0)) * np.sqrt(2)),
            "joint_share_drive": metrics.spectral_share(joints, DT, w),
            "stride_omega": metrics.stride_frequency(feet, DT) if len(o) > 8 else 0.0}


def _f(v, p=".2f") -> str:
    return "—" if v is None or v != v else format(v, p)


def summarize(paths: list[str]) -> str:
    """One table of the closed-loop measurements (a row per controller and omega), one of the open-loop sweeps."""
    runs = [json.load(open(p)) for p in paths]
    closed = [r for r in runs if "omega" in r["rows"][0]]
    sweeps = [r for r in runs if "drive_omega" in r["rows"][0]]
    out = []
    if closed:
        out.append("Closed loop, one episode per omega (reset seed 0, steps 100-1000). stride: the feet's stride "
                   "frequency (`cpgbench.metrics.stride_frequency`, the evaluator's observed omega); action / joint "
                   "peak and share: where the actions' / the scaled joint positions' power peaks above 2 rad/s and "
                   "its share within 1 rad/s of the cycle; clipped: share of action entries at the +-1 limit (a CPG's "
                   "actions are position targets); joint amp.: mean over joints of sqrt(2) x std of the scaled "
                   "position (1 = the full range); tracking: mean of |s_t - c_t|^2 / (n_pairs r0^2), the intrinsic "
                   "term's error, deterministic policy; obs R2 clock / clock/2 / own: the share of the normalized "
                   "observation's variance that a 4-harmonic function of the clock's phase / of half the clock's "
                   "phase / of the gait's own phase (Hilbert phase of the joints' first principal component) explains "
                   "(fit on the first half, scored on the second); gain clock / own: that share times the mean "
                   "per-dimension variance, what a perfect clock-decoding gain (e_0 - e_c) would pay per step for this "
                   "motion against this phase; phase lock joints / feet: what the phase-lock term "
                   "(learned/extensions/phase_lock.py, tau 1 s) on the joints / on the feet's contacts pays per step "
                   "on average before its coefficient and ramp (— where not measured).\n")
        head = ["controller", "omega", "cycle", "stride", "action peak / share", "clipped", "joint peak / share",
                "joint amp.", "tracking", "obs R2 clock / clock/2 / own", "obs R2 clock: body / joints / contacts",
                "gain clock / own", "phase lock joints / feet"]
        out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in closed:
            for x in r["rows"]:
                out.append("| " + " | ".join([
                    r["label"], f"{x['omega']:g}", _f(x["cycle_omega"], ".1f"), _f(x["stride_omega"], ".1f"),
                    f"{_f(x['action_peak'], '.1f')} / {_f(x['action_share_cycle'])}", _f(x["action_clipped"]),
                    f"{_f(x['joint_peak'], '.1f')} / {_f(x['joint_share_cycle'])}", _f(x["joint_amplitude"]),
                    _f(x.get("tracking_error"), ".3f"),
                    f"{_f(x['obs_r2_clock'])} / {_f(x['obs_r2_clock_half'])} / {_f(x['obs_r2_own'])}",
                    f"{_f(x['obs_r2_clock_body'])} / {_f(x['obs_r2_clock_joints'])} / "
                    f"{_f(x['obs_r2_clock_contacts'])}",
                    f"{_f(x['gain_clock'])} / {_f(x['gain_own'])}",
                    f"{_f(x.get('phase_lock_share'))} / {_f(x.get('feet_lock_share'))}"]) + " |")
        out.append("")
    if sweeps:
        out.append("Open loop (`--sweep`): a_j = sin(w t + phi_j) at full amplitude; joint amp. as above, joint share: "
                   "the joints' power within 1 rad/s of w; stride: the feet's stride frequency.\n")
        head = ["drive", "w", "joint amp.", "joint share at w", "stride", "progress"]
        out += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for r in sweeps:
            for x in r["rows"]:
                out.append("| " + " | ".join([r["label"], f"{x['drive_omega']:g}", _f(x["joint_amplitude"]),
                                              _f(x["joint_share_drive"]), _f(x["stride_omega"], ".1f"),
                                              _f(x["progress"], ".0f")]) + " |")
        out.append("")
    return "\n".join(out) + "\n"


def main(argv: list[str] | None = None) -> None:
    from cpgbench.io import argv_line, atomic_write_json, atomic_write_text

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--controller", choices=("learned", "cpg"), default="learned")
    ap.add_argument("--path", help="checkpoint.pt or cpg.json")
    ap.add_argument("--norm-from", help="a learned checkpoint whose observation normalizer is used (CPG, --sweep)")
    ap.add_argument("--label", help="the controller's name in the tables")
    ap.add_argument("--omegas", type=float, nargs="*", default=[10.0, 15.0, 20.0, 25.0])
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--skip", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--sweep", help="open-loop drive of this env id at --omegas (as drive frequencies)")
    ap.add_argument("--pattern", type=float, nargs="*", help="--sweep: one phase offset (rad) per joint")
    ap.add_argument("--summarize", nargs="*", help="instead: tables over these stored .json files into --out (.md)")
    ap.add_argument("--out", required=True, help="a .json file (a .md one with --summarize)")
    a = ap.parse_args(argv)
    if a.summarize:
        atomic_write_text(a.out, f"Generated by `python {argv_line()}`\n\n" + summarize(a.summarize))
        return
    norm = load_controller("learned", a.norm_from).norm if a.norm_from else None
    if a.sweep:
        rows = [sweep_row(a.sweep, a.pattern, w, a.steps, a.skip, a.seed, norm) for w in a.omegas]
    else:
        ctrl = load_controller(a.controller, a.path)
        rows = [episode(ctrl, w, a.steps, a.skip, a.seed, norm) for w in a.omegas]
    os.makedirs(os.path.dirname(a.out) or ".", exist_ok=True)
    atomic_write_json(a.out, {"command": argv_line(), "label": a.label, "rows": rows})
    keys = list(rows[0])
    print(" ".join(keys))
    for r in rows:
        print(" ".join(f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k]) for k in keys))


if __name__ == "__main__":
    run(main)
